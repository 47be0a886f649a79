"""Displays and MuJoCo's OpenGL backends: offscreen rendering without a display, and the
interactive viewer (``render_mode="human"``) only where there is one.

MuJoCo chooses its rendering backend from ``MUJOCO_GL`` when it is first imported; without a
display the default (GLFW) cannot render. When ``MUJOCO_GL`` is unset and no X11/Wayland
display exists (Linux), :func:`choose_backend` picks ``osmesa`` if the OSMesa library is
installed (CPU, Debian's ``libosmesa6``) and ``egl`` otherwise (GPU). A value the user set is
never changed.

The viewer needs a display whatever ``MUJOCO_GL`` says, and MuJoCo's own launch ends the
interpreter ("could not initialize GLFW", exit 1) where GLFW cannot start;
:func:`launch_viewer` checks first and raises a :class:`~semgrasp_env.errors.SemGraspError`
instead.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
import warnings

_NO_DISPLAY_FIX = (
    "use render_mode='rgb_array' for offscreen frames (MUJOCO_GL=osmesa or egl) or run under "
    "a display (e.g. xvfb-run)"
)


def has_display() -> bool:
    """Whether a window can be opened: on Linux, DISPLAY or WAYLAND_DISPLAY is set."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def choose_backend() -> None:
    """Set ``MUJOCO_GL`` for headless rendering if it is unset and there is no display."""
    if os.environ.get("MUJOCO_GL") or not sys.platform.startswith("linux"):
        return
    if has_display():
        return
    os.environ["MUJOCO_GL"] = "osmesa" if ctypes.util.find_library("OSMesa") else "egl"


def launch_viewer(model, data):
    """Open MuJoCo's passive viewer on ``model``/``data`` and return its handle.

    Checks for a display and initialises GLFW itself first (where GLFW fails that returns
    False instead of ending the process), so that a missing or unusable display is an error.

    Raises:
        SemGraspError: No display, GLFW cannot start, or the viewer cannot be launched.
    """
    from semgrasp_env.errors import SemGraspError

    if not has_display():
        raise SemGraspError(
            "render_mode='human' needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is "
            f"set: {_NO_DISPLAY_FIX}"
        )
    try:
        import glfw
        from mujoco import viewer
    except Exception as exc:  # glfw missing, or its library not found
        raise SemGraspError(
            f"the MuJoCo viewer cannot be loaded ({exc}); {_NO_DISPLAY_FIX}"
        ) from exc
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            ok, reason = bool(glfw.init()), ""
        except Exception as exc:  # glfw.ERROR_REPORTING = "raise"
            ok, reason = False, str(exc)
    if not ok:
        reason = reason or "; ".join(str(w.message) for w in caught) or "glfw.init() failed"
        where = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        raise SemGraspError(
            f"render_mode='human': GLFW cannot open the display {where!r} ({reason}); "
            f"{_NO_DISPLAY_FIX}"
        )
    try:
        return viewer.launch_passive(model, data)
    except Exception as exc:  # e.g. macOS outside mjpython
        raise SemGraspError(f"the MuJoCo viewer could not start: {exc}") from exc
