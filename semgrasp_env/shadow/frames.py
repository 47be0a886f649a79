"""Wrist-frame geometry of the floating Shadow hand (pure numpy, no simulation).

The floating wrist's six coordinates ``qpos[0:6]`` encode the pose of the wrist frame
(see :mod:`semgrasp_env.shadow.constants`) in the frame the hand is attached to:
position ``qpos[0:3]`` and rotation ``R = Rx(qpos[3]) Ry(qpos[4]) Rz(qpos[5])``
(intrinsic XYZ Euler angles). A grasp retargeted in the object frame therefore has a
wrist pose in the object frame; :func:`qpos_in_world` moves it to a world where the
object has been rotated and translated, leaving the finger joints unchanged.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from semgrasp_env.shadow.constants import NQ

__all__ = [
    "euler_xyz_to_matrix",
    "matrix_to_euler_xyz",
    "palm_frame",
    "qpos_in_world",
    "wrist_pose",
    "wrist_qpos",
]


def _qpos(qpos: ArrayLike) -> NDArray[np.float64]:
    q = np.asarray(qpos, dtype=float)
    if q.shape[-1:] != (NQ,):
        raise ValueError(f"Shadow qpos must have shape (..., {NQ}), got {q.shape}")
    return q


def euler_xyz_to_matrix(euler: ArrayLike) -> NDArray[np.float64]:
    """Intrinsic XYZ Euler angles (..., 3) -> rotation matrices Rx(a) Ry(b) Rz(c)."""
    e = np.asarray(euler, dtype=float)
    ca, cb, cc = np.cos(e[..., 0]), np.cos(e[..., 1]), np.cos(e[..., 2])
    sa, sb, sc = np.sin(e[..., 0]), np.sin(e[..., 1]), np.sin(e[..., 2])
    rows = [
        [cb * cc, -cb * sc, sb],
        [ca * sc + sa * sb * cc, ca * cc - sa * sb * sc, -sa * cb],
        [sa * sc - ca * sb * cc, sa * cc + ca * sb * sc, ca * cb],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def matrix_to_euler_xyz(rotation: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices (..., 3, 3) -> intrinsic XYZ Euler angles (..., 3).

    The middle angle lies in [-pi/2, pi/2]; at gimbal lock (|b| = pi/2) the third angle
    is set to 0.
    """
    r = np.asarray(rotation, dtype=float)
    sb = np.clip(r[..., 0, 2], -1.0, 1.0)
    b = np.arcsin(sb)
    locked = np.abs(sb) > 1.0 - 1e-12
    a = np.where(
        locked,
        np.arctan2(r[..., 1, 0] * np.sign(sb), r[..., 1, 1]),
        np.arctan2(-r[..., 1, 2], r[..., 2, 2]),
    )
    c = np.where(locked, 0.0, np.arctan2(-r[..., 0, 1], r[..., 0, 0]))
    return np.stack([a, b, c], axis=-1)


def wrist_pose(qpos: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the wrist frame's pose encoded in a Shadow qpos.

    Args:
        qpos: Shadow configuration(s), shape (..., 28).

    Returns:
        ``(R, p)``: rotation (..., 3, 3) and origin (..., 3) of the wrist frame in the
        hand's parent frame (metres).
    """
    q = _qpos(qpos)
    return euler_xyz_to_matrix(q[..., 3:6]), q[..., 0:3].copy()


def wrist_qpos(rotation: ArrayLike, position: ArrayLike) -> NDArray[np.float64]:
    """Return the six floating-wrist coordinates of a wrist pose.

    Args:
        rotation: Wrist-frame rotation matrix (..., 3, 3).
        position: Wrist-frame origin (..., 3), metres.

    Returns:
        ``qpos[0:6]`` values (..., 6): the position, then intrinsic XYZ Euler angles with
        the middle angle in [-pi/2, pi/2].
    """
    r = np.asarray(rotation, dtype=float)
    p = np.asarray(position, dtype=float)
    if r.shape[-2:] != (3, 3):
        raise ValueError(f"rotation must have shape (..., 3, 3), got {r.shape}")
    if p.shape[-1:] != (3,):
        raise ValueError(f"position must have shape (..., 3), got {p.shape}")
    p, euler = np.broadcast_arrays(p, matrix_to_euler_xyz(r))
    return np.concatenate([p, euler], axis=-1)


def qpos_in_world(
    qpos: ArrayLike, object_pos: ArrayLike, object_quat: ArrayLike
) -> NDArray[np.float64]:
    """Map a Shadow qpos expressed in an object's frame into the world.

    With ``T_wo`` the object's pose in the world and ``T_ow`` the wrist pose that
    ``qpos`` encodes in the object frame, the result encodes ``T_wo @ T_ow``; the finger
    joints are copied unchanged. Use it to place a retargeted grasp (object frame)
    around an object that a scene has moved and rotated.

    Args:
        qpos: Shadow configuration(s) in the object frame, shape (..., 28).
        object_pos: Object position in the world (..., 3), metres.
        object_quat: Object orientation in the world as a MuJoCo quaternion
            (w, x, y, z), shape (..., 4); normalised here.

    Returns:
        The Shadow configuration(s) in the world frame, shape (..., 28).
    """
    q = _qpos(qpos)
    pos = np.asarray(object_pos, dtype=float)
    quat = np.asarray(object_quat, dtype=float)
    if pos.shape[-1:] != (3,):
        raise ValueError(f"object_pos must have shape (..., 3), got {pos.shape}")
    if quat.shape[-1:] != (4,):
        raise ValueError(f"object_quat must be (w, x, y, z) with shape (..., 4), got {quat.shape}")
    norm = np.linalg.norm(quat, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise ValueError("object_quat has zero norm; pass a unit quaternion (w, x, y, z)")
    r_wo = Rotation.from_quat((quat / norm)[..., [1, 2, 3, 0]].reshape(-1, 4)).as_matrix()
    r_wo = r_wo.reshape(*quat.shape[:-1], 3, 3)
    r_ow, p_ow = wrist_pose(q)
    r_ww = r_wo @ r_ow
    p_ww = np.einsum("...ij,...j->...i", r_wo, p_ow) + pos
    shape = np.broadcast_shapes(q.shape[:-1], r_ww.shape[:-2], p_ww.shape[:-1])
    out = np.array(np.broadcast_to(q, (*shape, NQ)))
    out[..., 0:6] = np.broadcast_to(wrist_qpos(r_ww, p_ww), (*shape, 6))
    return out


def palm_frame(keypoints: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the palm frame of 21 hand keypoints (MANO or Shadow, same construction).

    Origin at the wrist keypoint; z from the wrist towards the middle knuckle (middle1);
    x radial: index1 - ring1 made orthogonal to z; y = z x x (dorsal for a right hand).
    Only the wrist and the index, middle and ring knuckles are used: they are rigid in the
    palm on both hands (the Shadow's little knuckle moves with LFJ4).

    Args:
        keypoints: (..., 21, 3) keypoints in the 21-keypoint order, metres.

    Returns:
        ``(R, origin)``: rotation (..., 3, 3) whose columns are the x, y, z axes, and
        the wrist keypoint (..., 3).
    """
    k = np.asarray(keypoints, dtype=float)
    if k.shape[-2:] != (21, 3):
        raise ValueError(f"keypoints must have shape (..., 21, 3), got {k.shape}")
    wrist, index1, middle1, ring1 = k[..., 0, :], k[..., 5, :], k[..., 9, :], k[..., 13, :]
    z = middle1 - wrist
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    x = index1 - ring1
    x = x - np.sum(x * z, axis=-1, keepdims=True) * z
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1), wrist.copy()
