"""The Shadow's distal coupling (J0 follows J1) as the model defines it: fixed tendons."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from semgrasp_env.retarget.errors import RetargetConfigError

from semgrasp_env.shadow.constants import COUPLING_TENDONS

__all__ = ["Coupling", "coupling_from_model"]


class Coupling(NamedTuple):
    """Linear coupling tendons ``L = A_q @ qpos`` with a limited range.

    For the Shadow hand, one row per finger: ``L = 0.00705 J0 - 0.00805 J1`` (metres),
    limited to [-0.001, 0.001], so J0 = 1.142 J1 +- 0.142 rad.
    """

    names: tuple[str, ...]
    """Tendon names."""
    qpos_matrix: NDArray[np.float64]
    """(T, nq): tendon lengths are ``qpos_matrix @ qpos``, metres."""
    dof_matrix: NDArray[np.float64]
    """(T, nv): the lengths' Jacobian (constant)."""
    lower: NDArray[np.float64]
    """(T,) lower end of each tendon's range, metres."""
    upper: NDArray[np.float64]
    """(T,) upper end of each tendon's range, metres."""

    def lengths(self, qpos: ArrayLike) -> NDArray[np.float64]:
        """Tendon lengths (..., T) of configurations (..., nq), metres."""
        return np.asarray(qpos, dtype=float) @ self.qpos_matrix.T

    def violation(self, qpos: ArrayLike) -> NDArray[np.float64]:
        """Distance of each tendon length outside its range (..., T), 0 inside, metres."""
        length = self.lengths(qpos)
        return np.maximum(np.maximum(self.lower - length, length - self.upper), 0.0)


def coupling_from_model(
    model: mujoco.MjModel, tendons: Sequence[str] = COUPLING_TENDONS
) -> Coupling:
    """Read the coupling tendons of a model (fixed tendons over hinge/slide joints).

    Raises:
        RetargetConfigError: If a tendon is missing, not fixed, or not limited.
    """
    t_ids = []
    for name in tendons:
        tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, name)
        if tid < 0:
            raise RetargetConfigError(f"the model has no coupling tendon {name!r}")
        if not model.tendon_limited[tid]:
            raise RetargetConfigError(f"coupling tendon {name!r} has no range")
        t_ids.append(tid)
    qm = np.zeros((len(t_ids), model.nq))
    dm = np.zeros((len(t_ids), model.nv))
    for row, tid in enumerate(t_ids):
        adr, num = model.tendon_adr[tid], model.tendon_num[tid]
        for w in range(adr, adr + num):
            if model.wrap_type[w] != mujoco.mjtWrap.mjWRAP_JOINT:
                raise RetargetConfigError(f"coupling tendon {tendons[row]!r} is not a fixed tendon")
            jnt = model.wrap_objid[w]
            qm[row, model.jnt_qposadr[jnt]] += model.wrap_prm[w]
            dm[row, model.jnt_dofadr[jnt]] += model.wrap_prm[w]
    rng = model.tendon_range[t_ids]
    return Coupling(tuple(tendons), qm, dm, rng[:, 0].copy(), rng[:, 1].copy())
