"""Validated settings of the grasp synthesiser: :class:`SynthesisConfig`, :class:`EnergyWeights`."""

from __future__ import annotations

import dataclasses
import math

from semgrasp_env.errors import SemGraspError

__all__ = ["EnergyWeights", "SynthesisConfig", "SynthesisConfigError"]


class SynthesisConfigError(SemGraspError):
    """A synthesis setting is out of range."""


def _positive(owner: str, name: str, value, *, allow_zero: bool = False) -> None:
    ok = isinstance(value, (int, float)) and math.isfinite(value)
    ok = ok and (value >= 0 if allow_zero else value > 0)
    if not ok:
        need = "a non-negative" if allow_zero else "a positive"
        raise SynthesisConfigError(f"{owner}.{name} must be {need} finite number, got {value!r}")


@dataclasses.dataclass(frozen=True)
class EnergyWeights:
    """Weights of the synthesis energy's terms (all dimensionless; distances in mm).

    Attributes:
        contact: Attraction of each active finger's (and, for power grasps, the palm's)
            nearest point to ``target_depth_m`` inside the surface (|mm|, smoothed L1).
        penetration: Hand sample points deeper in the object than the tolerance (mm²).
        object_in_hand: Object surface points inside the hand's capsules or palm hull
            beyond the tolerance (mm²).
        force_closure: Squared net contact force and torque of unit contact normals with
            jointly optimised non-negative weights (the wrench the grasp cannot balance).
        pad: Contacts on the back or sides of a finger instead of its pad.
        self_collision: Overlap of capsules of different fingers (mm²).
        pose_prior: Squared deviation from a relaxed grasping pose (rad², per-axis scaled).
        gravity: Squared residual of carrying the object's weight along the palm normal
            (the direction it hangs once the palm faces the table in the lift test) with
            frictionless contact forces of jointly optimised magnitudes, force and torque.
        cage: Per attracted digit, how far (per 10 mm) it falls short of digging 5 mm into
            the object were the object to move 5-20 mm out of the palm along the palm
            normal: digits that would block that motion cage the object against the pull
            it feels in the lift test (palm down), where friction alone slowly creeps.
    """

    contact: float = 1.0
    penetration: float = 2.0
    object_in_hand: float = 0.5
    force_closure: float = 30.0
    pad: float = 3.0
    self_collision: float = 1.0
    pose_prior: float = 4.0
    gravity: float = 10.0
    cage: float = 3.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            _positive("EnergyWeights", field.name, getattr(self, field.name), allow_zero=True)


@dataclasses.dataclass(frozen=True)
class SynthesisConfig:
    """Settings of :class:`~semgrasp_env.synthesis.GraspSynthesizer`.

    Attributes:
        batch: Candidates optimised together per round.
        max_rounds: Rounds of ``batch`` candidates before giving up on reaching ``n``.
        iterations: Adam steps per round.
        lr_rotation: Step size of the wrist rotation (rad).
        lr_translation: Step size of the wrist position (m).
        lr_joints: Step size of the finger hinges (rad).
        contact_threshold_m: A finger touches the object when its capsules are closer than
            this (the seed's CapGrasp threshold, 3 mm).
        max_penetration_m: Reject grasps that penetrate deeper than this.
        min_fingers: Reject grasps with fewer fingers (thumb included) in contact.
        require_thumb: Reject grasps whose thumb does not touch the object (no opposition).
        target_depth_m: Finger contacts are pulled this far into the surface, so the
            position controller of the simulated hand squeezes the object.
        penetration_tolerance_m: Finger penetration below this depth costs nothing.
        palm_penetration_tolerance_m: Palm penetration below this depth costs nothing (the
            palm is pulled to touch, not press: pressing pushes the object out).
        friction: Friction coefficient of the gravity-resistance check.
        max_gravity_residual: Reject grasps whose contacts (friction cones of
            ``friction``, unbounded force magnitudes) leave more than this fraction of
            the gravity wrench (along the palm normal) unbalanced; 1 disables the check.
        physics_check: Physics filter of candidates: "lift" runs the MANO lift
            environment's scripted lift (objects it can load: bundled, registered or mesh
            files) and falls back to "hold" for other targets; "hold" runs
            :class:`~semgrasp_env.synthesis.physics.HoldTest` (targets with collision
            hulls); "none" keeps geometric checks only.
        lift_cone: Friction cone of the lift check's MuJoCo scene ("elliptic" or
            "pyramidal").
        lift_impratio: Frictional-to-normal impedance ratio of the lift check's scene.
            Elliptic cones with a high impratio are MuJoCo's advice for grasping: with the
            soft pyramidal default (impratio 1) friction creeps, so objects held by
            friction slide out of any hand within the 2 s of lift and hold. 30, the lift
            environments' default; the other lift settings are theirs too
            (``PhysicsConfig``).
        hold_seconds: Duration of the hold test with gravity, seconds.
        hold_max_slide_m: Largest object slide in the palm frame that counts as held.
        min_separation_rad: Smallest angle between the palm directions of two returned
            grasps of one object (relaxed when too few grasps remain).
        weights: Energy weights.
    """

    batch: int = 32
    max_rounds: int = 8
    iterations: int = 300
    lr_rotation: float = 0.03
    lr_translation: float = 0.002
    lr_joints: float = 0.04
    contact_threshold_m: float = 0.003
    max_penetration_m: float = 0.005
    min_fingers: int = 3
    require_thumb: bool = True
    target_depth_m: float = 0.0015
    penetration_tolerance_m: float = 0.002
    palm_penetration_tolerance_m: float = 0.0005
    friction: float = 0.5
    max_gravity_residual: float = 0.25
    physics_check: str = "lift"
    lift_cone: str = "elliptic"
    lift_impratio: float = 30.0
    hold_seconds: float = 1.0
    hold_max_slide_m: float = 0.02
    min_separation_rad: float = 0.5
    weights: EnergyWeights = dataclasses.field(default_factory=EnergyWeights)

    def __post_init__(self) -> None:
        for name in ("batch", "max_rounds", "iterations", "min_fingers"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise SynthesisConfigError(
                    f"SynthesisConfig.{name} must be a positive integer, got {value!r}"
                )
        if self.min_fingers > 5:
            raise SynthesisConfigError(
                f"SynthesisConfig.min_fingers must be at most 5, got {self.min_fingers}"
            )
        for name in (
            "lr_rotation",
            "lr_translation",
            "lr_joints",
            "contact_threshold_m",
            "max_penetration_m",
            "friction",
            "hold_seconds",
            "hold_max_slide_m",
        ):
            _positive("SynthesisConfig", name, getattr(self, name))
        for name in (
            "target_depth_m",
            "penetration_tolerance_m",
            "palm_penetration_tolerance_m",
            "min_separation_rad",
        ):
            _positive("SynthesisConfig", name, getattr(self, name), allow_zero=True)
        if self.physics_check not in ("lift", "hold", "none"):
            raise SynthesisConfigError(
                "SynthesisConfig.physics_check must be 'lift', 'hold' or 'none', "
                f"got {self.physics_check!r}"
            )
        if self.lift_cone not in ("elliptic", "pyramidal"):
            raise SynthesisConfigError(
                f"SynthesisConfig.lift_cone must be 'elliptic' or 'pyramidal', got "
                f"{self.lift_cone!r}"
            )
        if not (isinstance(self.lift_impratio, (int, float)) and self.lift_impratio >= 1):
            raise SynthesisConfigError(
                f"SynthesisConfig.lift_impratio must be >= 1, got {self.lift_impratio!r}"
            )
        if not 0.0 < self.max_gravity_residual <= 1.0:
            raise SynthesisConfigError(
                "SynthesisConfig.max_gravity_residual must lie in (0, 1], "
                f"got {self.max_gravity_residual!r}"
            )
        if self.target_depth_m >= self.max_penetration_m:
            raise SynthesisConfigError(
                "SynthesisConfig.target_depth_m must be smaller than max_penetration_m "
                f"({self.target_depth_m} >= {self.max_penetration_m})"
            )
        if not isinstance(self.weights, EnergyWeights):
            raise SynthesisConfigError(
                f"SynthesisConfig.weights must be an EnergyWeights, got {type(self.weights)}"
            )
