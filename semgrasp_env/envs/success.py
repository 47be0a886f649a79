"""The lift verdict: one small pure function of the object-in-wrist trajectory.

The SemGrasp paper's rule: a lift succeeds unless the object slid more than 4 cm relative
to the hand. "Relative to the hand" is the object's position expressed in the wrist frame;
its displacement is measured from the moment the object is released to the end.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["FAILURES", "LiftVerdict", "judge_lift"]

#: Failure reasons, most severe first.
FAILURES = ("unstable", "dropped", "slid", "not lifted", "touched table")


class LiftVerdict(NamedTuple):
    """Outcome of a lift.

    Attributes:
        success: The object was lifted and never slid more than the threshold.
        max_slide_m: Largest displacement of the object in the wrist frame since release (m).
        lift_m: Rise of the object's position since release, at the last sample (m).
        failure: None on success, else one of :data:`FAILURES`.
    """

    success: bool
    max_slide_m: float
    lift_m: float
    failure: str | None


def judge_lift(
    object_in_wrist: ArrayLike,
    object_z: ArrayLike,
    *,
    slide_threshold: float = 0.04,
    min_lift: float = 0.05,
    drop_height: float = 0.01,
    unstable: bool = False,
    touched_table: bool = False,
) -> LiftVerdict:
    """Judge a lift from samples taken from the object's release to the end.

    Args:
        object_in_wrist: Object position in the wrist frame per sample (T, 3), metres;
            the first sample is the moment of release.
        object_z: Object height in the world per sample (T,), metres.
        slide_threshold: Largest allowed displacement in the wrist frame (m); the
            displacement must not *exceed* it.
        min_lift: Rise of the object needed to count as lifted (m). The default (5 cm, half
            the 10 cm lift) is implied by the slide rule when the wrist rises fully.
        drop_height: A failed lift whose object ends less than this above its release
            height is a "dropped" object rather than one that "slid" (m).
        unstable: The simulation went unstable (verdict "unstable").
        touched_table: The object touched the table when it must not (D-Grasp protocol).

    Returns:
        The :class:`LiftVerdict`.
    """
    rel = np.asarray(object_in_wrist, dtype=float).reshape(-1, 3)
    z = np.asarray(object_z, dtype=float).reshape(-1)
    if len(rel) == 0 or len(rel) != len(z):
        raise ValueError(f"need matching non-empty samples, got {len(rel)} and {len(z)}")
    finite = bool(np.all(np.isfinite(rel)) and np.all(np.isfinite(z)))
    max_slide = float(np.linalg.norm(rel - rel[0], axis=1).max()) if finite else float("inf")
    lift = float(z[-1] - z[0]) if finite else float("nan")
    if unstable or not finite:
        return LiftVerdict(False, max_slide, lift, "unstable")
    if max_slide > slide_threshold:
        reason = "dropped" if lift < drop_height else "slid"
        return LiftVerdict(False, max_slide, lift, reason)
    if touched_table:
        return LiftVerdict(False, max_slide, lift, "touched table")
    if lift < min_lift:
        return LiftVerdict(False, max_slide, lift, "not lifted")
    return LiftVerdict(True, max_slide, lift, None)
