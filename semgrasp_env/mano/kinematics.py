"""Vectorised forward kinematics of the mean-shape right MANO hand (pure numpy).

G_0 = [Rodrigues(global_orient) | J_0];
G_i = G_parent(i) · [Rodrigues(theta_i) | J_i - J_parent(i)];
joint i in the object frame is translation(G_i) + transl. Fingertips are rigid in the frame
of their finger's last joint at ``FINGERTIP_OFFSET_LOCAL_M`` (MANO's own tip vertices).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from semgrasp_env.mano.constants import (
    FINGERTIP_OFFSET_LOCAL_M,
    KEYPOINT_TO_JOINT,
    PARENTS,
    REST_JOINTS,
    TIP_PARENT_JOINT,
)

__all__ = [
    "TIP_OFFSETS_LOCAL",
    "euler_to_rotvec",
    "joint_frames",
    "keypoints",
    "palm_normal",
    "rotvec_to_euler",
]


def _tip_offsets() -> NDArray[np.float64]:
    fingers = ("thumb", "index", "middle", "ring", "pinky")
    out = np.array([FINGERTIP_OFFSET_LOCAL_M[f] for f in fingers], dtype=float)
    out.flags.writeable = False
    return out


#: Fingertip positions in their last joint's frame (5, 3), metres, keypoint finger order.
TIP_OFFSETS_LOCAL = _tip_offsets()


def _batch(global_orient: ArrayLike, transl: ArrayLike, hand_pose: ArrayLike):
    go = np.asarray(global_orient, dtype=float)
    tr = np.asarray(transl, dtype=float)
    hp = np.asarray(hand_pose, dtype=float)
    if go.shape[-1:] != (3,):
        raise ValueError(f"global_orient must have shape (..., 3), got {go.shape}")
    if tr.shape[-1:] != (3,):
        raise ValueError(f"transl must have shape (..., 3), got {tr.shape}")
    if hp.shape[-1:] == (45,):
        hp = hp.reshape(*hp.shape[:-1], 15, 3)
    if hp.shape[-2:] != (15, 3):
        raise ValueError(f"hand_pose must have shape (..., 45) or (..., 15, 3), got {hp.shape}")
    batch = np.broadcast_shapes(go.shape[:-1], tr.shape[:-1], hp.shape[:-2])
    go = np.array(np.broadcast_to(go, (*batch, 3))).reshape(-1, 3)
    tr = np.array(np.broadcast_to(tr, (*batch, 3))).reshape(-1, 3)
    hp = np.array(np.broadcast_to(hp, (*batch, 15, 3))).reshape(-1, 15, 3)
    return batch, go, tr, hp


def joint_frames(
    global_orient: ArrayLike, transl: ArrayLike, hand_pose: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the world rotation and position of the 16 MANO joint frames.

    Args:
        global_orient: Axis-angle of the wrist, shape (..., 3), radians.
        transl: MANO translation, shape (..., 3), metres.
        hand_pose: Axis-angle of joints 1..15, shape (..., 45) or (..., 15, 3), radians.

    Returns:
        ``(rot, pos)`` of shapes (..., 16, 3, 3) and (..., 16, 3), MANO joint order;
        ``pos`` includes ``transl``.
    """
    batch, go, tr, hp = _batch(global_orient, transl, hand_pose)
    n = go.shape[0]
    local = Rotation.from_rotvec(np.concatenate([go[:, None], hp], axis=1).reshape(-1, 3))
    local = local.as_matrix().reshape(n, 16, 3, 3)
    rot = np.empty((n, 16, 3, 3))
    pos = np.empty((n, 16, 3))
    rot[:, 0] = local[:, 0]
    pos[:, 0] = REST_JOINTS[0] + tr
    for i in range(1, 16):
        p = PARENTS[i]
        rot[:, i] = rot[:, p] @ local[:, i]
        pos[:, i] = pos[:, p] + rot[:, p] @ (REST_JOINTS[i] - REST_JOINTS[p])
    return rot.reshape(*batch, 16, 3, 3), pos.reshape(*batch, 16, 3)


def keypoints(
    global_orient: ArrayLike, transl: ArrayLike, hand_pose: ArrayLike
) -> NDArray[np.float64]:
    """Return the 21 keypoints of a MANO pose in the object frame.

    Single poses give shape (21, 3); batched inputs of leading shape (N,) give (N, 21, 3)
    (leading shapes broadcast, as in numpy).

    Args:
        global_orient: Axis-angle of the wrist, shape (..., 3), radians.
        transl: MANO translation, shape (..., 3), metres.
        hand_pose: Axis-angle of joints 1..15, shape (..., 45) or (..., 15, 3), radians.

    Returns:
        Keypoints in the 21-keypoint order, metres.
    """
    rot, pos = joint_frames(global_orient, transl, hand_pose)
    tips_joint = [TIP_PARENT_JOINT[f] for f in ("thumb", "index", "middle", "ring", "pinky")]
    tips = pos[..., tips_joint, :] + np.einsum(
        "...kij,kj->...ki", rot[..., tips_joint, :, :], TIP_OFFSETS_LOCAL
    )
    out = np.empty((*pos.shape[:-2], 21, 3))
    tip_i = 0
    for k, j in enumerate(KEYPOINT_TO_JOINT):
        if j >= 0:
            out[..., k, :] = pos[..., j, :]
        else:
            out[..., k, :] = tips[..., tip_i, :]
            tip_i += 1
    return out


def palm_normal(joints16_or_keypoints: ArrayLike) -> NDArray[np.float64]:
    """Return the unit palm normal (direction the palm faces) of posed joints.

    Computed as normalize((J_1 - J_7) x (J_4 - J_0)) (index MCP, pinky MCP, middle MCP, wrist).

    Args:
        joints16_or_keypoints: MANO joints (..., 16, 3) or keypoints (..., 21, 3).
    """
    j = np.asarray(joints16_or_keypoints, dtype=float)
    if j.shape[-2] == 21:
        wrist, index1, middle1, pinky1 = j[..., 0, :], j[..., 5, :], j[..., 9, :], j[..., 17, :]
    elif j.shape[-2] == 16:
        wrist, index1, middle1, pinky1 = j[..., 0, :], j[..., 1, :], j[..., 4, :], j[..., 7, :]
    else:
        raise ValueError(f"expected (..., 16, 3) joints or (..., 21, 3) keypoints, got {j.shape}")
    n = np.cross(index1 - pinky1, middle1 - wrist)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def rotvec_to_euler(rotvec: ArrayLike) -> NDArray[np.float64]:
    """Axis-angle (..., 3) -> intrinsic XYZ Euler angles (..., 3), radians.

    The Euler angles are what three hinges X, Y, Z in one MuJoCo body must take to
    reproduce Rodrigues(rotvec). Y lies in [-pi/2, pi/2].
    """
    rv = np.array(rotvec, dtype=float)
    return Rotation.from_rotvec(rv.reshape(-1, 3)).as_euler("XYZ").reshape(rv.shape)


def euler_to_rotvec(euler: ArrayLike) -> NDArray[np.float64]:
    """Intrinsic XYZ Euler angles (..., 3) -> axis-angle (..., 3), radians."""
    e = np.array(euler, dtype=float)
    return Rotation.from_euler("XYZ", e.reshape(-1, 3)).as_rotvec().reshape(e.shape)
