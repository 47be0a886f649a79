"""Physical metrics on the real lift scene: a hand far away, a hand sunk into the can."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scoring_grasps import can_grasp

from semgrasp_env.controllers import ScriptedGrasp
from semgrasp_env.errors import ConfigError
from semgrasp_env.scoring.envs import make_env
from semgrasp_env.scoring.episode import run_episode
from semgrasp_env.scoring.physical import MetricsConfig, PhysicalProbe


def test_metrics_of_a_far_hand_and_of_a_sunk_hand():
    near = can_grasp("near", standoff=0.012)
    far = dataclasses.replace(near, id="far", transl=near.transl + np.array([0.0, 0.0, 0.3]))
    # The same hand 2 cm closer to the can's axis (it comes from +x).
    sunk = dataclasses.replace(near, id="sunk", transl=near.transl - np.array([0.02, 0, 0]))
    env = make_env("mano", [far, near, sunk])
    probe = PhysicalProbe(env)
    m_far, m_near, m_sunk = (probe.measure(i) for i in range(3))
    # Nothing touches: no overlap, and the object falls freely for 35/240 s (73 steps, no
    # table): MuJoCo's semi-implicit Euler gives g dt^2 n (n + 1) / 2 after n steps.
    assert m_far.penetration_cm == 0 and m_far.intersection_cm3 == 0
    n, dt = 73, env.unwrapped.physics.timestep
    assert m_far.displacement_cm == pytest.approx(100 * 9.81 * dt**2 * n * (n + 1) / 2, rel=1e-3)
    # Sinking the hand 2 cm deeper into the can deepens and widens the overlap.
    assert m_sunk.penetration_cm > m_near.penetration_cm
    assert m_sunk.intersection_cm3 > 2 * m_near.intersection_cm3 > 0
    env.close()


def test_measuring_does_not_disturb_the_episode():
    grasps = [can_grasp("a"), can_grasp("b", approach=2.0)]
    results = []
    for measure in (False, True):
        env = make_env("mano", grasps)
        probe, policy = PhysicalProbe(env), ScriptedGrasp(env)
        out = []
        for i in range(2):
            if measure:
                probe.measure(i)
            out.append(run_episode(env, policy, i, seed=0)._replace(seconds=0.0))
        results.append(out)
        env.close()
    assert results[0] == results[1]


def test_metrics_config_is_validated():
    with pytest.raises(ConfigError, match="voxel_m"):
        MetricsConfig(voxel_m=0.1)
    with pytest.raises(ConfigError, match="displacement_s"):
        MetricsConfig(displacement_s=0)
    assert np.isclose(MetricsConfig().voxel_m, 0.002)


def test_displacement_measures_the_grasp_the_hand_formed():
    from semgrasp_env.grasp_io import load_grasps
    from semgrasp_env.paths import asset_path

    held = load_grasps(asset_path("grasps", "default.npz"))[0]  # the set lifts every grasp
    far = dataclasses.replace(held, id="far", transl=held.transl + np.array([0.0, 0.0, 0.3]))
    env = make_env("mano", [held, far])
    probe, policy = PhysicalProbe(env), ScriptedGrasp(env)
    held = run_episode(env, policy, 0, seed=0)
    release = env.unwrapped.release_state
    assert held.success and release is not None and release.grasp_index == 0
    from_episode = probe.measure(0, release=release)
    # Without a release state the probe runs the scripted close itself: the same grasp.
    assert probe.measure(0).displacement_cm == pytest.approx(from_episode.displacement_cm)
    # A held grasp barely moves in 35/240 s; free fall would be 10.4 cm.
    assert from_episode.displacement_cm < 2.0
    # A release state of another grasp is not used for this one.
    assert probe.measure(1, release=release).displacement_cm > 5.0
    env.close()
