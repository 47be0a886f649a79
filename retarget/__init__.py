"""Keypoint fitting of MANO grasps to the Shadow hand, on mink.

Quick use::

    from semgrasp_env import retarget
    fits = retarget.to_shadow(keypoints)          # (N, 21, 3) object-frame MANO keypoints
    fits = retarget.to_shadow(grasps)             # or ReferenceGrasps (anything with keypoints())
    fits = retarget.to_shadow(grasps, object=hulls)  # + the contact stage on the object
    frames = retarget.to_shadow_sequence(motion)  # (T, 21, 3): warm-started, smoothed
    retarget.save_fits("fits.npz", fits); fits = retarget.load_fits("fits.npz")

Configure with :class:`RetargetConfig` (validated, immutable; ``config.build()`` gives a
reusable :class:`Retargeter`). Each :class:`ShadowFit` holds the Shadow ``qpos`` (wrist
pose in the object frame), per-keypoint residuals, the largest joint-limit and coupling
violations, the iterations and an ``unreachable`` flag.
"""

from semgrasp_env.retarget.api import retargeter, to_shadow, to_shadow_sequence
from semgrasp_env.retarget.config import TIP_INSET_V1_M, RetargetConfig
from semgrasp_env.retarget.contact_map import CONTACT_PARTS, ContactPart, mano_contacts
from semgrasp_env.retarget.coupling import Coupling, coupling_from_model
from semgrasp_env.retarget.coupling_limit import CouplingLimit
from semgrasp_env.retarget.errors import FitsFileError, RetargetConfigError, RetargetInputError
from semgrasp_env.retarget.fit import ShadowFit
from semgrasp_env.retarget.fits_io import load_fits, save_fits
from semgrasp_env.retarget.geometry import HullSDF, SignedDistance, as_signed_distance
from semgrasp_env.retarget.joint_range_limit import JointRangeLimit
from semgrasp_env.retarget.keypoint_map import (
    KEYPOINT_MAP,
    keypoints_from_targets,
    targets_from_keypoints,
)
from semgrasp_env.retarget.solver import Retargeter

__all__ = [
    "CONTACT_PARTS",
    "KEYPOINT_MAP",
    "TIP_INSET_V1_M",
    "ContactPart",
    "Coupling",
    "CouplingLimit",
    "FitsFileError",
    "HullSDF",
    "JointRangeLimit",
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
    "mano_contacts",
    "retargeter",
    "save_fits",
    "targets_from_keypoints",
    "to_shadow",
    "to_shadow_sequence",
]
