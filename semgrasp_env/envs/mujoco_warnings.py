"""Route MuJoCo's warnings to Python logging instead of ``MUJOCO_LOG.TXT``.

By default MuJoCo prints warnings (e.g. "Nan, Inf or huge value in QACC") and appends them
to ``MUJOCO_LOG.TXT`` in the working directory. The lift environments detect instability
from ``MjData.warning`` counters and end the episode as "unstable", so the message itself
only needs to reach the ``semgrasp_env.mujoco`` logger. The handler is installed once, and
only when no other handler was set (``mujoco.set_mju_user_warning``), so a user's own
handler wins.
"""

from __future__ import annotations

import logging

import mujoco

__all__ = ["install_warning_handler"]

logger = logging.getLogger("semgrasp_env.mujoco")


def _handler(message: str) -> None:
    logger.warning("MuJoCo: %s", message)


def install_warning_handler() -> None:
    """Send MuJoCo warnings to the ``semgrasp_env.mujoco`` logger (if none is installed)."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_handler)
