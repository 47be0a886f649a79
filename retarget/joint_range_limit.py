"""The joints' ranges as a hard mink limit, for models of hinges and slides only."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from semgrasp_env.retarget.errors import RetargetConfigError

__all__ = ["JointRangeLimit"]


class JointRangeLimit(mink.Limit):
    """Inequalities ``lower <= q + dq <= upper`` (scaled by ``gain``) on the limited joints.

    The same constraint as :class:`mink.ConfigurationLimit` (the same rows, the same
    values), computed in one vector expression: for hinge and slide joints the tangent
    difference of two configurations is their plain difference. The retargeter builds it
    once per iteration, so the per-joint MuJoCo calls of the general limit were a visible
    share of a fit.

    Attributes:
        qpos_adr: qpos address of each limited joint.
        dof_adr: dof address of each limited joint.
        lower, upper: The joints' ranges, rad or m.
        gain: The share of the distance to a limit one step may cover, in (0, 1].
    """

    def __init__(self, model: mujoco.MjModel, gain: float = 0.95) -> None:
        """Create the limit.

        Args:
            model: The robot model; its limited joints must be hinges or slides.
            gain: As :class:`mink.ConfigurationLimit`'s (its default, 0.95).

        Raises:
            RetargetConfigError: If the gain is outside (0, 1] or a limited joint is a
                ball or free joint (use :class:`mink.ConfigurationLimit` there).
        """
        if not 0.0 < gain <= 1.0:
            raise RetargetConfigError(f"JointRangeLimit gain must be in (0, 1], got {gain}")
        simple = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        joints = np.flatnonzero(model.jnt_limited)
        other = [int(j) for j in joints if int(model.jnt_type[j]) not in simple]
        if other:
            name = model.joint(other[0]).name or f"joint {other[0]}"
            raise RetargetConfigError(
                f"JointRangeLimit covers hinge and slide joints only; {name!r} is a limited "
                "ball or free joint: use mink.ConfigurationLimit"
            )
        self.qpos_adr = model.jnt_qposadr[joints].copy()
        self.dof_adr = model.jnt_dofadr[joints].copy()
        self.lower = model.jnt_range[joints, 0].copy()
        self.upper = model.jnt_range[joints, 1].copy()
        self.gain = float(gain)
        rows = np.eye(model.nv)[self.dof_adr]
        self._G = np.vstack([rows, -rows]) if joints.size else None

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        """``G dq <= h`` with G = [P; -P], h = gain [upper - q; q - lower]."""
        del dt  # The constraint is on positions, not velocities.
        if self._G is None:
            return mink.Constraint()
        q = configuration.data.qpos[self.qpos_adr]
        h = np.concatenate([self.gain * (self.upper - q), self.gain * (q - self.lower)])
        return mink.Constraint(G=self._G, h=h)
