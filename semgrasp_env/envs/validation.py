"""Checks of what users hand the lift environments: constructor arguments, reset options and
actions. Small pure functions; each raises a typed error of :mod:`semgrasp_env.errors` whose
message names the argument, the bad value and what is allowed.

- :func:`check_kwargs`: every ``gym.make`` keyword argument (once, in the constructor).
- :func:`check_reset_options`: ``reset(options=...)``; the only key is ``grasp_index``.
- :func:`check_action`: every ``step``. An action is an array of exactly the action space's
  shape (one float per actuator; a list or an array of float32, float64 or integers; no
  scalars, no batches). Values outside [-1, 1] are clipped by the environment, but NaN and
  +-inf raise :class:`~semgrasp_env.errors.ActionError` (a NaN has no clipped value, and an
  infinite action is almost always a diverged policy). Its cost on a valid ndarray is a type,
  shape and dtype test and one ``np.isfinite(...).all()``: no per-element Python, no copy.
- :func:`reset_needed`: the error for ``step`` before ``reset`` (also Gymnasium's
  ``ResetNeeded``).
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Callable, Mapping
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semgrasp_env._headless import has_display
from semgrasp_env.envs.grasp_close import CloseConfig
from semgrasp_env.envs.physics import PhysicsConfig
from semgrasp_env.envs.protocol import PROTOCOLS
from semgrasp_env.envs.randomization import DomainRandomization
from semgrasp_env.errors import ActionError, ConfigError, ResetNeededError
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.mano.model import ManoHandConfig

__all__ = [
    "RENDER_MODES",
    "RESET_OPTIONS",
    "check_action",
    "check_kwargs",
    "check_reset_options",
    "reset_needed",
]

#: The render modes of the lift environments.
RENDER_MODES = (None, "human", "rgb_array")
#: The keys ``reset(options=...)`` understands.
RESET_OPTIONS = ("grasp_index",)

_NUMERIC_KINDS = "fiu"  # float, signed and unsigned integer arrays


# ---------------------------------------------------------------------------- kwargs
def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def _real(low: float, high: float = math.inf, *, low_open: bool = True, high_open: bool = False):
    """A check that passes finite real numbers (not bools) in the given interval."""

    def check(value: Any) -> bool:
        if not _is_real(value) or not math.isfinite(value):
            return False
        above = value > low if low_open else value >= low
        below = value < high if high_open else value <= high
        return above and below

    return check


def _optional(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda value: value is None or check(value)


def _finite(value: Any) -> bool:
    return _is_real(value) and math.isfinite(value)


@cache
def _framebuffer() -> tuple[int, int]:
    """MuJoCo's default offscreen framebuffer (width, height): the largest rgb_array frame."""
    import mujoco

    g = mujoco.MjSpec().visual.global_
    return int(g.offwidth), int(g.offheight)


def _pixels(axis: int) -> Callable[[Any], bool]:
    return lambda value: _is_int(value) and 1 <= value <= _framebuffer()[axis]


def _grasps(value: Any) -> bool:
    if value is None or isinstance(value, (str, os.PathLike)):
        return True
    if isinstance(value, (ReferenceGrasp, bytes, Mapping)):
        return False
    return hasattr(value, "__iter__")


def _render_mode(value: Any) -> bool:
    return value is None or (isinstance(value, str) and value in RENDER_MODES)


_WEIGHT = (_finite, "a finite number")
_BOOL = (lambda v: isinstance(v, (bool, np.bool_)), "True or False")

#: Argument name -> (check, what is allowed). Every constructor argument of the lift
#: environments has an entry (a test holds this).
_CHECKS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "grasps": (
        _grasps,
        "a grasp file path, a list of ReferenceGrasp objects (a single grasp: [grasp]), "
        "or None for the bundled set",
    ),
    "protocol": (lambda v: isinstance(v, str) and v in PROTOCOLS, f"one of {PROTOCOLS}"),
    "object_mass": (
        _optional(_real(0.0)),
        "a finite mass > 0 kg, or None to keep each object's own",
    ),
    "friction": (
        _optional(_real(0.0, low_open=False)),
        "a finite sliding friction coefficient >= 0, or None to keep each object's own",
    ),
    "lift_height": (_real(0.0, 1.0), "a height in (0, 1] m (metres, not centimetres)"),
    "slide_threshold": (_real(0.0, 1.0, high_open=True), "a distance in (0, 1) m"),
    "render_mode": (_render_mode, "None, 'human' or 'rgb_array'"),
    "width": (_pixels(0), "an integer number of pixels in [1, {w}] (MuJoCo's framebuffer)"),
    "height": (_pixels(1), "an integer number of pixels in [1, {h}] (MuJoCo's framebuffer)"),
    "physics": (
        lambda v: v is None or isinstance(v, PhysicsConfig),
        "a semgrasp_env.envs.physics.PhysicsConfig(...), or None for the measured defaults",
    ),
    "grasp_close": (
        lambda v: v is None or isinstance(v, CloseConfig),
        "a semgrasp_env.envs.grasp_close.CloseConfig(...), or None for the measured defaults",
    ),
    "randomization": (
        lambda v: v is None or isinstance(v, DomainRandomization),
        "a semgrasp_env.envs.randomization.DomainRandomization(...), or None for none",
    ),
    "keypoint_weight": _WEIGHT,
    "pose_weight": _WEIGHT,
    "contact_weight": _WEIGHT,
    "object_velocity_weight": _WEIGHT,
    "lift_weight": _WEIGHT,
    "slide_weight": _WEIGHT,
    "success_weight": _WEIGHT,
    "impulse_weight": _WEIGHT,
    "include_contact_forces_in_observation": _BOOL,
    "include_previous_action_in_observation": _BOOL,
    # MANOLift-v1
    "hand_config": (
        lambda v: v is None or isinstance(v, ManoHandConfig),
        "a semgrasp_env.mano.model.ManoHandConfig(...), or None for the measured defaults",
    ),
    # ShadowLift-v2
    "fits": (
        lambda v: v is None or isinstance(v, (str, os.PathLike)),
        "the path of a fits file written by `semgrasp-env retarget`, or None",
    ),
    "finger_kp": (_optional(_real(0.0)), "a finite gain > 0 N m/rad, or None to keep the model's"),
    "condim": (
        lambda v: v is None or (_is_int(v) and v in (1, 3, 4, 6)),
        "1, 3, 4 or 6, or None to keep the model's",
    ),
    "fit_with_object": _BOOL,
    "retarget_kwargs": (
        lambda v: v is None or (isinstance(v, Mapping) and all(isinstance(k, str) for k in v)),
        "a dict of retarget.RetargetConfig fields, or None for the defaults",
    ),
    "torsional_friction": (
        _optional(_real(0.0, low_open=False)),
        "a finite torsional friction >= 0 m, or None to keep the model's",
    ),
}

#: Local names of a constructor that are not arguments to check.
_NOT_ARGUMENTS = frozenset({"self", "__class__", "kwargs"})


def check_kwargs(arguments: Mapping[str, Any]) -> None:
    """Check a lift environment's constructor arguments (pass ``locals()`` first thing).

    Args:
        arguments: Argument name -> value; ``self``, ``__class__`` and ``kwargs`` are skipped
            (a subclass checks its own arguments, the base class the rest).

    Raises:
        ConfigError: One line per bad argument: its name, the value and what is allowed.
            ``render_mode="human"`` also needs a display (``DISPLAY``/``WAYLAND_DISPLAY``).
    """
    problems = []
    for name, value in arguments.items():
        if name in _NOT_ARGUMENTS or name not in _CHECKS:
            continue
        check, allowed = _CHECKS[name]
        if not check(value):
            width, height = _framebuffer() if name in ("width", "height") else (0, 0)
            allowed = allowed.format(w=width, h=height)
            problems.append(f"{name}={value!r} is not allowed: use {allowed}")
        elif name == "render_mode" and value == "human" and not has_display():
            problems.append(
                "render_mode='human' needs a display, and neither DISPLAY nor WAYLAND_DISPLAY "
                "is set: use render_mode='rgb_array' for offscreen frames (MUJOCO_GL=osmesa or "
                "egl) or run under a display (e.g. xvfb-run)"
            )
    if problems:
        raise ConfigError("; ".join(problems))


# ---------------------------------------------------------------------------- reset
def check_reset_options(options: Any, n_grasps: int) -> dict[str, Any]:
    """Check ``reset(options=...)`` and return the options as a dict (``{}`` for None).

    Args:
        options: None or a mapping with the keys of :data:`RESET_OPTIONS`: ``grasp_index``,
            a Python or numpy integer (not a bool) in [0, n_grasps). Without it the env's
            RNG draws a grasp.
        n_grasps: How many grasps the environment has.

    Raises:
        ConfigError: Not a mapping, an unknown key (the message lists the known ones), or a
            grasp_index that is not an integer or out of range.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ConfigError(
            f"reset options must be a dict (or None), got {type(options).__name__}: {options!r}"
        )
    unknown = [k for k in options if k not in RESET_OPTIONS]
    if unknown:
        raise ConfigError(
            f"unknown reset option(s) {', '.join(map(repr, unknown))}; the known options are "
            f"{', '.join(map(repr, RESET_OPTIONS))}"
        )
    options = dict(options)
    if "grasp_index" in options:
        index = options["grasp_index"]
        if not _is_int(index):
            raise ConfigError(
                f"reset option grasp_index={index!r} must be an integer in [0, {n_grasps - 1}] "
                "(omit it to let the env's RNG draw a grasp)"
            )
        if not 0 <= index < n_grasps:
            raise ConfigError(
                f"grasp_index {index} out of range: the env has {n_grasps} grasps "
                f"(0 to {n_grasps - 1})"
            )
        options["grasp_index"] = int(index)
    return options


# ---------------------------------------------------------------------------- step
def check_action(action: Any, shape: tuple[int, ...]) -> NDArray:
    """Return ``action`` as an ndarray of ``shape`` with finite numbers, or raise.

    Args:
        action: One value per actuator: an ndarray (float32, float64 or integer) or a list
            of numbers. Values outside [-1, 1] are fine (the environment clips them).
        shape: The action space's shape, ``(nu,)``.

    Raises:
        ActionError: Wrong shape (a scalar, a batch, the other hand's size), not numbers,
            or NaN/inf values; the message names the expected shape.
    """
    if type(action) is not np.ndarray or action.dtype.kind not in _NUMERIC_KINDS:
        action = _as_array(action, shape)
    if action.shape != shape:
        got = "a scalar" if action.ndim == 0 else f"shape {action.shape}"
        raise ActionError(
            f"action must have shape {shape} (one value per actuator, float32 or float64), "
            f"got {got}"
        )
    if not np.isfinite(action).all():  # one vectorised test (~2 us); never warns
        bad = np.flatnonzero(~np.isfinite(action))
        raise ActionError(
            f"action has {len(bad)} NaN or infinite value(s) (first at index {bad[0]}: "
            f"{action[bad[0]]}); actions must be finite (values outside [-1, 1] are clipped)"
        )
    return action


def _as_array(action: Any, shape: tuple[int, ...]) -> NDArray:
    try:
        array = np.asarray(action)
    except (TypeError, ValueError) as exc:  # ragged lists, unconvertible objects
        raise ActionError(
            f"action must be an array of shape {shape} (one number per actuator), got "
            f"{type(action).__name__} that numpy cannot turn into one array ({exc})"
        ) from None
    if array.dtype.kind not in _NUMERIC_KINDS:
        raise ActionError(
            f"action must hold numbers (float32 or float64), shape {shape}; got "
            f"{type(action).__name__} of dtype {array.dtype}"
        )
    return array


def reset_needed(env: object) -> ResetNeededError:
    """The error for ``step`` called before ``reset`` (raise it)."""
    return ResetNeededError(
        f"{type(env).__name__}.step() called before reset(): call reset() first"
    )
