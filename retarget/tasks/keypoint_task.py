"""Position task pulling many sites onto target points at once."""

from __future__ import annotations

from collections.abc import Sequence

import mink
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from semgrasp_env.retarget.errors import RetargetConfigError, RetargetInputError

__all__ = ["KeypointTask"]


class KeypointTask(mink.Task):
    """Pull K sites onto K target points (world frame), each with its own weight.

    Equivalent to K position-only :class:`mink.FrameTask` s stacked, but with the plain
    position error ``e = p_site(q) - target`` in world coordinates (3 rows per site) and
    the site Jacobians filled straight from ``mj_jacSite``: no SE(3) logarithm, one task
    instead of K (the retargeter's iteration cost is dominated by task assembly).

    Attributes:
        site_ids: MuJoCo ids of the sites, shape (K,).
        targets: Target positions (K, 3), metres, or None until set.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        sites: Sequence[str],
        weights: ArrayLike,
        lm_damping: float = 0.0,
    ) -> None:
        """Create the task.

        Args:
            model: The robot model.
            sites: Site names, one per target.
            weights: Per-site weight (K,) or one weight for all, per metre, >= 0.
            lm_damping: mink's Levenberg-Marquardt damping of this task.

        Raises:
            RetargetConfigError: If a site is unknown or a weight is negative.
        """
        ids = []
        for name in sites:
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
            if sid < 0:
                raise RetargetConfigError(f"KeypointTask: the model has no site {name!r}")
            ids.append(sid)
        w = np.broadcast_to(np.asarray(weights, dtype=float), (len(ids),))
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise RetargetConfigError(f"KeypointTask weights must be finite and >= 0, got {w}")
        super().__init__(cost=np.repeat(w, 3), gain=1.0, lm_damping=lm_damping)
        self.k = 3 * len(ids)
        self.site_ids = np.asarray(ids, dtype=int)
        self.targets: NDArray[np.float64] | None = None
        self._model = model
        self._jac = np.zeros((self.k, model.nv))

    def set_targets(self, targets: ArrayLike) -> None:
        """Set the target positions (K, 3), metres."""
        t = np.asarray(targets, dtype=float)
        if t.shape != (len(self.site_ids), 3) or not np.all(np.isfinite(t)):
            raise RetargetInputError(
                f"KeypointTask targets must be finite with shape ({len(self.site_ids)}, 3), "
                f"got {t.shape}"
            )
        self.targets = t.copy()

    def site_positions(self, configuration: mink.Configuration) -> NDArray[np.float64]:
        """Return the current site positions (K, 3), metres."""
        return configuration.data.site_xpos[self.site_ids]

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Stacked ``p_site - target`` (3K,), metres."""
        if self.targets is None:
            raise mink.TargetNotSet(self.__class__.__name__)
        return (self.site_positions(configuration) - self.targets).reshape(-1)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """Stacked translational site Jacobians (3K, nv)."""
        if self.targets is None:
            raise mink.TargetNotSet(self.__class__.__name__)
        data = configuration.data
        jac = self._jac
        for i, sid in enumerate(self.site_ids):
            mujoco.mj_jacSite(self._model, data, jac[3 * i : 3 * i + 3], None, int(sid))
        return jac
