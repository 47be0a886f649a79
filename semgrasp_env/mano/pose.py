"""MANO parameters <-> qpos of the MANO-like MuJoCo hand (see `mano.model.hand_model`)."""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from semgrasp_env.errors import ManoRangeWarning
from semgrasp_env.mano.constants import HAND_JOINT_NAMES, JOINT_RANGES, NQ
from semgrasp_env.mano.kinematics import _batch, euler_to_rotvec, keypoints, rotvec_to_euler

__all__ = ["ManoParams", "QposFit", "from_qpos", "qpos"]


class QposFit(NamedTuple):
    """Result of :func:`qpos` with ``return_residual=True``.

    Attributes:
        qpos: Hand qpos (..., 51).
        residual_m: Largest keypoint displacement caused by clipping to the joint ranges,
            per pose (...), metres; 0 for poses inside the ranges.
        clipped: Whether any hinge of the pose was clipped (...).
    """

    qpos: NDArray[np.float64]
    residual_m: NDArray[np.float64]
    clipped: NDArray[np.bool_]


class ManoParams(NamedTuple):
    """MANO parameters: global_orient (..., 3), transl (..., 3), hand_pose (..., 45)."""

    global_orient: NDArray[np.float64]
    transl: NDArray[np.float64]
    hand_pose: NDArray[np.float64]


def qpos(
    global_orient: ArrayLike,
    transl: ArrayLike,
    hand_pose: ArrayLike,
    *,
    return_residual: bool = False,
) -> NDArray[np.float64] | QposFit:
    """Return the hand qpos that reproduces a MANO pose.

    Each joint's Rodrigues rotation becomes the intrinsic XYZ Euler angles of its three
    hinges; the wrist slides take ``transl`` and the wrist hinges ``global_orient``. Hinge
    angles outside :data:`~semgrasp_env.mano.constants.JOINT_RANGES` are clipped: the
    resulting keypoint change is returned (``return_residual=True``) or, when non-zero,
    reported with a :class:`~semgrasp_env.errors.ManoRangeWarning`.

    Args:
        global_orient: Axis-angle of the wrist, shape (..., 3), radians.
        transl: MANO translation, shape (..., 3), metres.
        hand_pose: Axis-angle of joints 1..15, shape (..., 45) or (..., 15, 3), radians.
        return_residual: Return a :class:`QposFit` instead of the bare qpos.

    Returns:
        qpos of shape (..., 51), or a :class:`QposFit`.
    """
    batch, go, tr, hp = _batch(global_orient, transl, hand_pose)
    euler = rotvec_to_euler(hp)
    lo, hi = JOINT_RANGES[..., 0], JOINT_RANGES[..., 1]
    inside = np.clip(euler, lo, hi)
    clipped = np.any(inside != euler, axis=(1, 2))
    q = np.concatenate([tr, rotvec_to_euler(go), inside.reshape(-1, 45)], axis=1)
    residual = np.zeros(len(q))
    if clipped.any():
        c = clipped
        before = keypoints(go[c], tr[c], hp[c])
        after = keypoints(go[c], tr[c], euler_to_rotvec(inside[c]))
        residual[c] = np.linalg.norm(after - before, axis=-1).max(axis=-1)
        if not return_residual:
            worst = int(np.argmax(residual))
            excess = np.maximum(euler[worst] - hi, lo - euler[worst]).ravel()
            joint = HAND_JOINT_NAMES[int(np.argmax(excess))]
            warnings.warn(
                f"{int(c.sum())} of {len(q)} MANO poses lie outside the hand's joint ranges "
                f"and were clipped; largest keypoint change {1000 * residual[worst]:.1f} mm "
                f"(pose {worst}, hinge {joint!r} by {np.max(excess):.3f} rad). "
                "Pass return_residual=True to get the residual of every pose.",
                ManoRangeWarning,
                stacklevel=2,
            )
    q = q.reshape(*batch, NQ)
    if return_residual:
        return QposFit(q, residual.reshape(batch), clipped.reshape(batch))
    return q


def from_qpos(qpos: ArrayLike) -> ManoParams:
    """Return the MANO parameters of a hand qpos (..., 51): the inverse of :func:`qpos`."""
    q = np.asarray(qpos, dtype=float)
    if q.shape[-1:] != (NQ,):
        raise ValueError(f"qpos must have shape (..., {NQ}), got {q.shape}")
    hand_pose = euler_to_rotvec(q[..., 6:].reshape(*q.shape[:-1], 15, 3))
    return ManoParams(
        euler_to_rotvec(q[..., 3:6]), q[..., :3].copy(), hand_pose.reshape(*q.shape[:-1], 45)
    )
