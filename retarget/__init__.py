"""Keypoint fitting of MANO grasps to the Shadow hand, on mink.

Quick use::

    import retarget
    fits = retarget.to_shadow(keypoints)          # (N, 21, 3) object-frame MANO keypoints
    fits = retarget.to_shadow(grasps)             # or ReferenceGrasps (anything with keypoints())
    retarget.save_fits("fits.npz", fits); fits = retarget.load_fits("fits.npz")

Configure with :class:`RetargetConfig` (validated, immutable; ``config.build()`` gives a
reusable :class:`Retargeter`). Each :class:`ShadowFit` holds the Shadow ``qpos`` (wrist
pose in the object frame), per-keypoint residuals, the largest joint-limit and coupling
violations, the iterations and an ``unreachable`` flag.
"""

from retarget.api import retargeter, to_shadow
from retarget.config import RetargetConfig
from retarget.coupling import Coupling, coupling_from_model
from retarget.coupling_limit import CouplingLimit
from retarget.errors import FitsFileError, RetargetConfigError, RetargetInputError
from retarget.fit import ShadowFit
from retarget.fits_io import load_fits, save_fits
from retarget.geometry import HullSDF, SignedDistance, as_signed_distance
from retarget.keypoint_map import KEYPOINT_MAP, keypoints_from_targets, targets_from_keypoints
from retarget.solver import Retargeter

__all__ = [
    "KEYPOINT_MAP",
    "Coupling",
    "CouplingLimit",
    "FitsFileError",
    "HullSDF",
    "RetargetConfig",
    "RetargetConfigError",
    "RetargetInputError",
    "Retargeter",
    "ShadowFit",
    "SignedDistance",
    "as_signed_distance",
    "coupling_from_model",
    "keypoints_from_targets",
    "load_fits",
    "retargeter",
    "save_fits",
    "targets_from_keypoints",
    "to_shadow",
]
