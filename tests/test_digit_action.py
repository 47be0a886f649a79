"""DigitAction and ScriptedResidual(action="digits"): the low-dimensional residual."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import REPO

import semgrasp_env  # noqa: F401  (registers the ids)
from semgrasp_env.controllers import DigitAction, ScriptedGrasp, ScriptedResidual
from semgrasp_env.errors import SemGraspError

GRASPS = REPO / "tests" / "data" / "can_power.json"
IDS = ("SemGrasp/MANOLift-v1", "SemGrasp/ShadowLift-v2")


def _observations(env_id):
    """Observations of one scripted episode: its first 60 steps (approach into close)."""
    env = gym.make(env_id, grasps=str(GRASPS))
    controller = ScriptedGrasp(env)
    obs, _ = env.reset(seed=0)
    seen = [obs]
    for _ in range(60):
        obs, *_ = env.step(controller(obs))
        seen.append(obs)
    return env, np.array(seen)


@pytest.mark.parametrize("env_id", IDS)
def test_one_squeeze_for_every_digit_is_the_scripted_squeeze(env_id):
    """All digits at squeeze s: clip(scripted + digits) is ScriptedGrasp(squeeze=s), at
    every step, approach included (where neither squeezes); the wrist part is a[:6]."""
    env, seen = _observations(env_id)
    hand = env.unwrapped.hand
    digits = DigitAction(hand, squeeze_range=0.5)
    plain, squeezing = ScriptedGrasp(env), ScriptedGrasp(env, squeeze=0.3)
    a = np.zeros(digits.shape)
    a[6:] = 0.6  # 0.6 x squeeze_range 0.5 = squeeze 0.3
    full = np.clip(plain(seen) + digits(seen, np.tile(a, (len(seen), 1))), -1, 1)
    np.testing.assert_allclose(full, squeezing(seen), atol=1e-6)
    assert np.abs(squeezing(seen)).max() > 0  # the close is reached: the test can fail
    a[:6] = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6]
    np.testing.assert_array_equal(digits(seen[0], a)[:6], a[:6])


@pytest.mark.parametrize("env_id", IDS)
def test_each_digit_moves_its_own_joints_only(env_id):
    env, seen = _observations(env_id)
    hand = env.unwrapped.hand
    digits = DigitAction(hand)
    obs = seen[-1]  # in the close
    assert digits.shape == (6 + len(hand.digits),) == (11,)
    moved = set()
    for k, (name, (_, joints)) in enumerate(hand.digits.items()):
        a = np.zeros(digits.shape)
        a[6 + k] = 1.0
        residual = digits(obs, a)
        q = np.zeros(hand.nq)
        q[list(joints)] = 1.0
        own = hand.ctrl(q) != 0  # the actuators of the digit's joints
        assert np.abs(residual[own]).max() > 0, name
        np.testing.assert_array_equal(residual[~own], 0.0)
        moved |= set(np.flatnonzero(own))
    # The approach leaves the fingers alone (as ScriptedGrasp does).
    np.testing.assert_array_equal(digits(seen[0], np.ones(digits.shape))[6:], 0.0)
    assert len(moved) > 5


def test_the_digit_wrapper_steps_the_env_with_the_expanded_residual():
    """ScriptedResidual(action="digits"): an 11-D action space; a zero action is the
    scripted episode, step for step; a squeeze changes it."""
    env_id = "SemGrasp/ShadowLift-v2"

    def episode(action):
        env = ScriptedResidual(gym.make(env_id, grasps=str(GRASPS)), action="digits")
        assert env.action_space.shape == (11,)
        env.reset(seed=0)
        return [env.step(np.asarray(action, np.float32))[1] for _ in range(60)]

    base = gym.make(env_id, grasps=str(GRASPS))
    controller = ScriptedGrasp(base)
    obs, _ = base.reset(seed=0)
    scripted = []
    for _ in range(60):
        obs, reward, *_ = base.step(controller(obs))
        scripted.append(reward)
    assert episode(np.zeros(11)) == scripted
    assert episode(np.r_[np.zeros(6), np.full(5, 0.5)]) != scripted


def test_digit_action_errors():
    env = gym.make("SemGrasp/MANOLift-v1", grasps=str(GRASPS))
    with pytest.raises(SemGraspError, match="action must be one of"):
        ScriptedResidual(env, action="fingers")
    with pytest.raises(SemGraspError, match="squeeze_range must be positive"):
        DigitAction(env.unwrapped.hand, squeeze_range=0.0)
