"""The weighted error of mink's task residual, shared by the tasks that form their own."""

from __future__ import annotations

import mink
import numpy as np
from numpy.typing import NDArray

__all__ = ["weighted_error"]


def weighted_error(
    task: mink.Task, error: NDArray[np.float64], cost: NDArray[np.float64] | None = None
) -> tuple[NDArray[np.float64], float]:
    """``(-cost gain e, lm_damping |cost gain e|^2)``: the error and the Levenberg-Marquardt
    term of mink's weighted residual, with the same arithmetic.

    Args:
        task: The task (its ``gain``, ``lm_damping`` and, by default, ``cost``).
        error: The task error of the rows the residual keeps.
        cost: The cost of those rows (default: ``task.cost``).
    """
    weighted = (task.cost if cost is None else cost) * (-task.gain * error)
    mu = task.lm_damping * float(weighted @ weighted) if task.lm_damping else 0.0
    return weighted, mu
