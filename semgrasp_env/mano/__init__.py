"""The MANO hand: exact forward kinematics and a MANO-like MuJoCo hand."""

from semgrasp_env.mano.constants import (
    FINGERTIP_OFFSET_M,
    JOINT_NAMES,
    JOINT_RANGES,
    KEYPOINT_NAMES,
    KEYPOINT_SITES,
    NQ,
    PARENTS,
    REST_JOINTS,
)
from semgrasp_env.mano.kinematics import joint_frames, keypoints, palm_normal

__all__ = [
    "FINGERTIP_OFFSET_M",
    "JOINT_NAMES",
    "JOINT_RANGES",
    "KEYPOINT_NAMES",
    "KEYPOINT_SITES",
    "NQ",
    "PARENTS",
    "REST_JOINTS",
    "joint_frames",
    "keypoints",
    "palm_normal",
]
