"""The result of fitting one grasp: :class:`ShadowFit`."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from semgrasp_env.mano.constants import TIP_KEYPOINTS

__all__ = ["ShadowFit"]


class ShadowFit(NamedTuple):
    """One MANO grasp retargeted to the Shadow hand.

    ``qpos`` is for :func:`semgrasp_env.shadow.hand_model` with the wrist pose in the
    grasp's object frame (see :func:`semgrasp_env.shadow.qpos_in_world` to move it).
    """

    qpos: NDArray[np.float64]
    """(28,) Shadow configuration (layout in :mod:`semgrasp_env.shadow.constants`)."""
    residuals: NDArray[np.float64]
    """(21,) distance of each keypoint site from its target, keypoint order, metres."""
    max_limit_violation: float
    """Largest distance of a joint outside its range, radians (0 when all inside)."""
    coupling_violation: float
    """Largest distance of a coupling tendon outside its range, metres (0 when kept)."""
    iterations: int
    """mink iterations used."""
    unreachable: bool
    """True when a fingertip residual exceeds ``RetargetConfig.unreachable_tip_m`` (or
    the QP failed): the targets could not all be reached; the fit is the best found."""
    penetration: float = 0.0
    """Deepest penetration of a hand probe sphere into the object, metres (0 without
    an object)."""
    id: str | None = None
    """The grasp's id when known."""
    object: str | None = None
    """The grasp's object when known."""
    keypoints: NDArray[np.float64] | None = None
    """(21, 3) the MANO keypoints that were fitted (object frame, metres)."""
    contacts: NDArray[np.bool_] | None = None
    """(16,) which MANO parts touch the object (:data:`retarget.contact_map.CONTACT_PARTS`
    order; None without an object)."""
    contact_gaps: NDArray[np.float64] | None = None
    """(16,) signed distance of each contact part's Shadow links to the object at the fit,
    metres, negative inside (None without an object)."""

    @property
    def tip_residuals(self) -> NDArray[np.float64]:
        """(5,) fingertip residuals (thumb, index, middle, ring, pinky), metres."""
        return self.residuals[list(TIP_KEYPOINTS)]
