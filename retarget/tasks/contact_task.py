"""Contact task: the links that stand for touching MANO parts end on the object's surface."""

from __future__ import annotations

from collections.abc import Sequence

import mink
import numpy as np
from numpy.typing import ArrayLike, NDArray
from semgrasp_env.retarget.errors import RetargetConfigError, RetargetInputError
from semgrasp_env.retarget.tasks.penetration_task import PenetrationTask

__all__ = ["ContactTask"]


class ContactTask(mink.Task):
    """Bring each active contact part's closest probe sphere to a set signed distance.

    One row per part (a group of hand bodies, e.g. one phalanx): its error is
    ``min_i (sdf(p_i) - r_i) - target`` over the part's probe spheres (the gap of the
    part's surface to the object minus the wanted gap; ``target < 0`` presses in), with
    Jacobian ``n^T J_p`` of that closest probe. Inactive parts give zero rows. The probes,
    the object and the distance cache are the :class:`PenetrationTask`'s.

    Attributes:
        parts: Probe indices of each part (into the penetration task's probes).
        active: Which parts are driven to the surface (bool per part).
        target_m: The wanted signed distance of an active part's surface, metres.
    """

    def __init__(
        self,
        probes: PenetrationTask,
        part_bodies: Sequence[Sequence[int]],
        weight: float,
        target_m: float,
    ) -> None:
        """Create the task.

        Args:
            probes: The penetration task whose probe spheres and object are used.
            part_bodies: Per part, the MuJoCo body ids that make it.
            weight: Cost per metre of gap error, >= 0.
            target_m: Signed distance an active part's surface is driven to (m).

        Raises:
            RetargetConfigError: If a part has no probe sphere or the weight is negative.
        """
        if not weight >= 0:
            raise RetargetConfigError(f"ContactTask weight must be >= 0, got {weight!r}")
        self.probes = probes
        self.parts = []
        for i, bodies in enumerate(part_bodies):
            idx = np.flatnonzero(np.isin(probes.probe_bodies, list(bodies)))
            if idx.size == 0:
                raise RetargetConfigError(f"contact part {i} (bodies {list(bodies)}) has no probe")
            self.parts.append(idx)
        self.k = len(self.parts)
        # Every part's probes in one padded table (a row repeats its last probe), so the
        # closest probe of every part is one argmin (the first one on a tie, as per part).
        width = max(idx.size for idx in self.parts)
        self._table = np.array(
            [np.pad(idx, (0, width - idx.size), mode="edge") for idx in self.parts]
        )
        self._rows = np.arange(self.k)
        self._memo: tuple[tuple, NDArray[np.int_]] | None = None  # (distances, closest)
        super().__init__(cost=np.full(self.k, float(weight)), gain=1.0)
        self.target_m = float(target_m)
        self.active = np.zeros(self.k, dtype=bool)
        self._jac = np.zeros((self.k, probes.nv))

    def set_active(self, active: ArrayLike) -> None:
        """Set which parts are driven to the surface, (parts,) bool."""
        a = np.asarray(active, dtype=bool)
        if a.shape != (self.k,):
            raise RetargetInputError(f"active must have shape ({self.k},), got {a.shape}")
        self.active = a.copy()

    def part_gaps(self, configuration: mink.Configuration) -> NDArray[np.float64]:
        """Signed distance of each part's surface to the object (parts,), metres."""
        _, gap, _ = self.probes.surface_distances(configuration)
        return gap[self._table].min(axis=1)

    def _closest(self, configuration: mink.Configuration):
        distances = self.probes.surface_distances(configuration)  # one tuple per configuration
        if self._memo is None or self._memo[0] is not distances:
            gap = distances[1]
            self._memo = (distances, self._table[self._rows, np.argmin(gap[self._table], axis=1)])
        return (self._memo[1], *distances)

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Gap minus target per active part, 0 for the others (parts,), metres."""
        if self.probes.sdf is None or not self.active.any():
            return np.zeros(self.k)
        closest, _, gap, _ = self._closest(configuration)
        return np.where(self.active, gap[closest] - self.target_m, 0.0)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """``n^T J_p`` of each active part's closest probe (parts, nv)."""
        self._jac[:] = 0.0
        if self.probes.sdf is None or not self.active.any():
            return self._jac
        closest, pos, _, normal = self._closest(configuration)
        rows = np.flatnonzero(self.active)
        self._jac[rows] = self.probes.probe_jacobians(configuration, closest[rows], pos, normal)
        return self._jac
