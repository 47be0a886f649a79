"""CapGrasp-style low-level annotations of grasps: touching fingers, parts, an instruction.

The seed's CapGrasp data annotates each grasp with the fingers in contact with the object
(hand-object distance below 3 mm) and, for objects with parts, the part they touch; an
instruction is written from those facts. :func:`annotate` does the same for any MANO-form
grasp, measuring contacts with the simulated hand's collision geometry
(:func:`~semgrasp_env.synthesis.contact.analyze_contacts`); :func:`instruction_text`
turns the facts into text, e.g. "pinch the pen with the thumb and index finger" or
"hold the mug by its handle with the thumb and four fingers".
"""

from __future__ import annotations

from collections import Counter
from typing import NamedTuple

import numpy as np

from semgrasp_env.errors import SemGraspError
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.mano.constants import FINGERS
from semgrasp_env.synthesis.contact import CONTACT_THRESHOLD_M, GROUPS, analyze_contacts
from semgrasp_env.synthesis.target import GraspTarget

__all__ = ["GRASP_TYPES", "GraspAnnotation", "annotate", "instruction_text"]

#: Grasp types of :attr:`GraspAnnotation.grasp_type`.
GRASP_TYPES = ("pinch", "precision", "power", "hook", "none")

_NUMBER = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five"}


class GraspAnnotation(NamedTuple):
    """Low-level annotation of one grasp.

    Attributes:
        id: The grasp's id.
        object: The grasp's object field.
        fingers: Fingers touching the object, in ``FINGERS`` order (thumb .. pinky).
        palm: Whether the palm touches the object.
        parts: Object parts touched by the fingers and palm, most touched first (empty
            for objects without part labels).
        grasp_type: "pinch" (thumb and one finger), "precision" (thumb and two or more
            fingers, no palm), "power" (palm and thumb with fingers), "hook" (fingers or
            palm without the thumb) or "none" (fewer than two contacts).
        approach: "above", "below" or "side": where the palm comes from in the object's
            frame (z up).
        distance_m: Signed distance of each contact group (``GROUPS``) to the object, m.
        penetration_m: Deepest penetration of the hand into the object, metres.
        text: The instruction built from the above.
    """

    id: str
    object: str
    fingers: tuple[str, ...]
    palm: bool
    parts: tuple[str, ...]
    grasp_type: str
    approach: str
    distance_m: dict[str, float]
    penetration_m: float
    text: str


def _grasp_type(fingers: tuple[str, ...], palm: bool) -> str:
    thumb = "thumb" in fingers
    others = [f for f in fingers if f != "thumb"]
    if len(fingers) + int(palm) < 2:
        return "none"
    if not thumb:
        return "hook"
    if palm:
        return "power"
    return "pinch" if len(others) == 1 else "precision"


def _approach(palm_normal: np.ndarray) -> str:
    z = float(palm_normal[2])
    if z < -0.7:
        return "above"
    if z > 0.7:
        return "below"
    return "side"


def _finger_phrase(fingers: tuple[str, ...], palm: bool) -> str:
    thumb = "thumb" in fingers
    others = [f for f in fingers if f != "thumb"]
    if palm and thumb and len(others) == 4:
        return "the whole hand"
    if not thumb:
        count = f"{_NUMBER[len(others)]} finger{'s' if len(others) > 1 else ''}" if others else ""
        if palm and count:
            return f"the palm and {count}"
        return "the palm" if palm else count
    if len(others) == 1:
        phrase = f"the thumb and {others[0]} finger"
    elif len(others) in (2, 3):
        phrase = "the thumb, " + ", ".join(others[:-1]) + f" and {others[-1]} fingers"
    else:
        phrase = f"the thumb and {_NUMBER[len(others)]} fingers" if others else "the thumb"
    return ("the palm, " + phrase.removeprefix("the ")) if palm else phrase


def instruction_text(
    label: str,
    fingers: tuple[str, ...],
    palm: bool,
    parts: tuple[str, ...] = (),
    approach: str | None = None,
) -> str:
    """An instruction from contact facts (deterministic).

    Args:
        label: Object noun ("mug").
        fingers: Fingers in contact (``FINGERS`` names).
        palm: Whether the palm touches.
        parts: Parts touched, most touched first; the first one is named.
        approach: "above", "below", "side" or None (not mentioned).

    Examples:
        >>> instruction_text("pen", ("thumb", "index"), False)
        'pinch the pen with the thumb and index finger'
        >>> instruction_text("mug", ("thumb", "index", "middle", "ring", "pinky"), False,
        ...                  ("handle",))
        'hold the mug by its handle with the thumb and four fingers'
    """
    unknown = [f for f in fingers if f not in FINGERS]
    if unknown:
        raise SemGraspError(f"unknown finger names {unknown}; use {FINGERS}")
    fingers = tuple(f for f in FINGERS if f in fingers)
    kind = _grasp_type(fingers, palm)
    verb = {"pinch": "pinch", "precision": "hold", "power": "grasp", "hook": "hook"}.get(
        kind, "touch"
    )
    text = f"{verb} the {label}"
    if parts:
        text += f" by its {parts[0]}"
    phrase = _finger_phrase(fingers, palm)
    if phrase:
        text += f" with {phrase}"
    if approach in ("above", "below"):
        text += f" from {approach}"
    elif approach == "side":
        text += " from the side"
    return text


def annotate(
    grasp: ReferenceGrasp,
    target: GraspTarget,
    *,
    threshold_m: float = CONTACT_THRESHOLD_M,
    with_approach: bool = True,
) -> GraspAnnotation:
    """Annotate a MANO-form grasp of ``target``.

    Args:
        grasp: The grasp (MANO form).
        target: Its object.
        threshold_m: Contact distance threshold (3 mm, as CapGrasp).
        with_approach: Mention where the palm comes from in the text.

    Raises:
        SemGraspError: The grasp is in the keypoint form (contacts need the hand pose).
    """
    if grasp.form != "mano":
        raise SemGraspError(
            f"grasp {grasp.id!r} has only keypoints; annotation needs MANO parameters "
            "(global_orient, transl, hand_pose) to place the hand's geometry"
        )
    a = analyze_contacts(
        target, grasp.global_orient, grasp.transl, grasp.hand_pose, threshold_m=threshold_m
    )
    fingers = a.fingers_in_contact
    palm = "palm" in a.in_contact
    touched = [GROUPS.index(g) for g in a.in_contact]
    counts = Counter(a.contact_parts[i] for i in touched if a.contact_parts[i] is not None)
    parts = tuple(p for p, _ in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))
    approach = _approach(a.palm_normal)
    text = instruction_text(target.label, fingers, palm, parts, approach if with_approach else None)
    return GraspAnnotation(
        id=grasp.id,
        object=grasp.object,
        fingers=fingers,
        palm=palm,
        parts=parts,
        grasp_type=_grasp_type(fingers, palm),
        approach=approach,
        distance_m={g: float(d) for g, d in zip(GROUPS, a.distance_m, strict=True)},
        penetration_m=a.penetration_m,
        text=text,
    )
