"""Keypoint fitting of MANO grasps to the Shadow hand, on mink."""

from retarget.config import RetargetConfig
from retarget.fit import ShadowFit
from retarget.solver import Retargeter

__all__ = ["RetargetConfig", "Retargeter", "ShadowFit"]
