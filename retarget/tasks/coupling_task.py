"""The distal coupling as a task: J0 follows J1 along the model's coupling tendon."""

from __future__ import annotations

import mink
import numpy as np
from semgrasp_env.retarget.coupling import Coupling
from semgrasp_env.retarget.tasks.residual import weighted_error

__all__ = ["CouplingTask"]


class CouplingTask(mink.Task):
    """Drive each coupling tendon's length to the centre of its range.

    For the Shadow's fingers that is ``0.00705 J0 - 0.00805 J1 = 0``, i.e. J0 = 1.142 J1,
    the relation the simulated hand's tendon keeps (within +-1 mm, +-0.142 rad). The error
    is linear in the joints, so one Gauss-Newton step satisfies it exactly when nothing
    pulls against it.
    """

    def __init__(self, coupling: Coupling, weight: float) -> None:
        """Create the task.

        Args:
            coupling: The coupling tendons (see :func:`retarget.coupling.coupling_from_model`).
            weight: Cost per metre of tendon length away from the range centre, >= 0.
        """
        super().__init__(cost=np.full(len(coupling.names), float(weight)), gain=1.0)
        self.k = len(coupling.names)
        self.coupling = coupling
        self._centre = 0.5 * (coupling.lower + coupling.upper)

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Tendon lengths minus their range centres (T,), metres."""
        return self.coupling.lengths(configuration.data.qpos) - self._centre

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """The tendons' constant length Jacobian (T, nv)."""
        return self.coupling.dof_matrix

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """mink's weighted residual ``(cost J, -cost e, mu)`` without its generic
        steps (the same values)."""
        weighted, mu = weighted_error(self, self.compute_error(configuration))
        return self.cost[:, None] * self.coupling.dof_matrix, weighted, mu
