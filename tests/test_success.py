"""The lift verdict on synthetic trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from semgrasp_env.envs.success import judge_lift

T = 100


def lift_traj(slide_m, lift_m=0.10, axis=(0.0, 0.6, 0.8)):
    """Object lifted by `lift_m` while it creeps `slide_m` in the wrist frame."""
    s = np.linspace(0.0, 1.0, T)
    rel = np.array([0.02, -0.03, 0.01]) + np.outer(s * slide_m, axis)
    z = 0.05 + s * lift_m
    return rel, z


def test_3_9_cm_passes():
    verdict = judge_lift(*lift_traj(0.039))
    assert verdict.success and verdict.failure is None
    assert verdict.max_slide_m == pytest.approx(0.039)
    assert verdict.lift_m == pytest.approx(0.10)


def test_4_1_cm_fails_as_slid():
    verdict = judge_lift(*lift_traj(0.041))
    assert not verdict.success and verdict.failure == "slid"
    assert verdict.max_slide_m == pytest.approx(0.041)


def test_slide_that_comes_back_still_counts():
    rel, z = lift_traj(0.0)
    rel[50] += [0.0, 0.0, 0.05]
    verdict = judge_lift(rel, z)
    assert verdict.failure == "slid" and verdict.max_slide_m == pytest.approx(0.05)


def test_drop_fails():
    s = np.linspace(0.0, 1.0, T)
    wrist_z = 0.05 + 0.10 * s
    z = np.full(T, 0.05)  # the object stays on the table while the hand rises
    rel = np.stack([np.zeros(T), np.zeros(T), z - wrist_z], axis=1)
    verdict = judge_lift(rel, z)
    assert not verdict.success and verdict.failure == "dropped"
    assert verdict.max_slide_m == pytest.approx(0.10)


def test_not_lifted_and_unstable_and_table():
    rel, z = lift_traj(0.0, lift_m=0.01)
    assert judge_lift(rel, z).failure == "not lifted"
    rel, z = lift_traj(0.0)
    assert judge_lift(rel, z, unstable=True).failure == "unstable"
    assert judge_lift(rel, z, touched_table=True).failure == "touched table"
    rel[10, 0] = np.nan
    assert judge_lift(rel, z).failure == "unstable"


def test_thresholds_are_parameters():
    rel, z = lift_traj(0.039)
    assert judge_lift(rel, z, slide_threshold=0.02).failure == "slid"
    with pytest.raises(ValueError):
        judge_lift(np.zeros((0, 3)), np.zeros(0))
