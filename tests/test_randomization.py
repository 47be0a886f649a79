"""Per-episode randomisation of the lift environments (DomainRandomization)."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import semgrasp_env  # noqa: F401  (registers the ids)
from semgrasp_env.controllers import ScriptedGrasp
from semgrasp_env.envs.randomization import DomainRandomization
from semgrasp_env.errors import ConfigError

IDS = ("SemGrasp/MANOLift-v1", "SemGrasp/ShadowLift-v2")


def _episode(env, seed: int, steps: int = 40):
    obs, _ = env.reset(seed=seed, options={"grasp_index": 0})
    ctrl = ScriptedGrasp(env)
    rows, rewards = [obs.copy()], []
    for _ in range(steps):
        action, _ = ctrl.predict(obs)
        obs, reward, terminated, _, _ = env.step(action)
        rows.append(obs.copy())
        rewards.append(reward)
        if terminated:
            break
    return np.array(rows), np.array(rewards)


def test_all_off_is_the_environment_without_randomization():
    plain = gym.make(IDS[0])
    off = gym.make(IDS[0], randomization=DomainRandomization())
    try:
        a, b = _episode(plain, 1), _episode(off, 1)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
    finally:
        plain.close()
        off.close()


@pytest.mark.parametrize("env_id", IDS)
def test_the_seed_decides_the_draws(env_id):
    env = gym.make(env_id, randomization=DomainRandomization.dgrasp())
    try:
        first, again, other = _episode(env, 5), _episode(env, 5), _episode(env, 6)
        np.testing.assert_array_equal(first[0], again[0])
        np.testing.assert_array_equal(first[1], again[1])
        assert not np.array_equal(first[0][0], other[0][0])
    finally:
        env.close()


def test_physics_factors_stay_in_their_ranges_and_do_not_compound():
    rand = DomainRandomization(hand_friction=(0.5, 0.6), object_mass=(2.0, 3.0),
                               finger_gain=(0.9, 1.1))  # fmt: skip
    plain = gym.make(IDS[0]).unwrapped
    env = gym.make(IDS[0], randomization=rand).unwrapped
    try:
        plain.reset(seed=0, options={"grasp_index": 0})
        m0, scene0 = plain.model, plain._scene
        friction0 = m0.geom_friction[scene0.hand_geoms, 0].copy()
        mass0 = m0.body_mass[scene0.object_body]
        gain0 = m0.actuator_gainprm[6:, 0].copy()
        for seed in range(6):
            env.reset(seed=seed, options={"grasp_index": 0})
            m, scene = env.model, env._scene
            f = m.geom_friction[scene.hand_geoms, 0] / friction0
            assert np.allclose(f, f[0]) and 0.5 <= f[0] <= 0.6
            assert 2.0 <= m.body_mass[scene.object_body] / mass0 <= 3.0
            k = m.actuator_gainprm[6:, 0] / gain0
            assert np.allclose(k, k[0]) and 0.9 <= k[0] <= 1.1
            np.testing.assert_allclose(m.actuator_biasprm[6:, 1], -m.actuator_gainprm[6:, 0])
    finally:
        plain.close()
        env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_the_reference_moves_within_its_bounds(env_id):
    rand = DomainRandomization(reference_wrist_m=0.02, reference_joint_rad=0.05)
    plain = gym.make(env_id).unwrapped
    env = gym.make(env_id, randomization=rand).unwrapped
    try:
        plain.reset(seed=0, options={"grasp_index": 0})
        nominal = plain.placement(0)
        moved = set()
        for seed in range(4):
            env.reset(seed=seed, options={"grasp_index": 0})
            ref = env._ref.qpos
            shift = ref[:3] - nominal.reference.qpos[:3]
            assert np.all(np.abs(shift) <= 0.02 + 1e-12)
            joints = np.abs(ref[6:] - nominal.reference.qpos[6:])
            for driver, (follower, ratio) in env.hand.coupled.items():
                assert ref[follower] == pytest.approx(ratio * ref[driver])
                joints[follower - 6] = 0.0  # a follower moves with its driver
            assert np.all(joints <= 0.05 + 1e-12)
            m = env.model
            for i, adr in enumerate(env._scene.hand_qpos[6:], start=6):
                j = m.jnt_qposadr.tolist().index(int(adr))
                if m.jnt_limited[j]:
                    assert m.jnt_range[j, 0] - 1e-9 <= ref[i] <= m.jnt_range[j, 1] + 1e-9
            moved.add(tuple(np.round(shift, 6)))
        assert len(moved) == 4
        assert env.placement(0) is env._references[0]  # the cached placement is untouched
        np.testing.assert_array_equal(env.placement(0).reference.qpos, nominal.reference.qpos)
    finally:
        plain.close()
        env.close()


def test_observation_noise_spares_contacts_phase_and_time():
    env = gym.make(IDS[0], randomization=DomainRandomization(observation_noise=0.1)).unwrapped
    plain = gym.make(IDS[0]).unwrapped
    try:
        noisy, _ = env.reset(seed=2, options={"grasp_index": 0})
        clean, _ = plain.reset(seed=2, options={"grasp_index": 0})
        tail = slice(env.layout["contacts"].start, None)
        np.testing.assert_array_equal(noisy[tail], clean[tail])
        head = noisy[: tail.start] - clean[: tail.start]
        assert 0.05 < np.std(head) < 0.2
    finally:
        env.close()
        plain.close()


def test_bad_settings_are_named():
    for bad in (
        {"reference_wrist_m": -0.01},
        {"reference_joint_rad": 2.0},
        {"hand_friction": (1.2, 0.8)},
        {"object_mass": (0.0, 1.0)},
        {"finger_gain": [0.9, 1.1]},
        {"action_noise": float("nan")},
    ):
        with pytest.raises(ConfigError, match="DomainRandomization"):
            DomainRandomization(**bad)
    with pytest.raises(ConfigError, match="randomization="):
        gym.make(IDS[0], randomization={"reference_wrist_m": 0.02})


def test_a_randomised_env_pickles():
    env = gym.make(IDS[0], randomization=DomainRandomization.dgrasp())
    try:
        clone = pickle.loads(pickle.dumps(env.unwrapped))
        assert clone.randomization == DomainRandomization.dgrasp()
        clone.close()
    finally:
        env.close()


def test_a_lighter_object_stays_stable():
    """Its mass changed after compiling, MuJoCo's derived constants must follow (grasp 46
    of the default set blew up at half the mass before they did)."""
    from semgrasp_env.scoring.episode import run_episode

    env = gym.make(IDS[0], grasps="default", randomization=DomainRandomization(
        object_mass=(0.5, 0.5)))  # fmt: skip
    try:
        result = run_episode(env, ScriptedGrasp(env), 46, seed=46)
        assert result.failure != "unstable"
        base = env.unwrapped
        assert base.model.body_mass[base._scene.object_body] == pytest.approx(
            0.5 * base._nominal[id(base._scene)][1]
        )
    finally:
        env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_the_yaw_turns_object_and_hand_together(env_id):
    """A yawed episode is the plain one turned about the vertical through the object: the
    wrist's world pose at the reference and the object's rotation turn by the drawn yaw,
    the hand's pose relative to the object (the goal keypoints) does not change."""
    env = gym.make(env_id, randomization=DomainRandomization(yaw_rad=np.pi)).unwrapped
    try:
        plain = env.placement(0)
        yaws = []
        for seed in range(3):  # what reset draws: the object's world rotation turns
            env.reset(seed=seed, options={"grasp_index": 0})
            Rd = env.data.xmat[env._scene.object_body].reshape(3, 3) @ plain.R.T
            np.testing.assert_allclose(Rd[2], [0, 0, 1], atol=1e-9)
            yaws.append(np.arctan2(Rd[1, 0], Rd[0, 0]))
        yawed = env._yawed(plain, 0.7)
        Rz = yawed.R @ plain.R.T
        np.testing.assert_allclose(np.arctan2(Rz[1, 0], Rz[0, 0]), 0.7, atol=1e-12)
        np.testing.assert_allclose(Rz[2], [0, 0, 1], atol=1e-12)
        np.testing.assert_allclose(yawed.wrist_rotation, Rz @ plain.wrist_rotation, atol=1e-9)
        np.testing.assert_allclose(
            yawed.wrist_position, plain.t + Rz @ (plain.wrist_position - plain.t), atol=1e-9
        )
        np.testing.assert_array_equal(yawed.reference.qpos[6:], plain.reference.qpos[6:])
        np.testing.assert_array_equal(yawed.open_qpos[6:], plain.open_qpos[6:])
        assert len(set(np.round(yaws, 6))) == 3
    finally:
        env.close()


def test_the_yaw_leaves_the_lift_as_it_was():
    """The physics is invariant under the yaw (a plane table, vertical gravity): the
    scripted lift of a yawed grasp lifts as the plain one does, to rounding. So is the
    observation (it is in the wrist frame): the yaw shows only in world-frame actions."""
    plain = gym.make(IDS[0]).unwrapped
    yawed = gym.make(IDS[0], randomization=DomainRandomization(yaw_rad=np.pi)).unwrapped
    try:
        outcomes, first = [], []
        for env in (plain, yawed):
            obs, _ = env.reset(seed=3, options={"grasp_index": 2})
            first.append(obs)
            ctrl = ScriptedGrasp(env)
            terminated = truncated = False
            while not (terminated or truncated):
                obs, _, terminated, truncated, info = env.step(ctrl.predict(obs)[0])
            outcomes.append((info["is_success"], env._max_slide, env._lift))
        assert outcomes[0][0] == outcomes[1][0]
        np.testing.assert_allclose(first[0], first[1], atol=1e-6)
        np.testing.assert_allclose(outcomes[0][1:], outcomes[1][1:], atol=2e-3)
    finally:
        plain.close()
        yawed.close()
