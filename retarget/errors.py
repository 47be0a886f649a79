"""Errors of the retargeter, rooted in :class:`semgrasp_env.errors.SemGraspError`."""

from __future__ import annotations

from semgrasp_env.errors import SemGraspError

__all__ = ["FitsFileError", "RetargetConfigError", "RetargetInputError"]


class RetargetConfigError(SemGraspError):
    """A :class:`retarget.RetargetConfig` field is out of range or has the wrong shape."""


class RetargetInputError(SemGraspError):
    """The keypoints, grasps or object geometry given to the retargeter are unusable."""


class FitsFileError(SemGraspError):
    """A fitted-Shadow-grasps file is missing, unreadable or malformed."""
