"""MANO forward kinematics and the MANO-like MuJoCo hand."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from semgrasp_env import mano
from semgrasp_env.errors import ManoRangeWarning
from semgrasp_env.mano.constants import (
    FINGERTIP_OFFSET_LOCAL_M,
    HAND_JOINT_NAMES,
    JOINT_RANGES,
    KEYPOINT_SITES,
    REST_JOINTS,
    WRIST_JOINT_NAMES,
)
from semgrasp_env.mano.kinematics import euler_to_rotvec
from semgrasp_env.mano.model import hand_model
from semgrasp_env.mano.pose import from_qpos, qpos

PARENTS = [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14]
# Keypoint order as written in DESIGN.md: wrist, thumb, index, middle, ring, pinky.
ORDER = [0, 13, 14, 15, "T", 1, 2, 3, "I", 4, 5, 6, "M", 10, 11, 12, "R", 7, 8, 9, "P"]
TIP_OF = {
    "T": (15, 14, "thumb"),
    "I": (3, 2, "index"),
    "M": (6, 5, "middle"),
    "R": (12, 11, "ring"),
    "P": (9, 8, "pinky"),
}


def rodrigues(v):
    """Independent Rodrigues formula (no scipy)."""
    theta = np.linalg.norm(v)
    if theta < 1e-12:
        return np.eye(3)
    k = v / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def reference_keypoints(go, transl, hand_pose):
    """Plain per-joint 4x4 chain, straight from DESIGN.md."""
    J = REST_JOINTS
    pose = np.concatenate([go, hand_pose]).reshape(16, 3)
    G = [None] * 16
    for i in range(16):
        local = np.eye(4)
        local[:3, :3] = rodrigues(pose[i])
        local[:3, 3] = J[i] if i == 0 else J[i] - J[PARENTS[i]]
        G[i] = local if i == 0 else G[PARENTS[i]] @ local
    out = []
    for k in ORDER:
        if isinstance(k, int):
            out.append(G[k][:3, 3] + transl)
        else:
            last, _prev, finger = TIP_OF[k]
            offset = np.array(FINGERTIP_OFFSET_LOCAL_M[finger])
            out.append(G[last][:3, :3] @ offset + G[last][:3, 3] + transl)
    return np.array(out)


def random_in_range(rng, n):
    euler = rng.uniform(JOINT_RANGES[..., 0], JOINT_RANGES[..., 1], size=(n, 15, 3))
    return euler_to_rotvec(euler).reshape(n, 45)


def test_keypoints_match_independent_rodrigues_chain():
    rng = np.random.default_rng(0)
    go = rng.normal(size=(50, 3))
    transl = rng.normal(scale=0.2, size=(50, 3))
    hand_pose = rng.normal(scale=0.6, size=(50, 45))
    got = mano.keypoints(go, transl, hand_pose)
    assert got.shape == (50, 21, 3)
    for i in range(50):
        np.testing.assert_allclose(
            got[i], reference_keypoints(go[i], transl[i], hand_pose[i]), atol=1e-12
        )


def test_keypoints_single_and_batched_shapes():
    single = mano.keypoints(np.zeros(3), np.zeros(3), np.zeros(45))
    assert single.shape == (21, 3)
    assert mano.keypoints(np.zeros((4, 3)), np.zeros(3), np.zeros((15, 3))).shape == (4, 21, 3)
    with pytest.raises(ValueError, match="hand_pose"):
        mano.keypoints(np.zeros(3), np.zeros(3), np.zeros(44))


def test_rest_pose_joints_tips_and_palm_normal():
    kp = mano.keypoints(np.zeros(3), np.zeros(3), np.zeros(45))
    np.testing.assert_allclose(kp[[0, 5, 9, 13, 17]], REST_JOINTS[[0, 1, 4, 10, 7]])
    # MANO's own tips (the mean-shape mesh's tip vertices) at rest: 22.8-38.2 mm beyond the
    # last joint, roughly along the last bone (within 35 deg: the thumb tip curls).
    lengths = {"thumb": 0.0382, "index": 0.0236, "middle": 0.0317, "ring": 0.0305,
               "pinky": 0.0228}  # fmt: skip
    for tip, last, finger in ((4, 3, "thumb"), (8, 7, "index"), (12, 11, "middle"),
                              (16, 15, "ring"), (20, 19, "pinky")):  # fmt: skip
        np.testing.assert_allclose(kp[tip] - kp[last], FINGERTIP_OFFSET_LOCAL_M[finger])
        assert np.linalg.norm(kp[tip] - kp[last]) == pytest.approx(lengths[finger], abs=1e-4)
        bone = kp[last] - kp[last - 1]
        cos = np.dot(kp[tip] - kp[last], bone) / np.linalg.norm(kp[tip] - kp[last])
        assert cos / np.linalg.norm(bone) > np.cos(np.radians(35))
    normal = mano.palm_normal(kp)
    assert normal @ [0, -1, 0] > 0.99
    # The global rotation turns about the wrist joint J_0: the wrist stays put.
    turned = mano.keypoints([0.3, -1.0, 0.5], [0.01, 0.02, 0.03], np.zeros(45))
    np.testing.assert_allclose(turned[0], REST_JOINTS[0] + [0.01, 0.02, 0.03], atol=1e-15)


def test_hand_model_structure():
    m = hand_model()
    assert (m.nq, m.nv, m.nu, m.nsite) == (51, 51, 51, 21)
    for name in KEYPOINT_SITES:
        assert m.site(name).id >= 0
    names = [m.joint(i).name for i in range(m.njnt)]
    assert names == list(WRIST_JOINT_NAMES + HAND_JOINT_NAMES)
    assert [m.actuator(i).name for i in range(m.nu)] == names
    np.testing.assert_allclose(m.jnt_range[6:], JOINT_RANGES.reshape(45, 2))
    assert np.all(m.body_gravcomp[1:] == 1.0)
    assert np.all(m.geom_contype == 1) and np.all(m.geom_conaffinity == 0)
    assert 0.2 < m.body_mass.sum() < 0.6  # an adult hand is ~0.4 kg


def test_sites_reproduce_fk_for_in_range_poses():
    m = hand_model()
    d = mujoco.MjData(m)
    site_ids = [m.site(s).id for s in KEYPOINT_SITES]
    rng = np.random.default_rng(1)
    n = 200
    go = rng.normal(size=(n, 3))
    transl = rng.normal(scale=0.2, size=(n, 3))
    hand_pose = random_in_range(rng, n)
    fit = qpos(go, transl, hand_pose, return_residual=True)
    assert fit.qpos.shape == (n, 51) and not fit.clipped.any()
    expected = mano.keypoints(go, transl, hand_pose)
    worst = 0.0
    for i in range(n):
        d.qpos[:] = fit.qpos[i]
        mujoco.mj_kinematics(m, d)
        worst = max(worst, np.abs(d.site_xpos[site_ids] - expected[i]).max())
    assert worst < 5e-4
    assert worst < 1e-9  # in fact exact


def test_out_of_range_pose_is_clipped_and_reported():
    hand_pose = np.zeros((15, 3))
    hand_pose[1] = [0.0, 0.0, -1.5]  # index2 bent backwards 86 deg: outside -10 deg
    with pytest.warns(ManoRangeWarning, match="index2_z"):
        q = qpos(np.zeros(3), np.zeros(3), hand_pose)
    assert q[6 + 3 + 2] == pytest.approx(JOINT_RANGES[1, 2, 0])
    fit = qpos(np.zeros(3), np.zeros(3), hand_pose, return_residual=True)
    assert fit.clipped and fit.residual_m > 0.01
    back = from_qpos(fit.qpos)
    moved = mano.keypoints(*back) - mano.keypoints(np.zeros(3), np.zeros(3), hand_pose)
    assert np.linalg.norm(moved, axis=-1).max() == pytest.approx(float(fit.residual_m))


def test_from_qpos_inverts_qpos():
    rng = np.random.default_rng(2)
    go, transl = rng.normal(size=(10, 3)), rng.normal(scale=0.1, size=(10, 3))
    hand_pose = random_in_range(rng, 10)
    back = from_qpos(qpos(go, transl, hand_pose))
    np.testing.assert_allclose(
        mano.keypoints(*back), mano.keypoints(go, transl, hand_pose), atol=1e-12
    )


def test_hand_holds_its_pose_under_position_control():
    """Gravity compensation + PD: commanded at a grasp-like pose, the hand stays there."""
    m = hand_model()
    d = mujoco.MjData(m)
    euler = np.zeros((15, 3))
    euler[:12, 2] = 0.6
    euler[12:, [0, 2]] = 0.4
    target = qpos([0.4, -0.2, 0.1], [0.0, 0.0, 0.3], euler_to_rotvec(euler).ravel())
    d.qpos[:] = target
    d.ctrl[:] = target
    for _ in range(1000):
        mujoco.mj_step(m, d)
    assert np.all(np.isfinite(d.qpos))
    assert np.abs(d.qpos - target).max() < 1e-3


def test_finger_torque_limits_follow_the_joint_level():
    """MCP/PIP/DIP of the fingers and CMC/MCP/IP of the thumb get their own limits."""
    from semgrasp_env.errors import SemGraspError
    from semgrasp_env.mano.model import ManoHandConfig

    m = hand_model(ManoHandConfig(finger_force=(1.0, 0.6, 0.35), thumb_force=(1.5, 1.0, 0.6)))
    for finger, force in (("index", (1.0, 0.6, 0.35)), ("pinky", (1.0, 0.6, 0.35)),
                          ("thumb", (1.5, 1.0, 0.6))):  # fmt: skip
        for level in range(3):
            for axis in "xyz":
                limits = m.actuator(f"{finger}{level + 1}_{axis}").forcerange
                np.testing.assert_allclose(limits, [-force[level], force[level]])
    assert hand_model(ManoHandConfig(finger_force=0.8)).actuator("ring3_y").forcerange[1] == 0.8
    for bad in (None, True, "1.0", (1.0, 0.6), (1.0, -0.6, 0.3), float("inf")):
        with pytest.raises(SemGraspError, match="finger_force"):
            ManoHandConfig(finger_force=bad)
