"""Per-episode randomisation of the lift environments, for training (off by default).

``LiftEnv(randomization=DomainRandomization(...))`` (or ``gym.make(..., randomization=...)``)
draws, at every ``reset`` and from the environment's own seeded generator
(``env.np_random``, so the same seed gives the same episodes):

- the reference: the wrist moved uniformly within +-``reference_wrist_m`` per axis and its
  three hinges within +-``reference_wrist_rad``, every finger joint within
  +-``reference_joint_rad`` (clipped to its range; a coupled Shadow J0 follows its J1). The
  goal the policy sees, the scripted plan and the formation error follow the perturbed
  reference; the object does not move (D-Grasp perturbs its references the same way:
  wrist +-2 cm, joints +-0.05 rad);
- the yaw of the grasp pair: object and reference hand turned together about the vertical
  through the object's origin by an angle uniform in +-``yaw_rad``. The physics is the same
  (the table is a plane, gravity vertical) and so is the observation (wrist frame); the
  wrist's hinge angles and the world-frame wrist actions are not. A policy therefore cannot
  see the yaw, and its wrist residuals (world axes) mean something else under each one:
  the yaw blurs them rather than teaching an invariance (off in ``dgrasp()``);
- the start pose: the wrist starts up to +-``start_wrist_m`` per axis off the approach's
  first target (the servos bring it back);
- the physics: the hand's sliding friction, the object's mass (with its inertia: the same
  shape) and the finger servos' gains (``kp``; a position servo's bias with it, its damping
  kept) each
  multiplied by a factor drawn uniformly from its (low, high) range, reset to the nominal
  values of the scene first;
- noise: Gaussian noise of standard deviation ``observation_noise`` on every observation
  entry except the contact flags, the phase, its progress and the time; ``action_noise``
  on every action entry (action units, before the clip to [-1, 1]).
"""

from __future__ import annotations

import dataclasses
import math

from semgrasp_env.errors import ConfigError

__all__ = ["DomainRandomization"]


def _number(value: object) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(float(value))
    )


@dataclasses.dataclass(frozen=True)
class DomainRandomization:
    """What a lift environment draws at each reset (see the module docstring).

    Attributes:
        yaw_rad: Yaw of the grasp pair about the vertical, +- (rad; at most pi).
        reference_wrist_m: Wrist translation of the reference, +- per axis (m).
        reference_wrist_rad: Wrist hinge angles of the reference, +- each (rad).
        reference_joint_rad: Finger joints of the reference, +- each (rad).
        start_wrist_m: Wrist start position off the approach's first target, +- per axis (m).
        hand_friction: (low, high) factor on the hand geoms' sliding friction.
        object_mass: (low, high) factor on the object's mass and inertia.
        finger_gain: (low, high) factor on the finger servos' position gain.
        observation_noise: Standard deviation of Gaussian observation noise.
        action_noise: Standard deviation of Gaussian action noise (action units).
    """

    yaw_rad: float = 0.0
    reference_wrist_m: float = 0.0
    reference_wrist_rad: float = 0.0
    reference_joint_rad: float = 0.0
    start_wrist_m: float = 0.0
    hand_friction: tuple[float, float] = (1.0, 1.0)
    object_mass: tuple[float, float] = (1.0, 1.0)
    finger_gain: tuple[float, float] = (1.0, 1.0)
    observation_noise: float = 0.0
    action_noise: float = 0.0

    def __post_init__(self) -> None:
        limits = {
            "yaw_rad": math.pi,
            "reference_wrist_m": 0.05,
            "reference_wrist_rad": 0.5,
            "reference_joint_rad": 0.5,
            "start_wrist_m": 0.05,
            "observation_noise": 1.0,
            "action_noise": 1.0,
        }
        for name, most in limits.items():
            value = getattr(self, name)
            if not _number(value) or not 0.0 <= value <= most:
                raise ConfigError(
                    f"DomainRandomization.{name} must be a number in [0, {most}], got {value!r}"
                )
        for name in ("hand_friction", "object_mass", "finger_gain"):
            value = getattr(self, name)
            if (
                not isinstance(value, tuple)
                or len(value) != 2
                or not all(_number(v) for v in value)
                or not 0.0 < value[0] <= value[1] <= 10.0
            ):
                raise ConfigError(
                    f"DomainRandomization.{name} must be a (low, high) tuple of factors with "
                    f"0 < low <= high <= 10 (1, 1: off), got {value!r}"
                )

    @classmethod
    def dgrasp(cls) -> DomainRandomization:
        """D-Grasp's reset noise (wrist +-2 cm, joints +-0.05 rad) with moderate physics
        ranges (friction and servo gains +-20 %, object mass x0.5-1.5) and a little noise."""
        return cls(
            reference_wrist_m=0.02,
            reference_joint_rad=0.05,
            start_wrist_m=0.01,
            hand_friction=(0.8, 1.2),
            object_mass=(0.5, 1.5),
            finger_gain=(0.8, 1.2),
            observation_noise=0.01,
            action_noise=0.02,
        )

    @property
    def perturbs_reference(self) -> bool:
        """Whether the reference grasp moves."""
        return bool(self.reference_wrist_m or self.reference_wrist_rad or self.reference_joint_rad)

    @property
    def changes_physics(self) -> bool:
        """Whether a model parameter is drawn."""
        return any(getattr(self, n) != (1.0, 1.0) for n in ("hand_friction", "object_mass",
                                                             "finger_gain"))  # fmt: skip
