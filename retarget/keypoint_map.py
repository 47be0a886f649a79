"""Which Shadow site each MANO keypoint pulls, with which weight, and the tip offsets.

All 21 MANO keypoints (DESIGN.md order) are matched:

========  ===================  ==========================  ===========
keypoint  MANO                 Shadow site (body)          class
========  ===================  ==========================  ===========
0         wrist J0             kp_wrist (palm origin,      wrist
                               the WRJ0 centre)
1,5,9,    thumb CMC, MCPs      kp_thumb1 (thbase), kp_<f>1 knuckle
13,17                          (<f>knuckle origin)
2,6,10,   thumb MCP, PIPs      kp_thumb2 (thhub), kp_<f>2  middle
14,18                          (<f>middle origin)
3,7,11,   thumb IP, DIPs       kp_<f>3 (<f>distal origin)  distal
15,19
4,8,12,   fingertips           <finger>_pad (distal axis   tip
16,20                          under the pad centre)
========  ===================  ==========================  ===========

MANO tips are on the skin at the end of the finger; the Shadow pad sites are inside the
pad. A tip's target is therefore moved back along the MANO distal bone (DIP -> tip) by
``RetargetConfig.tip_inset_m`` of its finger; :func:`keypoints_from_targets` undoes it
exactly (used to turn Shadow poses into MANO-like keypoints for the round trip).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from semgrasp_env.retarget.config import RetargetConfig

from semgrasp_env.mano.constants import KEYPOINT_NAMES, TIP_KEYPOINTS
from semgrasp_env.shadow.constants import KEYPOINT_SITES

__all__ = [
    "KEYPOINT_CLASSES",
    "KEYPOINT_MAP",
    "KeypointPair",
    "keypoint_weights",
    "keypoints_from_targets",
    "targets_from_keypoints",
]


class KeypointPair(NamedTuple):
    """One MANO keypoint and the Shadow site that is pulled onto it."""

    index: int
    """Position in the 21-keypoint order."""
    keypoint: str
    """MANO keypoint name."""
    site: str
    """Shadow site name."""
    kind: str
    """Weight class: wrist, knuckle, middle, distal or tip."""


#: Weight class of each keypoint, in keypoint order.
KEYPOINT_CLASSES = ("wrist",) + ("knuckle", "middle", "distal", "tip") * 5

#: The map itself, in keypoint order.
KEYPOINT_MAP = tuple(
    KeypointPair(i, KEYPOINT_NAMES[i], KEYPOINT_SITES[i], KEYPOINT_CLASSES[i]) for i in range(21)
)

# The DIP (IP for the thumb) keypoint preceding each tip, finger order.
_DISTAL = tuple(t - 1 for t in TIP_KEYPOINTS)


def keypoint_weights(config: RetargetConfig) -> NDArray[np.float64]:
    """Return the per-keypoint weights (21,) of a configuration, per metre."""
    by_class = {
        "wrist": config.wrist_weight,
        "knuckle": config.knuckle_weight,
        "middle": config.middle_weight,
        "distal": config.distal_weight,
        "tip": config.tip_weight,
    }
    return np.array([by_class[k] for k in KEYPOINT_CLASSES])


def _distal_dirs(tips: NDArray, distal: NDArray) -> NDArray:
    d = tips - distal
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    return np.divide(d, n, out=np.zeros_like(d), where=n > 1e-9)


def targets_from_keypoints(keypoints: ArrayLike, config: RetargetConfig) -> NDArray[np.float64]:
    """Return the Shadow site targets (..., 21, 3) for MANO keypoints (..., 21, 3).

    Joint keypoints are targets as they are; each tip moves back along its distal bone
    by its finger's ``tip_inset_m``.
    """
    k = np.asarray(keypoints, dtype=float)
    out = k.copy()
    tips, distal = k[..., TIP_KEYPOINTS, :], k[..., _DISTAL, :]
    inset = np.asarray(config.tip_inset_m)[:, None]
    out[..., TIP_KEYPOINTS, :] = tips - inset * _distal_dirs(tips, distal)
    return out


def keypoints_from_targets(targets: ArrayLike, config: RetargetConfig) -> NDArray[np.float64]:
    """Inverse of :func:`targets_from_keypoints`: MANO-like keypoints from site positions.

    Given Shadow keypoint-site positions (..., 21, 3), returns the keypoints whose
    targets are exactly those positions (tips moved forward along the distal bone).
    """
    t = np.asarray(targets, dtype=float)
    out = t.copy()
    pads, distal = t[..., TIP_KEYPOINTS, :], t[..., _DISTAL, :]
    inset = np.asarray(config.tip_inset_m)[:, None]
    out[..., TIP_KEYPOINTS, :] = pads + inset * _distal_dirs(pads, distal)
    return out
