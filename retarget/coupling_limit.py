"""The distal coupling as a hard mink limit: each coupling tendon stays in its range."""

from __future__ import annotations

import mink
import numpy as np
from semgrasp_env.retarget.coupling import Coupling

__all__ = ["CouplingLimit"]


class CouplingLimit(mink.Limit):
    """Inequalities ``lower <= L(q + dq) <= upper`` on the coupling tendons.

    The tendon length is linear in the joints, so the linearised constraint is exact: a
    configuration that starts inside the range stays inside after every mink step.
    """

    def __init__(self, coupling: Coupling) -> None:
        self.coupling = coupling
        self._G = np.vstack([coupling.dof_matrix, -coupling.dof_matrix])

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        """``G dq <= h`` with G = [A; -A], h = [upper - L; L - lower]."""
        del dt  # The constraint is on positions, not velocities.
        length = self.coupling.lengths(configuration.data.qpos)
        h = np.concatenate([self.coupling.upper - length, length - self.coupling.lower])
        return mink.Constraint(G=self._G, h=h)
