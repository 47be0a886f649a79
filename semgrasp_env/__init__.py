"""semgrasp-env: does a generated human grasp hold?

Gymnasium lift environments on MuJoCo that put static MANO grasps (e.g. from SemGrasp)
into physics with a MANO-like or Shadow hand, and score them by lift success.
"""

from __future__ import annotations

__version__ = "0.3.3"

from semgrasp_env._headless import choose_backend

choose_backend()  # before anything imports mujoco

from semgrasp_env import envs  # noqa: E402, F401  (registers the Gymnasium ids)
from semgrasp_env.grasp import ReferenceGrasp  # noqa: E402
from semgrasp_env.grasp_io import (  # noqa: E402
    GraspLoad,
    RejectedEntry,
    load_grasps,
    load_grasps_partial,
    save_grasps,
)


def score_grasps(*args, **kwargs):
    """Score a grasp file by lift success: see :func:`semgrasp_env.scoring.score_grasps`.

    (Imported on first use, so ``import semgrasp_env`` stays light.)
    """
    from semgrasp_env.scoring import score_grasps as _score

    return _score(*args, **kwargs)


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
