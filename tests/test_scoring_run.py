"""score_grasps and `semgrasp-env score` end to end, on a few grasps of the bundled can."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import REPO
from scoring_grasps import can_grasps

from semgrasp_env import score_grasps
from semgrasp_env.cli import main
from semgrasp_env.cli.score import EXIT_CODES
from semgrasp_env.envs.physics import PhysicsConfig
from semgrasp_env.errors import AssetError, ConfigError
from semgrasp_env.grasp_io import save_grasps
from semgrasp_env.scoring import ResultsError
from semgrasp_env.scoring.results import RECORD_FIELDS

FAST = {"workers": 1, "progress": False}


def lines(out):
    return [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]


@pytest.mark.needs_gl
def test_scores_writes_the_contract_and_resumes(tmp_path):
    grasps = can_grasps(3)
    out = tmp_path / "run"
    s = score_grasps(grasps, out, pictures=1, **FAST)
    # summary.json: the stable contract's keys, and the issue's.
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(s))
    for key in (
        "n",
        "success_rate",
        "ci95",
        "by_object",
        "by_text",
        "hand",
        "policy",
        "protocol",
        "seed",
        "metrics",
    ):
        assert key in on_disk, key
    assert (s["n"], s["hand"], s["policy"], s["protocol"]) == (3, "mano", "scripted", "semgrasp")
    assert s["by_object"]["can"]["n"] == 3
    assert set(s["by_text"]) == {"hold the can", "grab the can from the side"}
    lo, hi = s["ci95"]
    assert 0 <= lo <= s["success_rate"] <= hi <= 1
    for m in ("penetration_cm", "intersection_cm3", "displacement_cm"):
        assert s["metrics"][m]["mean"] is not None and s["metrics"][m]["mean"] >= 0
    assert s["formation_error_m"]["median"] > 0
    rows = lines(out)
    assert len(rows) == 3 and all(list(r) == list(RECORD_FIELDS) for r in rows)
    for r in rows:
        assert r["status"] == "scored" and isinstance(r["success"], bool)
        assert (r["failure"] is None) == r["success"]
        assert r["hand"] == "mano" and r["policy"] == "scripted" and r["seed"] == 0
        assert math.isfinite(r["max_slide_m"]) and r["seconds"] > 0
        assert r["formation_error_m"] > 0  # the keypoints' distance when the close ended
    # The report and its pictures.
    report = (out / "report.md").read_text()
    for png in ("success_by_object", "max_slide", "failures", "physical_metrics"):
        assert (out / "plots" / f"{png}.png").stat().st_size > 5000
        assert f"plots/{png}.png" in report
    pictures = sorted((out / "pictures").glob("*.png"))
    assert [p.name.split("_")[-1] for p in pictures] == ["lifted.png", "reference.png"]
    frame = __import__("matplotlib.image").image.imread(pictures[1])
    assert frame.shape[:2] == (360, 480) and frame[..., :3].std() > 0.05  # not blank
    assert all(f"pictures/{p.name}" in report for p in pictures)
    # A rerun resumes: nothing new; more trials add only the new ones.
    again = score_grasps(grasps, out, pictures=0, **FAST)
    assert again["episodes_run"] == 0 and len(lines(out)) == 3
    assert again["success_rate"] == s["success_rate"]
    more = score_grasps(grasps, out, trials=2, pictures=0, **FAST)
    assert more["episodes_run"] == 3 and more["n"] == 6
    rows = lines(out)
    keys = [(r["id"], r["hand"], r["trial"]) for r in rows]
    assert len(keys) == len(set(keys)) == 6
    # The scripted policy and the env are deterministic: trial 1 repeats trial 0.
    by_key = {(r["id"], r["trial"]): r for r in rows}
    for g in grasps:
        assert by_key[(g.id, 0)]["max_slide_m"] == by_key[(g.id, 1)]["max_slide_m"]
    # Another run in the same folder is refused.
    with pytest.raises(ResultsError, match="another run"):
        score_grasps(grasps, out, seed=1, **FAST)
    # So is a folder scored under other dynamics (the env ids the manifest records).
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["env_ids"] == {"mano": "SemGrasp/MANOLift-v1"}
    manifest["env_ids"]["mano"] = "SemGrasp/MANOLift-v0"
    (out / "run.json").write_text(json.dumps(manifest))
    with pytest.raises(ResultsError, match=r"env_ids.*MANOLift-v0"):
        score_grasps(grasps, out, pictures=0, **FAST)


def test_partly_malformed_file_scores_the_good_entries(tmp_path, capsys):
    good = can_grasps(2)
    path = tmp_path / "grasps.json"
    save_grasps(path, good)
    entries = json.loads(path.read_text())
    bad_shape = dict(entries[0], id="short", hand_pose=entries[0]["hand_pose"][:44])
    teapot = dict(entries[0], id="tea", object="teapot")
    mesh = dict(entries[0], id="ghost", object="meshes/ghost.obj")
    path.write_text(json.dumps([entries[0], bad_shape, teapot, entries[1], mesh]))
    out = tmp_path / "out"
    argv = ["score", str(path), "--out", str(out), "--workers", "1", "--quiet"]
    argv += ["--pictures", "0", "--no-metrics"]
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 1, captured.err
    assert "Traceback" not in captured.out + captured.err
    rows = lines(out)
    scored = [r for r in rows if r["status"] == "scored"]
    rejected = {r["id"]: r for r in rows if r["status"] == "rejected"}
    assert sorted(r["id"] for r in scored) == ["can0", "can1"]
    assert [r["entry"] for r in sorted(scored, key=lambda r: r["id"])] == [0, 3]
    assert set(rejected) == {"short", "tea", "ghost"}
    assert rejected["short"]["entry"] == 1 and "hand_pose" in rejected["short"]["failure"]
    assert "teapot" in rejected["tea"]["failure"]  # the missing object is named
    assert "ghost.obj" in rejected["ghost"]["failure"]
    assert all(r["failure"].startswith("invalid: ") and not r["success"] for r in rejected.values())
    assert "teapot" in captured.out  # and shown on screen
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n"] == 2 and summary["rejected"] == 3 and summary["n_entries"] == 5
    report = (out / "report.md").read_text()
    assert "## Not scored" in report and "teapot" in report
    # A rerun skips both the scored and the rejected entries.
    assert main(argv) == 1
    assert len(lines(out)) == len(rows)
    # Nothing valid at all: exit 2 with the reasons.
    path.write_text(json.dumps([teapot]))
    code = main(["score", str(path), "--out", str(tmp_path / "none"), "--quiet"])
    assert code == 2 and "teapot" in capsys.readouterr().out


def test_unstable_simulation_is_a_recorded_failure(tmp_path):
    # A nearly massless object, a 10 ms step and one solver iteration blow up at once.
    physics = PhysicsConfig(timestep=0.01, frame_skip=2, iterations=1, ls_iterations=1)
    s = score_grasps(
        can_grasps(2),
        tmp_path,
        pictures=0,
        metrics=False,
        env_kwargs={"object_mass": 1e-5, "physics": physics},
        **FAST,
    )
    assert s["failures"] == {"unstable": 2} and s["errors"] == 0
    assert [r["failure"] for r in lines(tmp_path)] == ["unstable", "unstable"]
    assert "Nan, Inf or huge value" in (tmp_path / "score.log").read_text()


def test_an_exception_while_scoring_is_recorded_and_the_run_goes_on(tmp_path, monkeypatch):
    import semgrasp_env.scoring.worker as worker

    real = worker.run_episode

    def flaky(env, policy, index, seed, **kw):
        if env.unwrapped.grasps[index].id == "can1":
            raise RuntimeError("solver exploded")
        return real(env, policy, index, seed, **kw)

    monkeypatch.setattr(worker, "run_episode", flaky)
    s = score_grasps(can_grasps(3), tmp_path, pictures=0, metrics=False, **FAST)
    rows = {r["id"]: r for r in lines(tmp_path)}
    assert rows["can1"]["status"] == "error"
    assert rows["can1"]["failure"] == "error: RuntimeError: solver exploded"
    assert rows["can0"]["status"] == rows["can2"]["status"] == "scored"
    assert (s["n"], s["errors"]) == (2, 1)
    assert "solver exploded" in (tmp_path / "score.log").read_text()


def test_two_workers_give_the_same_results(tmp_path):
    grasps = can_grasps(4)
    a = score_grasps(grasps, tmp_path / "one", pictures=0, **FAST)
    b = score_grasps(grasps, tmp_path / "two", pictures=0, workers=2, progress=False)
    strip = [
        sorted(json.dumps({k: v for k, v in r.items() if k != "seconds"}) for r in lines(d))
        for d in (tmp_path / "one", tmp_path / "two")
    ]
    assert strip[0] == strip[1]
    assert a["success_rate"] == b["success_rate"] and a["metrics"] == b["metrics"]


def test_policy_choices(tmp_path, monkeypatch):
    from semgrasp_env.scoring import policy as policy_mod

    grasps = can_grasps(1)
    with monkeypatch.context() as patch:  # as if nothing were shipped
        patch.setattr(policy_mod, "shipped_policy_dir", lambda hand: tmp_path / "none" / hand)
        with pytest.raises(AssetError, match="no trained policy is shipped for the mano hand"):
            score_grasps(grasps, tmp_path / "a", policy="mano", **FAST)
    with pytest.raises(ConfigError, match="drives the shadow hand"):
        score_grasps(grasps, tmp_path / "b", policy="shadow", **FAST)
    with pytest.raises(AssetError, match="not found"):
        score_grasps(grasps, tmp_path / "c", policy=tmp_path / "nope.zip", **FAST)
    with pytest.raises(ConfigError, match="unknown hand"):
        score_grasps(grasps, tmp_path / "d", hand="left", **FAST)
    assert not (tmp_path / "a").exists()  # a bad choice fails before any work


def test_a_ppo_zip_with_its_vecnormalize_stats_drives_the_hand(tmp_path):
    """A (tiny, untrained) SB3 PPO model saved with VecNormalize statistics beside it."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from semgrasp_env.scoring.envs import make_env

    grasps = can_grasps(2)
    venv = VecNormalize(DummyVecEnv([lambda: make_env("mano", grasps)]))
    venv.obs_rms.mean = np.full(venv.observation_space.shape, 0.25)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=16,
        batch_size=16,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [8]},
    )
    folder = tmp_path / "policy"
    folder.mkdir()
    model.save(folder / "model.zip")
    venv.save(folder / "vecnormalize.pkl")
    venv.close()
    s = score_grasps(grasps, tmp_path / "out", policy=folder, pictures=0, metrics=False, **FAST)
    assert s["n"] == 2 and s["errors"] == 0 and s["policy"] == str(folder)
    # The statistics are applied: the normaliser the policy holds is the saved one.
    from semgrasp_env.scoring.policy import load_policy, resolve_policy

    env = make_env("mano", grasps)
    policy = load_policy(resolve_policy(folder, "mano"), env)
    assert policy._vec_normalize.obs_rms.mean[0] == pytest.approx(0.25)
    obs, _ = env.reset(seed=0, options={"grasp_index": 0})
    a1, _ = policy.predict(obs, deterministic=True)
    a2, _ = policy.predict(obs, deterministic=True)
    assert a1.shape == env.action_space.shape and np.array_equal(a1, a2)
    env.close()


def test_exit_codes_are_documented(capsys):
    with pytest.raises(SystemExit):
        main(["score", "--help"])
    text = capsys.readouterr().out
    for code, meaning in EXIT_CODES.items():
        assert f"{code}" in text and meaning.split()[0] in text
    readme = (REPO / "docs" / "scoring.md").read_text()  # the exit codes moved from the README
    assert "semgrasp-env score" in readme and "130" in readme


@pytest.mark.needs_gl
def test_both_hands_are_scored_and_reported_apart(tmp_path):
    s = score_grasps(can_grasps(2), tmp_path, hand="both", pictures=1, **FAST)
    assert s["hand"] == "both" and s["hands"] == ["mano", "shadow"] and s["n"] == 4
    assert {h: b["n"] for h, b in s["by_hand"].items()} == {"mano": 2, "shadow": 2}
    rows = lines(tmp_path)
    assert sorted((r["hand"], r["id"]) for r in rows) == [
        ("mano", "can0"),
        ("mano", "can1"),
        ("shadow", "can0"),
        ("shadow", "can1"),
    ]
    # The hands differ: their own geometry gives their own metrics and episodes.
    by = {(r["hand"], r["id"]): r for r in rows}
    assert by[("mano", "can0")]["penetration_cm"] != by[("shadow", "can0")]["penetration_cm"]
    assert by[("shadow", "can0")]["reference_residual_m"] > 0  # retargeted, not exact
    report = (tmp_path / "report.md").read_text()
    assert "## By object (mano)" in report and "## By object (shadow)" in report
    assert len(list((tmp_path / "pictures").glob("shadow_*.png"))) == 2


def test_best_policy_is_the_shipped_one_only_where_its_card_beats_the_scripted(
    tmp_path, monkeypatch
):
    from semgrasp_env.scoring import policy as policy_mod

    monkeypatch.setattr(policy_mod, "shipped_policy_dir", lambda hand: tmp_path / hand)
    assert policy_mod.best_policy("mano") == "scripted"  # nothing shipped
    folder = tmp_path / "mano"
    folder.mkdir()
    (folder / "model.zip").write_bytes(b"PK")  # resolving checks presence, not content
    assert policy_mod.best_policy("mano") == "scripted"  # no measurement in its card

    def card(policy_rate, scripted_rate, **meta):
        heldout = {"n": 18, "policy_success_rate": policy_rate}
        heldout["scripted_success_rate"] = scripted_rate
        meta["evaluation"] = {"held-out": heldout}
        (folder / "policy.json").write_text(json.dumps(meta))

    card(0.6, 0.5)  # 10 points above: the margin of "beats the scripted baseline"
    assert policy_mod.best_policy("mano") == "mano"
    card(0.6, 0.5, env_id="SemGrasp/MANOLift-v1")
    assert policy_mod.best_policy("mano") == "mano"
    card(0.6, 0.5, env_id="SemGrasp/MANOLift-v0")  # measured under other dynamics
    assert policy_mod.best_policy("mano") == "scripted"
    card(0.55, 0.5)
    assert policy_mod.best_policy("mano") == "scripted"
    card(0.3, 0.4)
    assert policy_mod.best_policy("mano") == "scripted"


@pytest.mark.skipif(
    not (REPO / "policies" / "mano" / "model.zip").is_file(), reason="no MANO policy shipped"
)
def test_the_shipped_mano_policy_scores_deterministically(tmp_path, monkeypatch):
    """Also: its episodes run on one torch thread, and an in-process run gives the
    caller's thread count back."""
    import torch

    from semgrasp_env.scoring import worker

    seen = []

    def recording(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return run_episode(*args, **kwargs)

    run_episode = worker.run_episode
    monkeypatch.setattr(worker, "run_episode", recording)
    grasps = can_grasps(1)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        a = score_grasps(grasps, tmp_path / "a", policy="mano", **FAST)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
    assert seen == [1]
    score_grasps(grasps, tmp_path / "b", policy="mano", **FAST)
    assert a["policy"] == "mano" and a["n"] == 1
    strip = ("seconds",)
    rows = [{k: v for k, v in lines(tmp_path / d)[0].items() if k not in strip} for d in "ab"]
    assert rows[0] == rows[1]


def test_max_penetration_fails_a_held_grasp_given_inside_the_object(tmp_path):
    """A bundled can grasp and its copy moved 3 cm into the can both lift (the hand stops on
    the surface); with max_penetration_cm the copy, whose pose as given is centimetres
    inside the can, fails as "penetrating". Its depth is the MANO-like hand's whichever
    hand lifts, so the Shadow record carries the same number."""
    import dataclasses

    from semgrasp_env.grasp_io import load_grasps
    from semgrasp_env.mano.kinematics import palm_normal

    base = next(
        g for g in load_grasps(REPO / "assets" / "grasps" / "default.npz") if g.object == "can"
    )
    into = dataclasses.replace(
        base, id="into", transl=base.transl + 0.03 * palm_normal(base.keypoints())
    )
    plain = score_grasps([base, into], tmp_path / "plain", metrics=False, pictures=0, **FAST)
    assert plain["successes"] == 2 and plain["max_penetration_cm"] is None
    assert all(r["grasp_penetration_cm"] is None for r in lines(tmp_path / "plain"))

    s = score_grasps(
        [base, into],
        tmp_path / "gated",
        hand="both",
        pictures=0,
        max_penetration_cm=0.5,
        **FAST,
    )
    assert s["max_penetration_cm"] == 0.5
    rows = {(r["id"], r["hand"]): r for r in lines(tmp_path / "gated")}
    mano_base, mano_into = rows[(base.id, "mano")], rows[("into", "mano")]
    assert mano_base["success"] and mano_base["grasp_penetration_cm"] <= 0.5
    assert not mano_into["success"] and mano_into["failure"] == "penetrating"
    assert mano_into["grasp_penetration_cm"] > 1.0
    assert mano_into["max_slide_m"] < 0.04  # it held: only the rule fails it
    for r in (mano_base, mano_into):  # the MANO hand's own penetration metric is that depth
        assert r["grasp_penetration_cm"] == r["penetration_cm"]
    for gid in (base.id, "into"):
        assert rows[(gid, "shadow")]["grasp_penetration_cm"] == pytest.approx(
            rows[(gid, "mano")]["grasp_penetration_cm"]
        )
    assert not rows[("into", "shadow")]["success"]
    assert "0.5 cm into the object" in (tmp_path / "gated" / "report.md").read_text()

    # Another rule in the same folder is another run: refused, not mixed.
    with pytest.raises(ResultsError, match="max_penetration_cm"):
        score_grasps([base, into], tmp_path / "gated", hand="both", pictures=0, **FAST)
    # A grasp given as keypoints only has no MANO pose to measure: a clear error record.
    keypoints_only = dataclasses.replace(
        base, id="kp", global_orient=None, transl=None, hand_pose=None, joints=base.keypoints()
    )
    score_grasps(
        [keypoints_only],
        tmp_path / "kp",
        hand="shadow",
        metrics=False,
        pictures=0,
        max_penetration_cm=0.5,
        **FAST,
    )
    (row,) = lines(tmp_path / "kp")
    assert row["status"] == "error" and "only keypoints" in row["failure"]
    for bad in (-1, "0.5", True, float("nan")):
        with pytest.raises(ConfigError, match="max_penetration_cm"):
            score_grasps([base], tmp_path / "bad", max_penetration_cm=bad, **FAST)
