"""One iteration of the fit: mink's tasks and limits as one dense QP, solved directly.

:func:`solve_step` builds the quadratic program :func:`mink.build_ik` builds (the tasks'
weighted residuals stacked, ``H = W^T W`` plus the damping, the limits' inequalities
stacked) with the same arithmetic, so its steps equal :func:`mink.solve_ik`'s bit for
bit, and hands it to DAQP without qpsolvers' problem objects. It leaves out what a fit
does not need per iteration: mink's configuration-limit check (the hard limits keep every
iterate inside) and equality constraints. That wrapping cost about 0.6 ms of a 10 ms fit
with the object (CPU, side by side).
"""

from __future__ import annotations

from collections.abc import Sequence
from ctypes import c_int

import daqp
import mink
import numpy as np
import qpsolvers
from numpy.typing import NDArray
from semgrasp_env.retarget.errors import RetargetConfigError

__all__ = ["solve_step"]

_NO_LOWER = -1e30  # DAQP's "no lower bound" (what qpsolvers passes for G dq <= h)


def solve_step(
    configuration: mink.Configuration,
    tasks: Sequence[mink.Task],
    limits: Sequence[mink.Limit],
    damping: float,
    solver: str = "daqp",
) -> NDArray[np.float64]:
    """The step ``dq`` (tangent space, dt = 1) minimising the tasks' weighted residuals.

    Args:
        configuration: The configuration to step from.
        tasks: mink tasks that expose a weighted residual (every task of the fit).
        limits: mink limits, as inequalities ``G dq <= h``.
        damping: The global Levenberg-Marquardt damping (added to H's diagonal).
        solver: ``"daqp"`` (called directly) or another qpsolvers backend.

    Returns:
        The step, shape (nv,).

    Raises:
        mink.NoSolutionFound: If the QP has no solution (e.g. infeasible limits).
        RetargetConfigError: If a task has no weighted residual (a dense Hessian).
    """
    nv = configuration.model.nv
    jacobians: list[NDArray[np.float64]] = []
    errors: list[NDArray[np.float64]] = []
    mu = 0.0
    for task in tasks:
        residual = task.compute_qp_residual(configuration)
        if residual is None:  # mink's dense-Hessian tasks: not used by the fit
            raise RetargetConfigError(
                f"{type(task).__name__} has no weighted residual: use mink.solve_ik for it"
            )
        jacobian, error, task_mu = residual
        jacobians.append(jacobian)
        errors.append(error)
        mu += task_mu
    w = np.vstack(jacobians)
    h_mat = w.T @ w
    c = -(np.concatenate(errors) @ w)
    h_mat.flat[:: nv + 1] += damping + mu
    rows = [lim.compute_qp_inequalities(configuration, 1.0) for lim in limits]
    rows = [r for r in rows if not r.inactive]
    if rows:
        g = np.vstack([r.G for r in rows])
        h = np.hstack([r.h for r in rows])
    else:
        g, h = np.zeros((0, nv)), np.zeros(0)
    if solver != "daqp":
        x = qpsolvers.solve_qp(h_mat, c, g if rows else None, h if rows else None, solver=solver)
        if x is None:
            raise mink.NoSolutionFound(solver)
        return x
    x, _, exitflag, _ = daqp.solve(
        h_mat, c, g, h, np.full(h.size, _NO_LOWER), np.zeros(h.size, dtype=c_int)
    )
    if exitflag <= 0:
        raise mink.NoSolutionFound(solver)
    return x
