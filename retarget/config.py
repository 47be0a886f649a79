"""The validated configuration of the MANO -> Shadow keypoint retargeter."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

from semgrasp_env.retarget.errors import RetargetConfigError

from semgrasp_env.shadow.constants import KEYPOINT_SITES, PAD_TO_TIP_M

if TYPE_CHECKING:
    from semgrasp_env.retarget.solver import Retargeter

__all__ = ["TIP_INSET_V1_M", "RetargetConfig"]

#: The fingertip insets of ``SemGrasp/ShadowLift-v1`` (the default before 0.3.0), metres:
#: they kept the pad targets where the ``-v0`` MANO tips had put them when the tips
#: moved out to the mesh's tip vertices.
TIP_INSET_V1_M = (0.0242, 0.0116, 0.0187, 0.0185, 0.0118)


@dataclass(frozen=True)
class RetargetConfig:
    """Weights, offsets and iteration budget of the keypoint fit (immutable, validated).

    Costs follow mink's convention: a task's error is multiplied by its weight and the
    solver minimises the sum of squares, so a weight is "cost per unit of error". The
    keypoint weights are per metre; the others say how many metres of keypoint error one
    unit of their error is worth (e.g. ``palm_orientation_weight=0.01`` trades 1 rad of
    palm rotation against 1 cm of fingertip error).

    Attributes:
        keypoint_sites: The keypoint map: the Shadow site pulled onto each of the 21 MANO
            keypoints, in keypoint order (default ``semgrasp_env.shadow.KEYPOINT_SITES``;
            see :mod:`retarget.keypoint_map`). Sites must exist in the hand model.
        tip_weight: Weight of the five fingertip pads (per metre).
        distal_weight: Weight of the DIP joints and the thumb IP (per metre).
        middle_weight: Weight of the PIP joints and the thumb MCP (per metre).
        knuckle_weight: Weight of the MCP knuckles and the thumb CMC (per metre).
        wrist_weight: Weight of the wrist keypoint (per metre).
        palm_orientation_weight: Weight of the palm frame's orientation (per radian).
        tip_inset_m: Per finger (thumb, index, middle, ring, pinky): how far back from the
            MANO tip keypoint, along the distal bone, the Shadow pad site is placed,
            metres. MANO tips are the mesh's tip vertices, the end of the finger (22.8-38.2
            mm beyond the last joint); the default, :data:`semgrasp_env.shadow.PAD_TO_TIP_M`
            (15.2 mm for the thumb, 13.05 mm for the fingers), puts the end of each Shadow
            fingertip there too. ``SemGrasp/ShadowLift-v1`` fits with
            :data:`TIP_INSET_V1_M`, which left the Shadow thumb ending 9 mm short of the
            MANO thumb (DexYCB labels, scripted: 55.1 % lifted against 69.7 %).
        limit_weight: Weight of the joint-limit loss (per radian beyond the margin);
            0 disables it.
        limit_margin_rad: The limit loss starts this far inside each joint's range
            (default twice the Shadow model's joint-limit margin of 0.01 rad, inside
            which the simulator's limit constraint already pushes back).
        coupling_weight: Weight of the distal coupling task (per metre of coupling
            tendon length away from 0, i.e. J0 = 1.142 J1); 0 disables it.
        hard_coupling: Also enforce the model's coupling-tendon range as a hard QP
            constraint (exact: the tendon length is linear in the joints).
        posture_weight: Weight of the posture regulariser pulling the finger joints to
            the relaxed hand, each at the middle of its range (per radian).
        penetration_weight: Weight of the contact stage's penetration loss on the links
            off the object's contacts (per metre of depth beyond their clearance).
        contact_penetration_weight: Weight of the penetration loss on the contact links
            (per metre of depth beyond ``contact_allowance_m``): every probe of a contact
            link is pushed out, not only the closest one the contact task drives.
        penetration_clearance_m: How far links off the object's contacts keep clear of
            its surface in the contact stage, metres.
        contact_weight: Weight of the contact task (per metre of gap error): the links
            standing for MANO parts in contact are driven to ``contact_target_m``.
        contact_target_m: Signed distance the contact links' surfaces are driven to,
            metres (negative: pressing in; in [-0.002, 0.001]).
        contact_allowance_m: How deep contact links may reach into the object before
            the penetration loss acts, metres (in [0, 0.002]; >= ``-contact_target_m``).
        contact_threshold_m: A MANO part within this distance of the object is in
            contact (:mod:`retarget.contact_map`), metres.
        contact_iterations: Iteration budget of the contact stage (it runs after the
            keypoint fit, only when an object is given); 0 skips it.
        contact_step: Fraction of each Gauss-Newton step the contact stage takes, in
            (0, 1]. The hulls' distance is piecewise linear and the penetration loss a
            hinge, so full steps overshoot and the stage oscillates about the surface
            (DexYCB labels, 16 iterations to the end: 84.5 % of the reachable contacts
            within 1 mm with full steps, 87.1 % with half ones, before the default weights).
        contact_tolerance_m: The contact stage stops once every contact link is within
            this of ``contact_target_m`` and no probe reaches more than this beyond its
            allowance, metres (> 0). Iterating on after that only oscillates about the
            surface: on the DexYCB labels stopping there puts 93.9 % of the reachable
            contacts within 1 mm in 10.5 iterations on average, against 88.8 % after all
            16 (``benchmarks/retargeting.py --dexycb``).
        contact_wrist_weight: Weight of the wrist's change during the contact stage (per
            radian; per metre for its translation), anchoring it where the keypoint fit
            put it; 0 (the default) lets the stage move it. The stage otherwise moves the
            wrist to get the hand out of DexYCB labels (a median 1 cm and 14 degrees where
            the lift holds them); at 10 (measured with 16 iterations run to the end) it put
            fewer contacts on the surface (85.8 % of the reachable ones within 1 mm
            against 88.8 %) and the scripted Shadow lift held more of the labels (66.5 %
            against 63.0 %; keypoints only: 69.7 %).
        velocity_weight: Sequences (:meth:`Retargeter.fit_sequence`): weight of each
            joint's change from the previous frame (per radian; per metre for the wrist
            translation).
        max_iterations: Iteration budget (one mink QP per iteration).
        step_tol_rad: Stop when the largest joint step is below this (rad or m).
        damping: mink's global Levenberg-Marquardt damping.
        keypoint_lm_damping: mink ``lm_damping`` of the keypoint task (damps the steps
            while targets are far, e.g. unreachable).
        unreachable_tip_m: A fit is flagged unreachable when a fingertip residual
            exceeds this, metres.
        solver: The QP backend: ``"daqp"`` (called directly, :func:`retarget.qp.solve_step`)
            or another installed qpsolvers backend.
    """

    keypoint_sites: tuple[str, ...] = KEYPOINT_SITES
    tip_weight: float = 1.0
    distal_weight: float = 0.2
    middle_weight: float = 0.2
    knuckle_weight: float = 0.2
    wrist_weight: float = 0.3
    palm_orientation_weight: float = 0.01
    tip_inset_m: tuple[float, float, float, float, float] = PAD_TO_TIP_M
    limit_weight: float = 0.2
    limit_margin_rad: float = 0.02
    coupling_weight: float = 1.0
    hard_coupling: bool = True
    posture_weight: float = 1e-3
    penetration_weight: float = 2.0
    contact_penetration_weight: float = 20.0
    penetration_clearance_m: float = 0.001
    contact_weight: float = 10.0
    contact_target_m: float = 0.0
    contact_allowance_m: float = 0.0005
    contact_threshold_m: float = 0.003
    contact_iterations: int = 24
    contact_step: float = 0.5
    contact_tolerance_m: float = 0.001
    contact_wrist_weight: float = 0.0
    velocity_weight: float = 0.03
    max_iterations: int = 8
    step_tol_rad: float = 1e-3
    damping: float = 1e-6
    keypoint_lm_damping: float = 0.0
    unreachable_tip_m: float = 0.01
    solver: str = "daqp"

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("max_iterations", "contact_iterations"):
                least = 1 if f.name == "max_iterations" else 0
                if isinstance(value, bool) or not isinstance(value, int) or value < least:
                    raise RetargetConfigError(
                        f"RetargetConfig.{f.name} must be an integer >= {least}, got {value!r}"
                    )
            elif f.name == "contact_target_m":
                if not _finite_number(value) or not -0.002 <= value <= 0.001:
                    raise RetargetConfigError(
                        "RetargetConfig.contact_target_m must be in [-0.002, 0.001] m "
                        f"(negative presses in), got {value!r}"
                    )
            elif f.name == "contact_step":
                if not _finite_number(value) or not 0.0 < value <= 1.0:
                    raise RetargetConfigError(
                        f"RetargetConfig.contact_step must be in (0, 1], got {value!r}"
                    )
            elif f.name == "hard_coupling":
                if not isinstance(value, bool):
                    raise RetargetConfigError(
                        f"RetargetConfig.hard_coupling must be True or False, got {value!r}"
                    )
            elif f.name == "solver":
                if not isinstance(value, str) or not value:
                    raise RetargetConfigError(
                        f"RetargetConfig.solver must name a qpsolvers backend, got {value!r}"
                    )
                if value != "daqp":
                    import qpsolvers

                    if value not in qpsolvers.available_solvers:
                        raise RetargetConfigError(
                            f"RetargetConfig.solver {value!r} is not an installed qpsolvers "
                            f"backend (installed: {', '.join(qpsolvers.available_solvers)}); "
                            "install it (e.g. pip install qpsolvers[proxqp]) or use 'daqp'"
                        )
            elif f.name == "keypoint_sites":
                if (
                    not isinstance(value, tuple)
                    or len(value) != 21
                    or not all(isinstance(v, str) and v for v in value)
                ):
                    raise RetargetConfigError(
                        "RetargetConfig.keypoint_sites must be a tuple of 21 site names (one "
                        f"per MANO keypoint, DESIGN.md order), got {value!r:.80}"
                    )
            elif f.name == "tip_inset_m":
                if (
                    not isinstance(value, tuple)
                    or len(value) != 5
                    or not all(_finite_number(v) and 0.0 <= v <= 0.03 for v in value)
                ):
                    raise RetargetConfigError(
                        "RetargetConfig.tip_inset_m must be a tuple of 5 distances in "
                        f"[0, 0.03] m (thumb, index, middle, ring, pinky), got {value!r}"
                    )
            else:
                if not _finite_number(value) or value < 0.0:
                    raise RetargetConfigError(
                        f"RetargetConfig.{f.name} must be a finite number >= 0, got {value!r}"
                    )
        if self.tip_weight <= 0.0:
            raise RetargetConfigError(
                "RetargetConfig.tip_weight must be > 0: the fingertips are what the fit is for"
            )
        if self.limit_margin_rad > 0.5:
            raise RetargetConfigError(
                f"RetargetConfig.limit_margin_rad must be <= 0.5 rad, got {self.limit_margin_rad}"
            )
        if self.contact_allowance_m > 0.002 or self.contact_allowance_m < -self.contact_target_m:
            raise RetargetConfigError(
                "RetargetConfig.contact_allowance_m must be in [-contact_target_m, 0.002] m "
                f"(contact links press {-self.contact_target_m} m in), got "
                f"{self.contact_allowance_m}"
            )
        if self.contact_tolerance_m <= 0.0:
            raise RetargetConfigError("RetargetConfig.contact_tolerance_m must be > 0")
        if self.step_tol_rad <= 0.0:
            raise RetargetConfigError("RetargetConfig.step_tol_rad must be > 0")
        if self.unreachable_tip_m <= 0.0:
            raise RetargetConfigError("RetargetConfig.unreachable_tip_m must be > 0")

    def build(self) -> Retargeter:
        """Return a :class:`retarget.Retargeter` using this configuration."""
        from semgrasp_env.retarget.solver import Retargeter

        return Retargeter(self)


def _finite_number(value: object) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(float(value))
    )
