"""The opt-in observation groups: contact forces (with the reference's contact links) and the
previous action, appended after the registered layout."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import REPO
from gymnasium.utils.env_checker import check_env

import semgrasp_env  # noqa: F401  (registers the ids)
from semgrasp_env.controllers import ScriptedGrasp
from semgrasp_env.envs.observation import observation_layout
from semgrasp_env.errors import ConfigError
from semgrasp_env.scoring import score_grasps

GRASPS = REPO / "tests" / "data" / "can_power.json"
IDS = ["SemGrasp/MANOLift-v1", "SemGrasp/ShadowLift-v2"]
BOTH = {
    "include_contact_forces_in_observation": True,
    "include_previous_action_in_observation": True,
}


def _link_forces_direct(scene) -> np.ndarray:
    """Per link, the normal force of its geoms' contacts with the object's geoms."""
    m, d = scene.model, scene.data
    forces, force = np.zeros(int(scene.link_of_geom.max()) + 1), np.zeros(6)
    for i in range(d.ncon):
        g1, g2 = d.contact[i].geom
        for mine, other in ((g1, g2), (g2, g1)):
            if scene.link_of_geom[mine] >= 0 and scene.is_object_geom[other]:
                mujoco.mj_contactForce(m, d, i, force)
                forces[scene.link_of_geom[mine]] += force[0]
    return forces


def test_layout_appends_the_groups_after_the_registered_fields():
    plain = observation_layout(22, 21, 16)
    full = observation_layout(22, 21, 16, contact_forces=True, n_previous_action=24)
    assert list(full)[: len(plain)] == list(plain)
    assert all(full[k] == plain[k] for k in plain)  # the registered slices do not move
    assert list(full)[len(plain) :] == ["reference_contacts", "contact_forces", "previous_action"]
    assert full.size == plain.size + 16 + 16 + 24
    only_action = observation_layout(22, 21, 16, n_previous_action=24)
    assert only_action["previous_action"] == slice(plain.size, plain.size + 24)


@pytest.mark.parametrize("env_id", IDS)
def test_groups_hold_what_they_name_and_leave_the_rest_unchanged(env_id):
    """Same seed and actions: the first entries are the plain env's observation at every
    step; the groups are the reference's contact links, the links' normal forces on the
    object (N / 10, capped at 10) and the previous clipped action (zeros after reset)."""
    # With the impulse reward, which reads the forces the observation computed that step.
    plain = gym.make(env_id, grasps=str(GRASPS), impulse_weight=1.0)
    env = gym.make(env_id, grasps=str(GRASPS), impulse_weight=1.0, **BOTH)
    u = env.unwrapped
    L, n = u.layout, plain.observation_space.shape[0]
    nu = env.action_space.shape[0]
    assert env.observation_space.shape == (n + 2 * len(u.hand.link_bodies) + nu,)
    controller = ScriptedGrasp(plain)
    rng = np.random.default_rng(0)
    obs0, _ = plain.reset(seed=0)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[:n], obs0)
    np.testing.assert_array_equal(obs[L["previous_action"]], np.zeros(nu))
    np.testing.assert_array_equal(obs[L["reference_contacts"]], u._ref_contacts > 0)
    assert obs[L["reference_contacts"]].sum() >= 2
    pressed = impulse = 0.0
    for _ in range(u.max_steps):
        # The scripted action plus noise that leaves [-1, 1] now and then (clipped).
        action = controller(obs0) + rng.normal(0.0, 0.3, nu).astype(np.float32)
        obs0, r0, done0, _, info0 = plain.step(action)
        obs, r, done, _, info = env.step(action)
        np.testing.assert_array_equal(obs[:n], obs0)
        assert r == r0 and done == done0
        assert info["reward_impulse"] == info0["reward_impulse"]
        impulse = max(impulse, info["reward_impulse"])
        np.testing.assert_array_equal(obs[L["previous_action"]], np.clip(action, -1, 1))
        want = np.minimum(0.1 * _link_forces_direct(u._scene), 10.0)
        np.testing.assert_allclose(obs[L["contact_forces"]], want, rtol=1e-12, atol=1e-12)
        # A link with force touches the object (a touching one may carry none yet).
        assert np.all(obs[L["contacts"]][obs[L["contact_forces"]] > 0] == 1)
        pressed = max(pressed, float(obs[L["contact_forces"]].sum()))
        if done:
            break
    assert pressed > 0.1 and impulse > 0  # the close pressed (> 1 N in all)
    obs, _ = env.reset(seed=1)
    np.testing.assert_array_equal(obs[L["previous_action"]], np.zeros(nu))
    plain.close()
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_env_with_the_groups_passes_the_checkers_and_pickles(env_id):
    import pickle

    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, grasps=str(GRASPS), **BOTH)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)
    copy = pickle.loads(pickle.dumps(env.unwrapped))
    assert copy.observation_space == env.unwrapped.observation_space
    a, _ = copy.reset(seed=3)
    b, _ = env.reset(seed=3)
    np.testing.assert_array_equal(a, b)
    copy.close()
    env.close()


@pytest.mark.parametrize("name", list(BOTH))
def test_a_non_bool_is_refused_by_name(name):
    with pytest.raises(ConfigError, match=name):
        gym.make("SemGrasp/MANOLift-v1", grasps=str(GRASPS), **{name: 1})


def test_a_policy_trained_with_the_groups_is_evaluated_with_them(tmp_path):
    """The keywords go into policy.json; evaluate makes the env with them, and a plain env
    is refused with a message naming them."""
    from semgrasp_env.policies.errors import PolicyFileError

    from semgrasp_env import policies

    out = tmp_path / "run"
    tiny = {"n_envs": 2, "n_steps": 128, "batch_size": 128, "n_epochs": 1,
            "policy_kwargs": "dict(net_arch=[32, 32])", "env_kwargs": BOTH}  # fmt: skip
    policies.train(
        "mano", GRASPS, out, timesteps=256, overrides=tiny, eval_freq=0, checkpoint_freq=0,
        progress_bar=False,
    )  # fmt: skip
    policy = policies.load(out)
    assert policy.env_kwargs == BOTH
    result = policies.evaluate(policy, GRASPS)
    assert result.n == 1
    env = gym.make("SemGrasp/MANOLift-v1", grasps=str(GRASPS), **BOTH)
    policy.check_env(env)  # fits
    env.close()
    plain = gym.make("SemGrasp/MANOLift-v1", grasps=str(GRASPS))
    with pytest.raises(PolicyFileError, match="include_contact_forces_in_observation"):
        policy.check_env(plain)
    plain.close()
    scored = score_grasps(
        GRASPS, tmp_path / "scored", hand="mano", policy=out / "model.zip", workers=1,
        metrics=False, pictures=0, env_kwargs=BOTH, progress=False,
    )  # fmt: skip
    assert scored["n"] == 1 and scored["errors"] == 0
