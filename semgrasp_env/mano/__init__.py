"""The MANO hand: exact forward kinematics and a MANO-like MuJoCo hand."""

from semgrasp_env.mano.constants import (
    FINGERTIP_OFFSET_LOCAL_M,
    JOINT_NAMES,
    JOINT_RANGES,
    KEYPOINT_NAMES,
    KEYPOINT_SITES,
    NQ,
    PARENTS,
    REST_JOINTS,
)
from semgrasp_env.mano.kinematics import joint_frames, keypoints, palm_normal
from semgrasp_env.mano.model import ManoHandConfig, hand_model, hand_spec
from semgrasp_env.mano.pose import ManoRangeWarning, QposFit, from_qpos, qpos

__all__ = [
    "FINGERTIP_OFFSET_LOCAL_M",
    "JOINT_NAMES",
    "JOINT_RANGES",
    "KEYPOINT_NAMES",
    "KEYPOINT_SITES",
    "NQ",
    "PARENTS",
    "REST_JOINTS",
    "ManoHandConfig",
    "ManoRangeWarning",
    "QposFit",
    "from_qpos",
    "hand_model",
    "hand_spec",
    "joint_frames",
    "keypoints",
    "palm_normal",
    "qpos",
]
