"""Posture task for hands of hinges and slides: mink's, with its residual formed directly."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from numpy.typing import ArrayLike
from semgrasp_env.retarget.errors import RetargetConfigError
from semgrasp_env.retarget.tasks.residual import weighted_error

__all__ = ["PostureTask"]


class PostureTask(mink.PostureTask):
    """:class:`mink.PostureTask` (error ``q - q*``, Jacobian the identity) for models whose
    joints are all hinges and slides.

    There the tangent difference of two configurations is their plain difference and no
    column is masked, so the weighted residual is ``(diag(cost), -cost (q - q*), mu)``:
    formed here in two vector operations, with ``diag(cost)`` kept between calls, instead
    of mink's generic path (a fresh identity matrix and a product per call). The values
    are the same.
    """

    def __init__(self, model: mujoco.MjModel, cost: ArrayLike, lm_damping: float = 0.0) -> None:
        """Create the task.

        Args:
            model: The robot model (hinge and slide joints only).
            cost: Per-dof cost (nv,) or one for all, >= 0 (per radian or metre).
            lm_damping: mink's Levenberg-Marquardt damping of this task.

        Raises:
            RetargetConfigError: If the model has a ball or free joint.
        """
        simple = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        if any(int(t) not in simple for t in model.jnt_type) or model.nq != model.nv:
            raise RetargetConfigError(
                "PostureTask covers models of hinge and slide joints; use mink.PostureTask"
            )
        self._weighted_jac = np.zeros((model.nv, model.nv))
        super().__init__(model, cost=cost, gain=1.0, lm_damping=lm_damping)

    def set_cost(self, cost: ArrayLike) -> None:
        """Set the per-dof cost (nv,) or one for all (as :class:`mink.PostureTask`)."""
        super().set_cost(cost)
        self._weighted_jac[:] = np.diag(self.cost)

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """mink's weighted residual ``(cost J, -cost e, mu)`` (the same values)."""
        if self.target_q is None:
            raise mink.TargetNotSet(self.__class__.__name__)
        weighted, mu = weighted_error(self, configuration.data.qpos - self.target_q)
        return self._weighted_jac, weighted, mu
