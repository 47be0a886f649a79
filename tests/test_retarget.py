"""The MANO -> Shadow retargeter: round trip, limits and coupling, unreachable targets,
bad input, penetration."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from semgrasp_env.retarget import RetargetConfig, RetargetConfigError, RetargetInputError
from semgrasp_env.retarget.samples import (
    GRASP_PROTOTYPES,
    natural_mano_grasps,
    prototype_euler,
    random_shadow_poses,
    shadow_keypoints,
    thumb_target,
)

from semgrasp_env import retarget
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.mano.constants import JOINT_RANGES, TIP_KEYPOINTS
from semgrasp_env.mano.kinematics import euler_to_rotvec, keypoints
from semgrasp_env.shadow.constants import KEYPOINT_SITES


@pytest.fixture(scope="module")
def solver():
    return retarget.retargeter()


def test_round_trip_of_random_shadow_poses(solver):
    """Shadow poses inside the limits -> their keypoints -> retarget from the neutral start:
    the issue's bound is median <= 2 mm, p95 <= 5 mm; the solver does far better."""
    q = random_shadow_poses(solver.model, 25, seed=11)
    kp = shadow_keypoints(solver.model, q, solver.config)
    fits = solver.fit_many(kp)
    res = np.concatenate([f.residuals for f in fits])
    assert np.median(res) < 0.001
    assert np.percentile(res, 95) < 0.003
    assert not any(f.unreachable for f in fits)
    # The fitted keypoint sites are where the true pose put them.
    again = shadow_keypoints(solver.model, np.array([f.qpos for f in fits]), solver.config)
    assert np.median(np.linalg.norm(again - kp, axis=-1)) < 0.001


def test_natural_grasps_stay_in_range_and_keep_the_coupling(solver):
    kp, euler, labels = natural_mano_grasps(30, seed=5)
    assert np.all(euler >= JOINT_RANGES[..., 0]) and np.all(euler <= JOINT_RANGES[..., 1])
    fits = retarget.to_shadow(kp)
    assert len(fits) == 30
    for fit, label in zip(fits, labels, strict=True):
        assert fit.max_limit_violation <= 1e-3, label
        assert fit.coupling_violation <= 1e-6, label
        lengths = solver.coupling.lengths(fit.qpos)
        assert np.all(np.abs(lengths) <= 0.001 + 1e-6), label
        assert 1 <= fit.iterations <= solver.config.max_iterations
        assert fit.residuals.shape == (21,) and np.all(np.isfinite(fit.residuals))
    tips = np.array([f.tip_residuals for f in fits])
    assert np.median(tips) < 0.004  # fingertips land near the MANO pads
    assert np.mean([f.unreachable for f in fits]) < 0.2


def test_residuals_are_site_to_target_distances(solver):
    kp, _, _ = natural_mano_grasps(1, seed=2)
    fit = solver.fit(kp[0])
    data = mujoco.MjData(solver.model)
    data.qpos[:] = fit.qpos
    mujoco.mj_kinematics(solver.model, data)
    pos = np.array([data.site(s).xpos for s in KEYPOINT_SITES])
    targets = retarget.targets_from_keypoints(kp[0], solver.config)
    np.testing.assert_allclose(np.linalg.norm(pos - targets, axis=1), fit.residuals, atol=1e-9)
    np.testing.assert_array_equal(fit.tip_residuals, fit.residuals[list(TIP_KEYPOINTS)])


def test_unreachable_target_is_reported_not_raised(solver):
    kp, _, _ = natural_mano_grasps(1, seed=3)
    far = kp[0].copy()
    far[8] += 0.25 * (far[8] - far[0]) / np.linalg.norm(far[8] - far[0])  # index tip 25 cm out
    fit = solver.fit(far)
    assert fit.unreachable
    assert fit.tip_residuals[1] > 0.05
    assert fit.max_limit_violation <= 1e-3 and fit.coupling_violation <= 1e-6
    assert np.all(np.isfinite(fit.qpos))
    # A hand three times too large: every fingertip is out of reach, nothing raises.
    giant = kp[0][0] + 3.0 * (kp[0] - kp[0][0])
    fit = solver.fit(giant)
    assert fit.unreachable and np.all(fit.tip_residuals > 0.02)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.zeros((21, 2)), r"\(21, 3\)"),
        (np.zeros((4, 20, 3)), r"\(N, 21, 3\)"),
        (np.zeros((2, 3, 21, 3)), r"\(N, 21, 3\)"),
        ("keypoints", r"to_shadow takes keypoints"),
    ],
)
def test_bad_input_shapes_are_clear_errors(bad, match):
    with pytest.raises(RetargetInputError, match=match):
        retarget.to_shadow(bad)


def test_bad_values_are_clear_errors(solver):
    kp, _, _ = natural_mano_grasps(3, seed=1)
    nan = kp.copy()
    nan[1, 4, 0] = np.nan
    with pytest.raises(RetargetInputError, match="grasp 1 contain NaN"):
        retarget.to_shadow(nan)
    with pytest.raises(RetargetInputError, match="millimetres"):
        retarget.to_shadow(kp * 1000.0)
    with pytest.raises(RetargetInputError, match="same point"):
        solver.fit(np.zeros((21, 3)))

    class NoKeypoints:
        pass

    with pytest.raises(RetargetInputError, match="no keypoints"):
        retarget.to_shadow([NoKeypoints()])


def test_reference_grasps_are_accepted_and_carry_id_and_object():
    euler = prototype_euler("pinch")
    g = ReferenceGrasp(
        id="g7",
        object="mug",
        global_orient=np.array([0.3, -0.2, 1.0]),
        transl=np.array([0.01, 0.02, -0.05]),
        hand_pose=euler_to_rotvec(euler).reshape(45),
    )
    fits = retarget.to_shadow([g, g])
    assert [f.id for f in fits] == ["g7", "g7"] and fits[0].object == "mug"
    np.testing.assert_allclose(fits[0].keypoints, g.keypoints())
    np.testing.assert_array_equal(fits[0].qpos, fits[1].qpos)  # deterministic
    single = retarget.to_shadow(g.keypoints())
    np.testing.assert_allclose(single[0].qpos, fits[0].qpos, atol=1e-12)


def test_config_is_validated_and_never_mutated():
    with pytest.raises(RetargetConfigError, match="max_iterations"):
        RetargetConfig(max_iterations=0)
    with pytest.raises(RetargetConfigError, match="tip_weight"):
        RetargetConfig(tip_weight=-1.0)
    with pytest.raises(RetargetConfigError, match="tip_inset_m"):
        RetargetConfig(tip_inset_m=(0.01, 0.01))
    with pytest.raises(RetargetConfigError, match="finite"):
        RetargetConfig(limit_weight=float("nan"))
    with pytest.raises(RetargetConfigError, match="21 site names"):
        RetargetConfig(keypoint_sites=("kp_wrist",))
    with pytest.raises(RetargetConfigError, match="not an installed qpsolvers backend"):
        RetargetConfig(solver="no-such-solver")
    sites = list(RetargetConfig().keypoint_sites)
    sites[3] = "no_such_site"
    with pytest.raises(RetargetConfigError, match="no site 'no_such_site'"):
        RetargetConfig(keypoint_sites=tuple(sites)).build()
    cfg = RetargetConfig()
    before = dict(cfg.__dict__)
    cfg.build()
    assert dict(cfg.__dict__) == before
    with pytest.raises(AttributeError):
        cfg.tip_weight = 2.0  # frozen


def test_limit_loss_and_coupling_are_what_keeps_the_coupling(solver):
    """Ablation: without the coupling task and limit, natural fits break the coupling."""
    kp, _, _ = natural_mano_grasps(20, seed=8)
    plain = RetargetConfig(limit_weight=0.0, coupling_weight=0.0, hard_coupling=False)
    loose = retarget.to_shadow(kp, config=plain)
    tight = retarget.to_shadow(kp)
    assert max(f.coupling_violation for f in loose) > 1e-3
    assert max(f.coupling_violation for f in tight) <= 1e-6


def test_penetration_loss_pushes_the_hand_out_of_the_object(solver):
    """A box filling the grasp: the fit without the object sinks into it, with it less."""
    kp, _, _ = natural_mano_grasps(3, seed=0)
    k = kp[0]  # the power grasp
    tips = k[list(TIP_KEYPOINTS)]
    centre = 0.5 * (tips.mean(axis=0) + k[[5, 9, 13, 17]].mean(axis=0))
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    box = centre + 0.03 * corners
    free = solver.fit(k)
    sdf = retarget.as_signed_distance(box)
    depth_free = solver.penetration_task.depth_of(free.qpos, sdf)
    with_obj = retarget.to_shadow(k, object=box)[0]
    assert depth_free > 0.005
    assert with_obj.penetration < 0.7 * depth_free
    np.testing.assert_allclose(
        with_obj.penetration, solver.penetration_task.depth_of(with_obj.qpos, sdf), atol=1e-9
    )
    by_name = retarget.to_shadow([_grasp_from(k, "box")], object={"box": box})[0]
    np.testing.assert_allclose(by_name.qpos, with_obj.qpos, atol=1e-12)
    with pytest.raises(RetargetInputError, match="no geometry for object 'box'"):
        retarget.to_shadow([_grasp_from(k, "box")], object={"mug": box})


def _grasp_from(k, obj):
    return ReferenceGrasp(id="k", object=obj, joints=k)


def test_prototype_thumbs_land_on_their_targets():
    for name in GRASP_PROTOTYPES:
        tip = keypoints(np.zeros(3), np.zeros(3), euler_to_rotvec(prototype_euler(name)).ravel())
        assert np.linalg.norm(tip[4] - thumb_target(name)) < 0.004, name
        e = prototype_euler(name)
        assert np.all(e >= JOINT_RANGES[..., 0] - 1e-12), name
        assert np.all(e <= JOINT_RANGES[..., 1] + 1e-12), name
