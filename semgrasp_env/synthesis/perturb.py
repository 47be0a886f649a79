"""Degraded copies of grasps, to check that scoring tells good grasps from bad ones."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from scipy.spatial.transform import Rotation

from semgrasp_env.errors import SemGraspError
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.mano.kinematics import euler_to_rotvec, palm_normal, rotvec_to_euler

__all__ = ["perturb"]


def _unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _suffix(translation_m: float, rotation_rad: float, finger_open: float) -> str:
    parts = []
    if translation_m:
        parts.append(f"t{1000 * translation_m:g}mm")
    if rotation_rad:
        parts.append(f"r{math.degrees(rotation_rad):.3g}deg")
    if finger_open:
        parts.append(f"open{100 * finger_open:g}")
    return "~" + "-".join(parts)


def perturb(
    grasps: Iterable[ReferenceGrasp],
    *,
    translation_m: float = 0.0,
    rotation_rad: float = 0.0,
    finger_open: float = 0.0,
    seed: int = 0,
    direction: str = "random",
) -> list[ReferenceGrasp]:
    """Return degraded copies of grasps (same order, new ids, same object and text).

    Each copy is moved by exactly ``translation_m`` along a random direction (or, with
    ``direction="back"``, backwards along the negative palm normal, away from the object,
    so the fingers close on air), turned by
    exactly ``rotation_rad`` about a random axis through the wrist joint (the MANO global
    rotation's pivot, so the wrist stays put and the fingers swing), and has its fingers
    opened: every finger hinge angle (the hand's qpos, intrinsic XYZ Euler angles of each
    joint) is scaled by ``1 - finger_open`` towards the flat hand, which stays inside the
    joint ranges. Directions and axes are drawn per grasp from ``seed``.

    The new id is the old one plus a suffix naming the perturbation, e.g.
    ``"mug-003~t30mm"`` or ``"mug-003~r20deg-open50"``.

    Args:
        grasps: Grasps to degrade (MANO form; keypoint-form grasps allow translation and
            rotation only).
        translation_m: Offset length, metres (e.g. 0.03: lifts should then fail).
        rotation_rad: Rotation angle about the wrist, radians, in [0, pi].
        finger_open: Share of the way to the flat hand, in [0, 1].
        seed: Random seed of the directions.
        direction: "random" or "back" (see above).

    Raises:
        SemGraspError: A parameter is out of range, nothing would change, or a
            keypoint-form grasp is asked to open its fingers.
    """
    checks = (
        ("translation_m", translation_m, 0.0, 1.0),
        ("rotation_rad", rotation_rad, 0.0, math.pi),
        ("finger_open", finger_open, 0.0, 1.0),
    )
    for name, value, lo, hi in checks:
        if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
            raise SemGraspError(f"perturb: {name} must be a number in [{lo}, {hi:.4g}], got "
                                f"{value!r}")  # fmt: skip
    if direction not in ("random", "back"):
        raise SemGraspError(f"perturb: direction must be 'random' or 'back', got {direction!r}")
    if translation_m == 0 and rotation_rad == 0 and finger_open == 0:
        raise SemGraspError(
            "perturb: nothing to do; give translation_m, rotation_rad or finger_open"
        )
    grasps = list(grasps)
    rng = np.random.default_rng(seed)
    offsets = _unit_vectors(rng, len(grasps)) * translation_m
    axes = _unit_vectors(rng, len(grasps))
    suffix = _suffix(translation_m, rotation_rad, finger_open)
    out = []
    for g, offset, axis in zip(grasps, offsets, axes, strict=True):
        if not isinstance(g, ReferenceGrasp):
            raise SemGraspError(f"perturb expects ReferenceGrasp objects, got {type(g)}")
        if direction == "back":
            offset = -palm_normal(g.keypoints()) * translation_m
        turn = Rotation.from_rotvec(axis * rotation_rad)
        new_id = f"{g.id}{suffix}"
        if g.form == "joints":
            if finger_open:
                raise SemGraspError(
                    f"grasp {g.id!r} has only keypoints; finger_open needs MANO parameters"
                )
            joints = np.asarray(g.joints)
            wrist = joints[0]
            moved = turn.apply(joints - wrist) + wrist + offset
            out.append(g.replace(id=new_id, joints=moved))
            continue
        global_orient = (turn * Rotation.from_rotvec(np.array(g.global_orient))).as_rotvec()
        hand_pose = np.asarray(g.hand_pose)
        if finger_open:
            euler = rotvec_to_euler(hand_pose.reshape(15, 3)) * (1.0 - finger_open)
            hand_pose = euler_to_rotvec(euler).reshape(45)
        out.append(
            g.replace(
                id=new_id,
                global_orient=global_orient,
                transl=np.asarray(g.transl) + offset,
                hand_pose=hand_pose,
            )
        )
    return out
