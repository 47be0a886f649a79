"""PPO lift policies: tiny training runs, saving, loading, evaluation, configs, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from conftest import REPO
from semgrasp_env.policies import layout
from semgrasp_env.policies.errors import ConfigError, PolicyFileError

from semgrasp_env import load_grasps, policies, save_grasps
from semgrasp_env.cli import main
from semgrasp_env.controllers import ScriptedGrasp

GRASPS = REPO / "tests" / "data" / "can_power.json"
RESIDUAL = "semgrasp_env.controllers.ScriptedResidual"
TINY = [
    "n_envs=2",
    "n_steps=128",
    "batch_size=128",
    "n_epochs=1",
    "policy_kwargs=dict(net_arch=[32, 32])",
]
TINY_OVERRIDES = {
    "n_envs": 2,
    "n_steps": 128,
    "batch_size": 128,
    "n_epochs": 1,
    "policy_kwargs": "dict(net_arch=[32, 32])",
}


@pytest.fixture(scope="module")
def grasp_pair(tmp_path_factory):
    """Two grasp files: the can grasp twice (train) and once under another id (held out)."""
    folder = tmp_path_factory.mktemp("grasps")
    (base,) = load_grasps(GRASPS)
    train = folder / "train.json"
    heldout = folder / "heldout.json"
    save_grasps(train, [base.replace(id="a"), base.replace(id="b")])
    save_grasps(heldout, [base.replace(id="held")])
    return train, heldout


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, grasp_pair):
    """A tiny MANO run made through the CLI: 1024 steps, evaluations and checkpoints."""
    train, heldout = grasp_pair
    out = tmp_path_factory.mktemp("runs") / "mano"
    code = main(
        ["train", "--hand", "mano", "--grasps", str(train), "--eval-grasps", str(heldout),
         "--timesteps", "1024", "--out", str(out), "--seed", "3", "--eval-freq", "512",
         "--checkpoint-freq", "512", "--no-progress", "--hyperparams", *TINY]
    )  # fmt: skip
    assert code == 0
    return out


def test_run_folder_holds_model_stats_metadata_logs(run_dir, grasp_pair):
    for name in (layout.MODEL, layout.VECNORMALIZE, layout.METADATA, layout.CONFIG):
        assert (run_dir / name).is_file(), name
    assert (run_dir / layout.BEST_DIR / layout.BEST_MODEL).is_file()
    assert (run_dir / layout.BEST_DIR / layout.VECNORMALIZE).is_file()
    ckpt = run_dir / layout.CHECKPOINT_DIR / "rl_model_1024_steps.zip"
    assert ckpt.is_file() and layout.checkpoint_stats(ckpt).is_file()
    assert list((run_dir / layout.TENSORBOARD_DIR).glob("PPO_1/events.out.tfevents.*"))
    meta = json.loads((run_dir / layout.METADATA).read_text())
    assert meta["hand"] == "mano" and meta["env_id"] == "SemGrasp/MANOLift-v1"
    assert meta["timesteps"] == 1024 and meta["seed"] == 3 and meta["n_envs"] == 2
    assert meta["grasps"]["n"] == 2 and meta["eval_grasps"]["n"] == 1
    assert meta["eval_grasps"]["is_training_set"] is False
    assert meta["hyperparams"]["n_steps"] == 128 and meta["wall_time_s"] > 0
    # config.yml is rl-zoo3 format: keyed by env id, readable back.
    config = yaml.safe_load((run_dir / layout.CONFIG).read_text())
    assert config["SemGrasp/MANOLift-v1"]["n_epochs"] == 1
    with np.load(run_dir / layout.EVAL_DIR / layout.EVALUATIONS) as log:
        assert list(log["timesteps"]) == [512, 1024]
        assert log["successes"].shape == (2, 1)  # each held-out grasp once per evaluation
        assert log["results"].shape == (2, 1)


def test_tensorboard_has_success_rate_and_reward_terms(run_dir):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (events,) = (run_dir / layout.TENSORBOARD_DIR / "PPO_1").glob("events.out.tfevents.*")
    acc = EventAccumulator(str(events))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"eval/success_rate", "eval/mean_reward", "rollout/ep_rew_mean"} <= tags
    assert {"reward/keypoints", "reward/slide", "reward/lift", "reward/success"} <= tags
    reasons = [t for t in tags if t.startswith("failure/")]
    assert {"failure/success", "failure/dropped", "failure/slid"} <= set(reasons)
    last = [acc.Scalars(t)[-1] for t in reasons]
    assert len({e.step for e in last}) == 1  # all logged at the same rollout
    assert sum(e.value for e in last) == pytest.approx(1.0)


def test_loaded_policy_is_deterministic_and_normalises(run_dir):
    policy = policies.load(run_dir)
    assert policy.hand == "mano" and policy.vecnormalize_path is not None
    env = policies.make_env("mano", GRASPS)
    obs, _ = env.reset(seed=0)
    for _ in range(30):  # an observation with the fingers moving
        obs, *_ = env.step(policy(obs))
    a1, _ = policy.predict(obs, deterministic=True)
    a2, _ = policy.predict(obs.copy(), deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    assert a1.shape == env.action_space.shape
    # The saved statistics are applied: the action is the model's on the normalised obs.
    rms = policy._vec_normalize.obs_rms
    clip = policy._vec_normalize.clip_obs
    normalised = np.clip((obs - rms.mean) / np.sqrt(rms.var + 1e-8), -clip, clip)
    expected, _ = policy.model.predict(normalised.astype(np.float32), deterministic=True)
    # Trained as residuals on the scripted baseline (the shipped config): added back.
    assert policy.metadata["env_wrapper"] == "semgrasp_env.controllers.ScriptedResidual"
    expected = np.clip(ScriptedGrasp.for_hand("mano")(obs) + expected, -1.0, 1.0)
    np.testing.assert_allclose(a1, expected, atol=1e-6)
    raw, _ = policy.model.predict(obs.astype(np.float32), deterministic=True)
    assert not np.allclose(raw, a1)
    # Batches work too; sampling differs from the mean action.
    batch, _ = policy.predict(np.stack([obs, obs]))
    np.testing.assert_allclose(batch[0], a1, atol=1e-6)
    sampled, _ = policy.predict(obs, deterministic=False)
    assert not np.allclose(sampled, a1)
    env.close()


def test_evaluate_and_compare_side_by_side(run_dir, grasp_pair):
    train, _ = grasp_pair
    policy = policies.load(run_dir)
    cmp = policies.compare(policy, train, label="training")
    assert cmp.policy.n == cmp.scripted.n == 2
    assert [o.id for o in cmp.policy.outcomes] == ["a", "b"]
    assert cmp.scripted.policy == "scripted"
    for o in (*cmp.policy.outcomes, *cmp.scripted.outcomes):
        assert o.success == (o.failure is None) and 0 < o.steps <= 150
    # Deterministic: the same evaluation twice gives the same outcomes.
    again = policies.evaluate(policy, train)
    assert again.outcomes == cmp.policy.outcomes
    table = policies.format_comparison([cmp])
    assert "training" in table and "mano" in table
    lo, hi = cmp.policy.ci95
    assert 0 <= lo <= cmp.policy.success_rate <= hi <= 1


def test_evaluate_runs_the_policy_on_one_torch_thread(run_dir, grasp_pair):
    """A small MLP on several threads is several times slower beside any other work."""
    import torch

    policy = policies.load(run_dir)
    seen = []

    class Recording:
        hand = "mano"

        def predict(self, obs, deterministic=True):
            seen.append(torch.get_num_threads())
            return policy.predict(obs, deterministic=deterministic)

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        result = policies.evaluate(Recording(), grasp_pair[1])
        assert result.n == 1 and seen and set(seen) == {1}
        assert torch.get_num_threads() == 2  # put back afterwards
    finally:
        torch.set_num_threads(before)


def test_resume_continues_the_run_and_its_learning_curve(run_dir, tmp_path, grasp_pair):
    import shutil

    train, heldout = grasp_pair
    out = tmp_path / "resumed"
    shutil.copytree(run_dir, out)
    ckpt = out / layout.CHECKPOINT_DIR / "rl_model_512_steps.zip"
    # Each checkpoint records the wall time so far, so a run killed without warning keeps it.
    record = json.loads(layout.checkpoint_record(ckpt).read_text())
    first = json.loads((out / layout.METADATA).read_text())
    assert record["timesteps"] == 512 and 0 < record["wall_time_s"] <= first["wall_time_s"]
    record["wall_time_s"] = 1000.0  # as if the first 512 steps had taken 1000 s
    layout.checkpoint_record(ckpt).write_text(json.dumps(record))
    result = policies.train(
        "mano", train, out, timesteps=1536, resume=ckpt, eval_grasps=heldout, seed=3,
        overrides=TINY_OVERRIDES, eval_freq=512, checkpoint_freq=0, progress_bar=False,
    )  # fmt: skip
    assert result.timesteps == 1536
    with np.load(out / layout.EVAL_DIR / layout.EVALUATIONS) as log:
        # The evaluation at 1024 of the first run is dropped (after the checkpoint).
        assert list(log["timesteps"]) == [512, 1024, 1536]
    meta = json.loads((out / layout.METADATA).read_text())
    assert meta["timesteps"] == 1536 and meta["resumed_from"] == str(ckpt)
    assert 1000.0 < meta["wall_time_s"] < 1000.0 + first["wall_time_s"] * 10
    assert meta["commands"] == first["commands"]  # the Python API records no command
    assert policies.load(out).model.num_timesteps == 1536
    # A run folder resumes from the newer of its final model and its latest checkpoint.
    result = policies.train(
        "mano", train, out, timesteps=1792, resume=out, eval_grasps=heldout, seed=3,
        overrides=TINY_OVERRIDES, eval_freq=0, checkpoint_freq=0, progress_bar=False,
    )  # fmt: skip
    meta = json.loads((out / layout.METADATA).read_text())
    assert meta["resumed_from"] == str(out / layout.MODEL) and result.timesteps == 1792


def test_same_seed_same_policy(tmp_path):
    def params(out, seed):
        policies.train(
            "mano", GRASPS, out, timesteps=256, seed=seed, overrides=TINY_OVERRIDES,
            eval_freq=0, checkpoint_freq=0, progress_bar=False,
        )  # fmt: skip
        model = policies.load(out).model
        return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])

    a, b, c = params(tmp_path / "a", 1), params(tmp_path / "b", 1), params(tmp_path / "c", 2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_shadow_tiny_run_loads_and_acts(tmp_path):
    out = tmp_path / "shadow"
    policies.train(
        "shadow", GRASPS, out, timesteps=256, overrides=TINY_OVERRIDES, eval_freq=256,
        checkpoint_freq=0, progress_bar=False,
    )  # fmt: skip
    policy = policies.load(out)
    assert policy.hand == "shadow"
    result = policies.evaluate(policy, GRASPS)
    assert result.hand == "shadow" and result.n == 1


def test_grasp_cycle_visits_each_grasp_once_per_evaluation():
    (base,) = load_grasps(GRASPS)
    grasps = [base.replace(id=i) for i in "xyz"]
    env = policies.make_env("mano", grasps, cycle=True)
    seen = []
    for _ in range(2):  # like evaluate_policy: a reset, then auto-resets after each episode
        _, info = env.reset()
        for _ in range(3):
            seen.append(info["grasp_id"])
            env.step(np.zeros(env.action_space.shape))
            _, info = env.reset()
    assert seen == ["x", "y", "z", "x", "y", "z"]
    env.close()


def test_ship_writes_a_loadable_policy_with_a_model_card(run_dir, grasp_pair, tmp_path):
    from semgrasp_env.policies.shipping import ship

    _, heldout = grasp_pair
    dest = ship(run_dir, "mano", heldout=heldout, dest=tmp_path / "mano", notes=["seen on X"])
    for name in (layout.MODEL, layout.VECNORMALIZE, layout.METADATA, layout.EVALUATIONS):
        assert (dest / name).is_file(), name
    card = (dest / "MODEL_CARD.md").read_text()
    assert "semgrasp-env train --hand mano" in card  # the command to reproduce
    assert "held-out" in card and "training" in card and "1,024" in card
    assert "- note: seen on X" in card
    shipped = policies.load(dest)
    obs = np.linspace(-1, 1, shipped.model.observation_space.shape[0])
    np.testing.assert_array_equal(shipped(obs), policies.load(run_dir)(obs))
    meta = json.loads((dest / layout.METADATA).read_text())
    assert meta["evaluation"]["held-out"]["n"] == 1 and meta["notes"] == ["seen on X"]
    with pytest.raises(ConfigError, match="not shadow"):
        ship(run_dir, "shadow", heldout=heldout, dest=tmp_path / "shadow")


# ---------------------------------------------------------------- errors


def test_load_errors_name_the_file_and_the_fix(tmp_path, run_dir):
    with pytest.raises(PolicyFileError, match="does not exist"):
        policies.load(tmp_path / "nowhere")
    with pytest.raises(PolicyFileError, match="holds no policy"):
        policies.load(tmp_path)
    (tmp_path / "model.txt").write_text("x")
    with pytest.raises(PolicyFileError, match=r"\.zip"):
        policies.load(tmp_path / "model.txt")
    (tmp_path / "broken.zip").write_text("not a zip")
    (tmp_path / "vecnormalize.pkl").write_bytes((run_dir / layout.VECNORMALIZE).read_bytes())
    with pytest.raises(PolicyFileError, match="cannot read the PPO model"):
        policies.load(tmp_path / "broken.zip")
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "model.zip").write_bytes((run_dir / layout.MODEL).read_bytes())
    (lone / "policy.json").write_text(json.dumps({"normalize": True}))
    with pytest.raises(PolicyFileError, match=r"VecNormalize statistics .* missing"):
        policies.load(lone)


def test_the_scripted_baseline_keeps_the_squeeze_the_policy_was_trained_with(run_dir, tmp_path):
    """Residual policies add ScriptedGrasp back: squeeze 0 for -v1 runs (policy.json says
    so); a -v0 run (no press then, squeeze 0.3) keeps its 0.3 even without the field."""
    policy = policies.load(run_dir)
    assert policy.metadata["scripted_squeeze"] == 0.0 and not policy.trained_on_v0
    assert policy._scripted.squeeze == 0.0
    old = tmp_path / "v0"
    old.mkdir()
    for name in (layout.MODEL, layout.VECNORMALIZE):
        (old / name).write_bytes((run_dir / name).read_bytes())
    meta = json.loads((run_dir / layout.METADATA).read_text())
    meta["env_id"] = meta["env_id"].replace("-v1", "-v0")
    del meta["scripted_squeeze"]
    (old / layout.METADATA).write_text(json.dumps(meta))
    v0 = policies.load(old)
    assert v0.trained_on_v0 and v0._scripted.squeeze == 0.3
    env = policies.make_env("mano", GRASPS)
    obs, _ = env.reset(seed=0)
    for _ in range(40):  # into the close, where the squeeze acts
        obs, *_ = env.step(policy(obs))
    env.close()
    assert not np.allclose(v0(obs), policy(obs))  # the baselines differ, the model is one


def test_shipped_names_load_or_say_they_are_not_shipped_yet():
    for name in policies.SHIPPED:
        if (policies.loading.shipped_dir(name) / layout.MODEL).is_file():
            assert policies.load(name).hand == name
        else:
            with pytest.raises(PolicyFileError, match="not been trained and shipped yet"):
                policies.load(name)


def test_policy_refuses_observations_of_another_hand(run_dir):
    policy = policies.load(run_dir)
    with pytest.raises(PolicyFileError, match="does not fit this policy"):
        policy.predict(np.zeros(173))
    with pytest.raises(PolicyFileError, match="does not fit"):
        policies.evaluate(policy, GRASPS, hand="shadow")


def test_train_refuses_bad_input(tmp_path, run_dir):
    with pytest.raises(ConfigError, match="already holds a trained model"):
        policies.train("mano", GRASPS, run_dir, timesteps=10)
    with pytest.raises(ConfigError, match="unknown hand"):
        policies.train("allegro", GRASPS, tmp_path / "x", timesteps=10)
    with pytest.raises(PolicyFileError, match="does not exist"):
        policies.train("mano", GRASPS, tmp_path / "x", resume=tmp_path / "none.zip")
    with pytest.raises(PolicyFileError, match=r"has no model\.zip of a finished run"):
        policies.train("mano", GRASPS, tmp_path / "x", resume=tmp_path)
    assert not (tmp_path / "x").exists()
    ckpt = run_dir / layout.CHECKPOINT_DIR / "rl_model_512_steps.zip"
    with pytest.raises(PolicyFileError, match=r"cannot resume.*shadow"):
        policies.train("shadow", GRASPS, tmp_path / "s", resume=ckpt, overrides=TINY_OVERRIDES)
    # The CLI turns them into exit code 2 with the message.
    assert main(["train", "--hand", "mano", "--grasps", str(tmp_path / "no.json"),
                 "--out", str(tmp_path / "y")]) == 2  # fmt: skip


# ---------------------------------------------------------------- hyperparameters


def test_shipped_config_is_valid_rl_zoo_format_for_both_envs():
    table = yaml.safe_load(policies.DEFAULT_CONFIG.read_text())
    assert set(policies.HAND_ENV_IDS.values()) <= set(table)
    for env_id in policies.HAND_ENV_IDS.values():
        hp = policies.read_hyperparams(None, env_id)
        assert hp.normalize and hp.n_timesteps <= 5_000_000
        assert hp.normalize_kwargs["gamma"] == hp.ppo_kwargs["gamma"]
        assert isinstance(table[env_id]["policy_kwargs"], str)  # rl-zoo3 evaluates it
        assert isinstance(hp.ppo_kwargs["policy_kwargs"]["net_arch"], dict)


def test_hyperparams_parsing_like_rl_zoo(tmp_path):
    from semgrasp_env.policies.hyperparams import LinearSchedule, parse_value

    f = tmp_path / "ppo.yml"
    f.write_text(
        "default:\n  n_timesteps: !!float 2e4\n  policy: MlpPolicy\n"
        "SemGrasp/MANOLift-v1:\n  n_timesteps: !!float 1e5\n"
        '  normalize: "dict(norm_reward=False)"\n'
        "  learning_rate: lin_1e-3\n  n_steps: 64\n  batch_size: 32\n"
        '  policy_kwargs: "dict(activation_fn=nn.ReLU, net_arch=[64, 64], log_std_init=-2)"\n'
    )
    hp = policies.read_hyperparams(f, "SemGrasp/MANOLift-v1")
    assert hp.n_timesteps == 100_000 and hp.normalize
    assert hp.normalize_kwargs == {"norm_reward": False}
    assert policies.read_hyperparams(f, "SemGrasp/MANOLift-v1", {"learning_rate": "1e-4"}
                                     ).ppo_kwargs["learning_rate"] == 1e-4  # fmt: skip
    lr = hp.ppo_kwargs["learning_rate"]
    assert isinstance(lr, LinearSchedule) and lr(1.0) == 1e-3 and lr(0.5) == 5e-4
    import torch

    assert hp.ppo_kwargs["policy_kwargs"]["activation_fn"] is torch.nn.ReLU
    assert hp.ppo_kwargs["policy_kwargs"]["log_std_init"] == -2
    assert policies.read_hyperparams(f, "SemGrasp/ShadowLift-v1").n_timesteps == 20_000
    with pytest.raises(ConfigError, match="only literals"):
        parse_value("__import__('os').system('true')")
    with pytest.raises(ConfigError, match="only literals"):
        parse_value("dict(a=open('x'))")


@pytest.mark.parametrize(
    ("entry", "match"),
    [
        ({"policy": "MlpPolicy"}, "n_timesteps is missing"),
        ({"n_timesteps": 10, "n_stepz": 3}, "unknown PPO hyperparameter"),
        ({"n_timesteps": 10, "env_wrapper": "x"}, "env_wrapper .x. is not supported"),
        ({"n_timesteps": 10, "frame_stack": 4}, "does not support"),
        ({"n_timesteps": 10, "seed": 1}, "set by the training code"),
        ({"n_timesteps": 10, "n_steps": 100, "batch_size": 64}, "not a multiple"),
        ({"n_timesteps": 10, "learning_rate": "exp_1"}, "lin_<initial>"),
        ({"n_timesteps": 10, "normalize": "dict(norm_x=1)"}, "unknown VecNormalize"),
        ({"n_timesteps": -5}, "positive"),
        ({"n_timesteps": 10, "env_kwargs": {"grasps": "a.npz"}}, "pass --grasps"),
        ({"n_timesteps": 10, "env_wrapper": {RESIDUAL: {"action": "hands"}}}, "action 'hands'"),
        ({"n_timesteps": 10, "env_wrapper": {RESIDUAL: {"actoin": "digits"}}}, "unknown env_"),
        ({"n_timesteps": 10, "env_wrapper": {RESIDUAL: {"squeeze_range": 0}}}, "positive"),
        ({"n_timesteps": 10, "env_wrapper": {RESIDUAL: {"squeeze": 3}}}, r"in \[0, 2\]"),
        ({"n_timesteps": 10, "env_wrapper": [RESIDUAL, RESIDUAL]}, "lists 2 wrappers"),
        ({"n_timesteps": 10, "env_wrapper": {RESIDUAL: 3}}, "use a class path"),
    ],
)
def test_hyperparams_errors(tmp_path, entry, match):
    f = tmp_path / "ppo.yml"
    f.write_text(yaml.safe_dump({"SemGrasp/MANOLift-v1": entry}))
    with pytest.raises(ConfigError, match=match):
        policies.read_hyperparams(f, "SemGrasp/MANOLift-v1")


def test_hyperparams_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        policies.read_hyperparams(tmp_path / "no.yml", "SemGrasp/MANOLift-v1")
    f = tmp_path / "ppo.yml"
    f.write_text("CartPole-v1:\n  n_timesteps: 10\n")
    with pytest.raises(ConfigError, match="no entry for 'SemGrasp/MANOLift-v1'"):
        policies.read_hyperparams(f, "SemGrasp/MANOLift-v1")


def test_loads_a_model_in_rl_zoo_layout_without_metadata(run_dir, tmp_path):
    """rl-zoo3 saves ENV.zip with ENV/vecnormalize.pkl and no policy.json."""
    zoo = tmp_path / "ppo" / "SemGrasp-MANOLift-v1_1"
    (zoo / "SemGrasp-MANOLift-v1").mkdir(parents=True)
    (zoo / "SemGrasp-MANOLift-v1.zip").write_bytes((run_dir / layout.MODEL).read_bytes())
    (zoo / "SemGrasp-MANOLift-v1" / layout.VECNORMALIZE).write_bytes(
        (run_dir / layout.VECNORMALIZE).read_bytes()
    )
    # rl-zoo3's config.yml: an OrderedDict of the hyperparameters, env_wrapper among them.
    (zoo / "SemGrasp-MANOLift-v1" / "config.yml").write_text(
        "!!python/object/apply:collections.OrderedDict\n- - - env_wrapper\n"
        "    - semgrasp_env.controllers.ScriptedResidual\n  - - n_envs\n    - 4\n"
    )
    policy = policies.load(zoo / "SemGrasp-MANOLift-v1.zip")
    assert policy.hand == "mano" and policy.env_id == "SemGrasp/MANOLift-v1"
    assert policy.metadata["env_wrapper_kwargs"] == {}
    # rl-zoo3's form with keywords is read too; this 51-D model does not fit the digit action.
    (zoo / "SemGrasp-MANOLift-v1" / "config.yml").write_text(
        "!!python/object/apply:collections.OrderedDict\n- - - env_wrapper\n"
        "    - semgrasp_env.controllers.ScriptedResidual:\n        action: digits\n"
    )
    with pytest.raises(PolicyFileError, match="trained with the digit action"):
        policies.load(zoo / "SemGrasp-MANOLift-v1.zip")
    assert policy.vecnormalize_path == zoo / "SemGrasp-MANOLift-v1" / layout.VECNORMALIZE
    reference = policies.load(run_dir)
    obs = np.linspace(-1, 1, reference.model.observation_space.shape[0])
    np.testing.assert_array_equal(policy(obs), reference(obs))


def test_wrapper_keywords_in_rl_zoo_forms(tmp_path):
    """env_wrapper as a path, {path: kwargs} or a list of one: the same wrapper."""
    f = tmp_path / "ppo.yml"
    for value, kwargs in [
        (RESIDUAL, {}),
        ({RESIDUAL: {"action": "digits"}}, {"action": "digits"}),
        ([{RESIDUAL: {"action": "digits", "squeeze_range": 0.5}}],
         {"action": "digits", "squeeze_range": 0.5}),
        ([RESIDUAL], {}),
    ]:  # fmt: skip
        f.write_text(
            yaml.safe_dump({"SemGrasp/MANOLift-v1": {"n_timesteps": 10, "env_wrapper": value}})
        )
        hp = policies.read_hyperparams(f, "SemGrasp/MANOLift-v1")
        assert hp.residual and dict(hp.residual_kwargs) == kwargs


def test_a_digit_action_policy_trains_loads_and_acts_in_the_plain_env(tmp_path):
    """Trained with ScriptedResidual(action="digits"): an 11-D model; loaded, it acts in
    the env's own action space, as clip(scripted + DigitAction(model action), -1, 1)."""
    from semgrasp_env.controllers import DigitAction
    from semgrasp_env.envs.hands import lift_hand

    config = tmp_path / "ppo.yml"
    config.write_text(yaml.safe_dump({"SemGrasp/ShadowLift-v2": {
        "n_timesteps": 256, "normalize": True, "policy": "MlpPolicy",
        "env_wrapper": {RESIDUAL: {"action": "digits", "squeeze_range": 0.5}},
    }}))  # fmt: skip
    out = tmp_path / "digits"
    policies.train(
        "shadow", GRASPS, out, config=config, timesteps=256, overrides=TINY_OVERRIDES,
        eval_freq=256, checkpoint_freq=0, progress_bar=False,
    )  # fmt: skip
    meta = json.loads((out / layout.METADATA).read_text())
    assert meta["action_size"] == 11
    assert meta["env_wrapper_kwargs"] == {"action": "digits", "squeeze_range": 0.5}
    policy = policies.load(out)
    env = policies.make_env("shadow", GRASPS)
    policy.check_env(env)  # the env's 24-D action, not the model's 11
    obs, _ = env.reset(seed=0)
    for _ in range(40):  # into the close, where the digit squeezes act
        obs, *_ = env.step(policy(obs))
    env.close()
    raw, _ = policy.model.predict(policy.normalize(obs), deterministic=True)
    digits = DigitAction(lift_hand("shadow"), squeeze_range=0.5)
    expected = np.clip(ScriptedGrasp.for_hand("shadow")(obs) + digits(obs, raw), -1, 1)
    np.testing.assert_allclose(policy(obs), expected, atol=1e-6)
    assert policy(obs).shape == (24,)
    assert policies.evaluate(policy, GRASPS).n == 1


def test_randomised_training_keeps_the_evaluations_plain(tmp_path, monkeypatch):
    from semgrasp_env.policies import environment

    from semgrasp_env.envs.randomization import DomainRandomization

    made = []
    real = environment.make_env

    def spy(hand, grasps, **kwargs):
        env = real(hand, grasps, **kwargs)
        made.append((kwargs.get("cycle", False), env.unwrapped.randomization))
        return env

    monkeypatch.setattr(environment, "make_env", spy)
    out = tmp_path / "random"
    policies.train(
        "mano", GRASPS, out, timesteps=256, overrides=TINY_OVERRIDES, eval_freq=256,
        checkpoint_freq=0, progress_bar=False, randomization=DomainRandomization.dgrasp(),
    )  # fmt: skip
    training = [r for cycle, r in made if not cycle]
    evaluation = [r for cycle, r in made if cycle]
    assert training and all(r == DomainRandomization.dgrasp() for r in training)
    assert evaluation and all(r is None for r in evaluation)
    meta = json.loads((out / layout.METADATA).read_text())
    assert meta["randomization"]["reference_wrist_m"] == 0.02
    assert "randomization" not in meta["env_kwargs"]
    assert policies.load(out).env_kwargs == {}
    with pytest.raises(ConfigError, match="randomization must be"):
        policies.train("mano", GRASPS, tmp_path / "bad", timesteps=8, randomization={"a": 1})


def _result(label, wins):
    from semgrasp_env.policies.evaluation import EvalResult, GraspOutcome

    outcomes = tuple(
        GraspOutcome(f"g{i}", "box", bool(w), None if w else "dropped", 0.1, 0.0, 0.0, 150)
        for i, w in enumerate(wins)
    )
    return EvalResult(label, "mano", outcomes, 0.0)


def test_mcnemar_counts_discordant_pairs_and_gives_the_exact_p_value():
    from math import comb

    a = _result("ppo", [1] * 12 + [0] * 3 + [1] * 5)
    b = _result("scripted", [0] * 12 + [1] * 3 + [1] * 5)
    test = policies.mcnemar(a, b)
    assert (test.n, test.only_a, test.only_b) == (20, 12, 3)
    expected = 2 * sum(comb(15, k) for k in range(4)) / 2**15
    assert test.p_value == pytest.approx(expected)
    assert 0.03 < test.p_value < 0.04
    assert test.margin == pytest.approx(9 / 20)
    assert policies.mcnemar(b, a).p_value == pytest.approx(test.p_value)
    assert policies.mcnemar(a, a).p_value == 1.0
    with pytest.raises(policies.ConfigError, match="same grasps"):
        policies.mcnemar(a, _result("other", [1] * 19))
