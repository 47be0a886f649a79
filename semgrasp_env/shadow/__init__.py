"""The Shadow Dexterous Hand on a 6-DoF floating wrist (model, constants, wrist frames)."""

from semgrasp_env.shadow.constants import (
    ACTUATOR_NAMES,
    COUPLED_JOINTS,
    COUPLING_TENDONS,
    FINGERS,
    JOINT_NAMES,
    KEYPOINT_SITES,
    NQ,
    NU,
    NV,
    PAD_TO_TIP_M,
    PALM_BODY,
    TIP_SITES,
    WRIST_BODY,
    WRIST_JOINT_NAMES,
)
from semgrasp_env.shadow.frames import palm_frame, qpos_in_world, wrist_pose, wrist_qpos
from semgrasp_env.shadow.model import hand_model, hand_spec, model_dir

__all__ = [
    "ACTUATOR_NAMES",
    "COUPLED_JOINTS",
    "COUPLING_TENDONS",
    "FINGERS",
    "JOINT_NAMES",
    "KEYPOINT_SITES",
    "NQ",
    "NU",
    "NV",
    "PAD_TO_TIP_M",
    "PALM_BODY",
    "TIP_SITES",
    "WRIST_BODY",
    "WRIST_JOINT_NAMES",
    "hand_model",
    "hand_spec",
    "model_dir",
    "palm_frame",
    "qpos_in_world",
    "wrist_pose",
    "wrist_qpos",
]
