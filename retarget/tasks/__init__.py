"""The retargeter's mink tasks (losses), one per module."""

from semgrasp_env.retarget.tasks.contact_task import ContactTask
from semgrasp_env.retarget.tasks.coupling_task import CouplingTask
from semgrasp_env.retarget.tasks.joint_limit_task import JointLimitTask
from semgrasp_env.retarget.tasks.keypoint_task import KeypointTask
from semgrasp_env.retarget.tasks.penetration_task import PenetrationTask, probe_spheres
from semgrasp_env.retarget.tasks.posture_task import PostureTask

__all__ = [
    "ContactTask",
    "CouplingTask",
    "JointLimitTask",
    "KeypointTask",
    "PenetrationTask",
    "PostureTask",
    "probe_spheres",
]
