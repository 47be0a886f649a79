"""Soft joint-limit loss: a cost that grows as a joint nears or crosses its range."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from semgrasp_env.retarget.errors import RetargetConfigError
from semgrasp_env.retarget.tasks.residual import weighted_error

__all__ = ["JointLimitTask"]


class JointLimitTask(mink.Task):
    """Penalise every limited hinge/slide joint that comes within ``margin`` of its range.

    Per joint, with range [lo, hi], the error is ``q - clip(q, lo + margin, hi - margin)``:
    zero in the comfortable band, growing linearly (cost quadratically) as the joint nears
    its limit and beyond it. It complements the hard :class:`retarget.JointRangeLimit`
    (which only stops a joint at the limit): the loss keeps the fit off the limits, where
    a physical hand's position actuators saturate. Its Jacobian is 1 on the active rows.

    Attributes:
        qpos_adr: qpos address of each limited joint.
        dof_adr: dof address of each limited joint.
        lower, upper: The band edges (range shrunk by the margin), per joint.
    """

    def __init__(self, model: mujoco.MjModel, weight: float, margin: float) -> None:
        """Create the task.

        Args:
            model: The robot model; all its limited hinge and slide joints are covered.
            weight: Cost per radian (or metre) beyond the band, >= 0.
            margin: Distance inside the range where the loss starts, >= 0.

        Raises:
            RetargetConfigError: If the weight or margin is negative, or a margin leaves a
                joint with an empty band.
        """
        if weight < 0 or margin < 0:
            raise RetargetConfigError("JointLimitTask weight and margin must be >= 0")
        types = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        joints = [
            j for j in range(model.njnt) if model.jnt_limited[j] and int(model.jnt_type[j]) in types
        ]
        rng = model.jnt_range[joints]
        if not joints:
            raise RetargetConfigError("JointLimitTask: the model has no limited hinge or slide")
        if np.any(rng[:, 1] - rng[:, 0] < 2 * margin):
            raise RetargetConfigError(
                f"JointLimitTask margin {margin} rad is more than half of some joint's range"
            )
        super().__init__(cost=np.full(len(joints), float(weight)), gain=1.0)
        self.k = len(joints)
        self.qpos_adr = model.jnt_qposadr[joints].copy()
        self.dof_adr = model.jnt_dofadr[joints].copy()
        self.lower = rng[:, 0] + margin
        self.upper = rng[:, 1] - margin
        self._rows = np.arange(self.k)
        self._jac = np.zeros((self.k, model.nv))
        self._weighted_jac = np.zeros((self.k, model.nv))

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Distance beyond the band per joint (k,), rad or m (signed)."""
        q = configuration.data.qpos[self.qpos_adr]
        return q - np.clip(q, self.lower, self.upper)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """1 where a joint is beyond its band, else 0 (k, nv)."""
        q = configuration.data.qpos[self.qpos_adr]
        active = (q < self.lower) | (q > self.upper)
        self._jac[self._rows, self.dof_adr] = active
        return self._jac

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """mink's weighted residual ``(cost J, -cost e, mu)`` with the Jacobian's few
        non-zeros written straight into the weighted one (the same values)."""
        error = self.compute_error(configuration)  # non-zero exactly beyond the band
        self._weighted_jac[self._rows, self.dof_adr] = self.cost * (error != 0)
        weighted, mu = weighted_error(self, error)
        return self._weighted_jac, weighted, mu
