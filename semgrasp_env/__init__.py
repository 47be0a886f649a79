"""semgrasp-env: does a generated human grasp hold?

Gymnasium lift environments on MuJoCo that put static MANO grasps (e.g. from SemGrasp)
into physics with a MANO-like or Shadow hand, and score them by lift success.
"""

from __future__ import annotations

__version__ = "0.1.0"

from semgrasp_env import envs  # noqa: F401  (registers the Gymnasium ids)
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.grasp_io import (
    GraspLoad,
    RejectedEntry,
    load_grasps,
    load_grasps_partial,
    save_grasps,
)
from semgrasp_env.scoring import score_grasps

__all__ = [
    "GraspLoad",
    "ReferenceGrasp",
    "RejectedEntry",
    "__version__",
    "load_grasps",
    "load_grasps_partial",
    "save_grasps",
    "score_grasps",
]
