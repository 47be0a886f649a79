"""Pick MuJoCo's offscreen OpenGL backend on machines without a display.

MuJoCo chooses its rendering backend from ``MUJOCO_GL`` when it is first imported; without a
display the default (GLFW) cannot render. When ``MUJOCO_GL`` is unset and no X11/Wayland
display exists (Linux), this picks ``osmesa`` if the OSMesa library is installed (CPU,
Debian's ``libosmesa6``) and ``egl`` otherwise (GPU). A value the user set is never changed.
"""

from __future__ import annotations

import ctypes.util
import os
import sys


def choose_backend() -> None:
    """Set ``MUJOCO_GL`` for headless rendering if it is unset and there is no display."""
    if os.environ.get("MUJOCO_GL") or not sys.platform.startswith("linux"):
        return
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    os.environ["MUJOCO_GL"] = "osmesa" if ctypes.util.find_library("OSMesa") else "egl"
