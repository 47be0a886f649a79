"""Search-then-distil: variants as actions, the search and its cache, the student."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import REPO
from semgrasp_env.policies import evaluate, selector
from semgrasp_env.policies.errors import ConfigError, PolicyFileError
from semgrasp_env.policies.selector import (
    SCRIPTED_VARIANT,
    VARIANTS,
    Variant,
    VariantController,
    VariantSelector,
    first_observations,
    fit_selector,
    search_variants,
)

from semgrasp_env import load_grasps
from semgrasp_env.controllers import ScriptedGrasp
from semgrasp_env.mano.kinematics import palm_normal
from semgrasp_env.scoring.envs import make_env

GRASPS = REPO / "tests" / "data" / "can_power.json"


@pytest.fixture(scope="module")
def grasps():
    (base,) = load_grasps(GRASPS)
    return [base.replace(id="a"), base.replace(id="b", transl=base.transl + 0.004)]


@pytest.fixture(scope="module")
def first_obs(grasps):
    return first_observations(grasps, "mano")


def test_the_palm_faces_down_in_every_lift_scene():
    # VariantController's wrist offset relies on it: along the palm normal = the world's -z.
    for name in ("default", "heldout"):
        gs = load_grasps(name)[:6]
        env = make_env("mano", gs)
        try:
            for i, g in enumerate(gs):
                n = env.unwrapped.placement(i).R @ palm_normal(g.keypoints())
                np.testing.assert_allclose(n, [0, 0, -1], atol=1e-9)
        finally:
            env.close()


def test_variant_controller_is_the_script_plus_a_wrist_residual(first_obs):
    plain = VariantController("mano", Variant(0.3, 0.0))
    deeper = VariantController("mano", Variant(0.3, 0.01))
    script = ScriptedGrasp.for_hand("mano", squeeze=0.3)
    obs = first_obs[0]
    np.testing.assert_array_equal(plain(obs), script(obs))
    diff = deeper(obs) - plain(obs)
    assert diff[2] == pytest.approx(-0.5)  # 1 cm down at 2 cm per unit action
    assert np.count_nonzero(diff) == 1
    with pytest.raises(ConfigError, match="exceeds the action's wrist range"):
        VariantController("mano", Variant(0.0, 0.05))


def test_search_labels_are_the_variants_verdicts_and_resume_from_the_cache(
    grasps, tmp_path, monkeypatch
):
    labels = search_variants(grasps, "mano", cache_dir=tmp_path, chunk=1, progress=False)
    assert labels.shape == (2, len(VARIANTS)) and labels.dtype == bool
    scripted = evaluate("scripted", grasps, hand="mano")
    column = SCRIPTED_VARIANT
    assert list(labels[:, column]) == [o.success for o in scripted.outcomes]
    assert len(list(tmp_path.glob("mano-v*.json"))) == 2 * len(VARIANTS)

    def no_run(job):
        raise AssertionError("a cached piece was run again")

    monkeypatch.setattr(selector, "_variant_job", no_run)
    again = search_variants(grasps, "mano", cache_dir=tmp_path, chunk=1, progress=False)
    np.testing.assert_array_equal(again, labels)

    # A piece cut short or made under other env settings is run again, and only those.
    ran = []

    def fake_run(job):
        v, start, _, piece, kwargs = job
        ran.append((v, start, tuple(sorted(kwargs))))
        return v, start, [False] * len(piece)

    monkeypatch.setattr(selector, "_variant_job", fake_run)
    (tmp_path / "mano-v04-000001.json").write_text('{"ids": ["b"], "succ')
    search_variants(grasps, "mano", cache_dir=tmp_path, chunk=1, progress=False)
    assert ran == [(4, 1, ())]
    ran.clear()
    search_variants(grasps, "mano", cache_dir=tmp_path, chunk=1, progress=False,
                    env_kwargs={"slide_threshold": 0.05})  # fmt: skip
    assert len(ran) == 2 * len(VARIANTS) and {r[2] for r in ran} == {("slide_threshold",)}


def _rule_labels(obs, column):
    """Synthetic labels: variant 3 lifts where obs[:, column] > 0, variant 7 elsewhere."""
    labels = np.zeros((len(obs), len(VARIANTS)), dtype=bool)
    labels[:, 3] = obs[:, column] > 0
    labels[:, 7] = ~labels[:, 3]
    return labels


def test_the_student_learns_which_variant_lifts_from_the_first_observation(first_obs):
    rng = np.random.default_rng(0)
    obs = first_obs[0] + rng.normal(0.0, 1.0, (1500, first_obs.shape[1]))
    labels = _rule_labels(obs, 5)
    tr, va = slice(0, 1200), slice(1200, None)
    fit = fit_selector("mano", obs[tr], labels[tr], obs[va], labels[va], epochs=30)
    choice = fit.selector.choose(obs[va])
    majority = max(labels[va, 3].mean(), labels[va, 7].mean())  # one variant for all
    assert np.mean(labels[va][np.arange(300), choice]) >= max(0.8, majority + 0.2)
    assert set(np.unique(choice)) == {3, 7}
    again = fit_selector("mano", obs[tr], labels[tr], obs[va], labels[va], epochs=30)
    np.testing.assert_array_equal(again.selector.scores(obs), fit.selector.scores(obs))
    with pytest.raises(ConfigError, match="do not match"):
        fit_selector("mano", obs[tr], labels[:200], obs[va], labels[va])


def test_a_saved_student_loads_and_acts_like_its_choice(first_obs, grasps, tmp_path):
    rng = np.random.default_rng(1)
    obs = first_obs[0] + rng.normal(0.0, 1.0, (200, first_obs.shape[1]))
    labels = _rule_labels(obs, 5)
    fit = fit_selector("mano", obs, labels, obs, labels, epochs=10)
    path = fit.selector.save(tmp_path / "selector.pt")
    loaded = VariantSelector.load(path)
    np.testing.assert_array_equal(loaded.scores(obs), fit.selector.scores(obs))
    assert loaded.metadata["best_epoch"] == fit.best_epoch

    # It keeps its first choice for the episode, whatever the later observations say.
    first = first_obs[0]
    v = int(loaded.choose(first)[0])
    later = first.copy()
    later[loaded._time] = 0.5
    later[5] = -100.0 if v == 3 else 100.0  # a reset here would choose the other one
    assert int(loaded.choose(later)[0]) != v
    action = loaded.predict(first)[0]
    np.testing.assert_array_equal(action, VariantController("mano", VARIANTS[v])(first))
    np.testing.assert_array_equal(
        loaded.predict(later)[0], VariantController("mano", VARIANTS[v])(later)
    )
    # Its episodes are those of the chosen variant.
    result = evaluate(loaded, grasps, hand="mano")
    chosen = loaded.choose(first_observations(grasps, "mano"))
    for i, (o, c) in enumerate(zip(result.outcomes, chosen, strict=True)):
        alone = evaluate(VariantController("mano", VARIANTS[c]), [grasps[i]], hand="mano", seed=i)
        assert alone.outcomes[0].success == o.success


def test_selector_errors_name_the_problem(tmp_path, first_obs):
    bad = tmp_path / "not.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(PolicyFileError, match="cannot read the selector"):
        VariantSelector.load(bad)
    import torch

    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(PolicyFileError, match="is not a variant selector"):
        VariantSelector.load(tmp_path / "other.pt")
    obs = np.tile(first_obs[:1], (20, 1))
    fit = fit_selector("mano", obs, _rule_labels(obs, 5), obs, _rule_labels(obs, 5), epochs=5)
    with pytest.raises(PolicyFileError, match="does not fit this selector"):
        fit.selector.predict(np.zeros(10))


def test_distil_cli_writes_a_selector_that_scores(grasps, tmp_path, capsys):
    from semgrasp_env import save_grasps
    from semgrasp_env.cli import main

    train, val = tmp_path / "train.json", tmp_path / "val.json"
    save_grasps(train, grasps)
    save_grasps(val, grasps[:1])
    out = tmp_path / "sel"
    args = ["distil", "--hand", "mano", "--grasps", str(train), "--eval-grasps", str(val),
            "--out", str(out), "--epochs", "10", "--workers", "1", "--no-progress"]  # fmt: skip
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "validation success: scripted" in printed and "selector.pt" in printed
    record = json.loads((out / "selector.json").read_text())
    assert record["grasps"]["train"]["references"] == 2
    assert set(record["validation"]) == {
        "scripted", "best_single_variant", "union_of_variants", "selector"
    }  # fmt: skip
    first = VariantSelector.load(out / "selector.pt")
    assert first.metadata["hand"] == "mano"
    # A rerun resumes the search (nothing left to run) and gives the same student.
    assert main(args) == 0
    obs = first_observations(grasps, "mano")
    again = VariantSelector.load(out / "selector.pt")
    np.testing.assert_array_equal(again.scores(obs), first.scores(obs))

    scored = tmp_path / "scored"
    code = main(["score", str(val), "--policy", str(out / "selector.pt"), "--out", str(scored),
                 "--workers", "1", "--no-progress", "--pictures", "0"])  # fmt: skip
    assert code in (0, 1)
    summary = json.loads((scored / "summary.json").read_text())
    assert summary["n"] == 1 and summary["policy"] == str(out / "selector.pt")
    # The selector drives one hand: another hand is a usage error before any work.
    capsys.readouterr()
    code = main(["score", str(val), "--hand", "shadow", "--policy", str(out / "selector.pt"),
                 "--out", str(tmp_path / "other"), "--workers", "1", "--no-progress"])  # fmt: skip
    assert code == 2
    assert "trained for the mano hand" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00garbage")
    code = main(["score", str(val), "--policy", str(bad), "--out", str(tmp_path / "bad"),
                 "--workers", "1", "--no-progress"])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "cannot read the selector" in err and "semgrasp-env distil" in err


def test_a_selector_travels_to_a_ray_node_as_a_selector(first_obs, tmp_path, monkeypatch):
    monkeypatch.setenv("SEMGRASP_ENV_DATA", str(tmp_path / "data"))  # unpack sets it
    from semgrasp_env.scoring.policy import load_policy, resolve_policy
    from semgrasp_env.scoring.ray_pool import pack, unpack
    from semgrasp_env.scoring.worker import Job

    obs = np.tile(first_obs[:1], (20, 1))
    labels = _rule_labels(obs, 5)
    path = fit_selector("mano", obs, labels, obs, labels, epochs=5).selector.save(
        tmp_path / "run" / "selector.pt"
    )
    (base,) = load_grasps(GRASPS)
    source = resolve_policy(path, "mano")
    assert source.kind == "selector"
    job = Job(grasps=(base,), entries=(0,), policy=str(path), sources={"mano": source})
    local = unpack(pack(job, []), job, root=tmp_path / "node")
    moved = local.sources["mano"]
    assert moved.kind == "selector" and str(moved.model).startswith(str(tmp_path / "node"))
    env = make_env("mano", [base])
    try:
        assert isinstance(load_policy(moved, env), VariantSelector)
    finally:
        env.close()


def test_in_an_sb3_vec_env_each_episode_chooses_anew(first_obs, grasps):
    from stable_baselines3.common.vec_env import DummyVecEnv

    obs = np.tile(first_obs[:1], (20, 1))
    labels = _rule_labels(obs, 5)
    student = fit_selector("mano", obs, labels, obs, labels, epochs=5).selector
    calls = []
    choose = student.choose
    student.choose = lambda o: calls.append(np.asarray(o).copy()) or choose(o)
    venv = DummyVecEnv([lambda: make_env("mano", grasps), lambda: make_env("mano", grasps)])
    try:
        o = venv.reset()
        starts, dones = 2, 0  # starts: episodes whose first observation reached predict
        while True:
            o, _, done, _ = venv.step(student.predict(o)[0])
            dones += int(done.sum())
            if dones >= 4:
                break
            starts += int(done.sum())  # auto-reset: o holds the new episodes' first obs
    finally:
        venv.close()
    assert len(calls) == starts  # one choice per episode, none mid-episode
    assert all(c[student._time] == 0 for c in calls)
