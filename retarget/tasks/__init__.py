"""The retargeter's mink tasks (losses), one per module."""

from retarget.tasks.coupling_task import CouplingTask
from retarget.tasks.joint_limit_task import JointLimitTask
from retarget.tasks.keypoint_task import KeypointTask
from retarget.tasks.penetration_task import PenetrationTask, probe_spheres

__all__ = ["CouplingTask", "JointLimitTask", "KeypointTask", "PenetrationTask", "probe_spheres"]
