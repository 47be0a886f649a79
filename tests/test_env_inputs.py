"""What users hand the lift environments (issue 19, "Environment inputs" and
``render_mode="human"``): actions, step before reset, reset options, gym.make kwargs, and the
viewer without a display. Each bad input is a typed error that names it, never a raw numpy
error, a silent acceptance or a dead interpreter."""

from __future__ import annotations

import inspect
import math
import os
import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from conftest import REPO

import semgrasp_env  # noqa: F401  (registers the ids)
from semgrasp_env import load_grasps
from semgrasp_env.envs.lift_env import LiftEnv
from semgrasp_env.envs.mano_lift import MANOLiftEnv
from semgrasp_env.envs.physics import PhysicsConfig
from semgrasp_env.envs.shadow_lift import ShadowLiftEnv
from semgrasp_env.envs.validation import _CHECKS, check_action, check_kwargs
from semgrasp_env.errors import ActionError, ConfigError, ResetNeededError, SemGraspError
from semgrasp_env.mano.model import ManoHandConfig

GRASPS = REPO / "tests" / "data" / "can_power.json"
MANO, SHADOW = "SemGrasp/MANOLift-v1", "SemGrasp/ShadowLift-v2"


@pytest.fixture(scope="module", params=[MANO, SHADOW])
def env(request):
    env = gym.make(request.param, grasps=str(GRASPS))
    yield env
    env.close()


# ---------------------------------------------------------------------------- actions
def test_step_takes_lists_and_arrays_of_the_action_shape_alike(env):
    u = env.unwrapped
    n = env.action_space.shape[0]
    values = np.random.default_rng(0).uniform(-1.5, 1.5, n)
    results = []
    for action in (values.tolist(), values):
        env.reset(seed=0)
        obs, *_ = env.step(action)
        results.append((obs, u.data.ctrl.copy()))
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])
    env.reset(seed=0)
    env.step(values.astype(np.float32))  # float32, as the space samples
    env.step(np.zeros(n, dtype=np.int64))  # integers are numbers too
    clipped = []
    for big in (np.full(n, 1e300), np.full(n, 3e38, dtype=np.float32), np.ones(n)):
        env.reset(seed=0)
        env.step(big)  # huge but finite: clipped like any value outside [-1, 1]
        clipped.append(u.data.ctrl.copy())
    np.testing.assert_array_equal(clipped[0], clipped[2])
    np.testing.assert_array_equal(clipped[1], clipped[2])


def test_a_valid_action_array_is_passed_through_without_a_copy():
    a = np.zeros(24, dtype=np.float32)
    assert check_action(a, (24,)) is a
    b = np.zeros(24)
    assert check_action(b, (24,)) is b


@pytest.mark.parametrize(
    "make_action, fragment",
    [
        (lambda n: 0.5, "got a scalar"),
        (lambda n: np.float32(0.5), "got a scalar"),
        (lambda n: np.zeros(()), "got a scalar"),
        (lambda n: np.zeros(n - 1), "got shape \\({n_1},\\)"),
        (lambda n: np.zeros(n + 1), "got shape \\({n1},\\)"),
        (lambda n: np.zeros((1, n)), "got shape \\(1, {n}\\)"),
        (lambda n: [0.0] * (n - 1), "got shape \\({n_1},\\)"),
        (lambda n: [[0.0] * n, [0.0]], "cannot turn into one array"),
        (lambda n: ["0.1"] * n, "must hold numbers"),
        (lambda n: np.zeros(n, dtype=bool), "must hold numbers"),
        (lambda n: None, "must hold numbers"),
        (lambda n: {"a": 1}, "must hold numbers"),
        (lambda n: np.zeros(n, dtype=complex), "must hold numbers"),
    ],
)
def test_wrong_actions_name_the_expected_shape(env, make_action, fragment):
    u = env.unwrapped
    n = env.action_space.shape[0]
    fragment = fragment.format(n=n, n_1=n - 1, n1=n + 1)
    env.reset(seed=0)
    steps, qpos = u._step_count, u.data.qpos.copy()
    with pytest.raises(ActionError, match=fragment) as caught:
        u.step(make_action(n))
    assert f"({n},)" in str(caught.value)  # the expected shape
    assert isinstance(caught.value, gym.error.InvalidAction | ValueError)
    assert u._step_count == steps  # nothing happened
    np.testing.assert_array_equal(u.data.qpos, qpos)
    with pytest.raises(ActionError):  # through gym.make's wrappers too
        env.step(make_action(n))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_and_inf_actions_are_errors(env, bad):
    u = env.unwrapped
    n = env.action_space.shape[0]
    env.reset(seed=0)
    action = np.zeros(n, dtype=np.float32)
    action[3] = bad
    with pytest.raises(ActionError, match=r"NaN or infinite value.*index 3"):
        env.step(action)
    with pytest.raises(ActionError, match="NaN or infinite"):
        env.step([bad] * n)
    assert u._step_count == 0
    obs, reward, *_ = env.step(np.zeros(n))  # the env goes on
    assert np.isfinite(obs).all() and np.isfinite(reward)


def test_step_before_reset_asks_for_reset():
    fresh = gym.make(MANO, grasps=str(GRASPS))
    u = fresh.unwrapped
    with pytest.raises(ResetNeededError, match=r"call reset\(\) first") as caught:
        u.step(np.zeros(u.action_space.shape))
    assert isinstance(caught.value, gym.error.ResetNeeded | SemGraspError)
    with pytest.raises(gym.error.ResetNeeded):  # gym.make's OrderEnforcing says so as well
        fresh.step(np.zeros(u.action_space.shape))
    clone = pickle.loads(pickle.dumps(u))  # a rebuilt env needs its reset too
    with pytest.raises(ResetNeededError):
        clone.step(np.zeros(u.action_space.shape))
    clone.close()
    fresh.reset(seed=0)
    fresh.step(np.zeros(u.action_space.shape))
    fresh.close()


# ---------------------------------------------------------------------------- reset options
@pytest.mark.parametrize("index", [1.5, "3", "0", True, False, None, math.nan, np.float64(0), 0.0])
def test_grasp_index_must_be_an_integer(env, index):
    with pytest.raises(ConfigError, match="must be an integer") as caught:
        env.reset(seed=0, options={"grasp_index": index})
    assert f"grasp_index={index!r}" in str(caught.value)


@pytest.mark.parametrize("index", [-1, 1, 5, np.int64(1)])
def test_grasp_index_must_be_in_range(env, index):
    with pytest.raises(ConfigError, match="out of range: the env has 1 grasps"):
        env.reset(seed=0, options={"grasp_index": index})


@pytest.mark.parametrize("index", [0, np.int64(0), np.int32(0), np.uint8(0)])
def test_integer_grasp_indices_are_taken(env, index):
    _, info = env.reset(seed=0, options={"grasp_index": index})
    assert info["grasp_index"] == 0 and type(info["grasp_index"]) is int


def test_unknown_reset_options_are_errors_that_list_the_known_ones(env):
    with pytest.raises(ConfigError, match=r"unknown reset option.*'grasp_idx'.*'grasp_index'"):
        env.reset(options={"grasp_idx": 0})
    with pytest.raises(ConfigError, match="must be a dict"):
        env.reset(options=[("grasp_index", 0)])
    _, info = env.reset(seed=0, options={})  # empty and None are fine
    assert info["grasp_index"] == 0
    env.reset(seed=0, options=None)


# ---------------------------------------------------------------------------- gym.make kwargs
_NOT_A_NUMBER = [math.nan, math.inf, "a", None, True]
_BAD = {
    "protocol": ["lift", 3, None],
    "object_mass": [0, -1.0, math.nan, math.inf, "0.3", True],
    "friction": [math.nan, -1, -1e-9, math.inf, "a", True],
    "lift_height": [0, -0.1, math.nan, 10, "0.1", None],
    "slide_threshold": [0, 1, math.nan, -0.01, "0.04", None],
    "render_mode": ["video", "Human", "RGB_ARRAY"],
    "width": [-5, 0, 1.5, 10_000, "480", True, None],
    "height": [-5, 0, 120.0, 10_000, None],
    "physics": ["x", {"timestep": 0.002}, 3],
    "grasps": [3, b"can.json", {"object": "can"}],
    **{
        f"{w}_weight": _NOT_A_NUMBER
        for w in ("keypoint", "pose", "contact", "object_velocity", "lift", "slide", "success")
    },
}
_BAD_MANO = {"hand_config": [3, "default", PhysicsConfig()]}
_BAD_SHADOW = {
    "finger_kp": [0, -1, math.nan, "5", True],
    "condim": [2, 5, True, 4.0, "4"],
    "torsional_friction": [-1, math.nan, math.inf, "0.01"],
    "fits": [3, ["fits.jsonl"]],
}
_CASES = (
    [(MANO, k, v) for k, vs in {**_BAD, **_BAD_MANO}.items() for v in vs]
    + [(SHADOW, k, v) for k, vs in _BAD_SHADOW.items() for v in vs]
    + [(SHADOW, "friction", math.nan), (SHADOW, "width", -5)]
)


@pytest.mark.parametrize(("env_id", "name", "value"), _CASES)
def test_bad_kwargs_are_named_with_their_value(env_id, name, value):
    with pytest.raises(ConfigError) as caught:
        gym.make(env_id, **{name: value})
    message = str(caught.value)
    assert f"{name}={value!r} is not allowed: use " in message
    assert isinstance(caught.value, SemGraspError | ValueError)


def test_render_mode_that_is_not_a_string_is_named():
    # gym.make itself fails on it first (gymnasium's registration calls .endswith on it)
    for bad in (3, True):
        with pytest.raises(ConfigError, match=f"render_mode={bad!r} is not allowed"):
            MANOLiftEnv(render_mode=bad)


def test_several_bad_kwargs_are_reported_together():
    with pytest.raises(ConfigError, match=r"friction=nan.*width=-5.*keypoint_weight=nan"):
        gym.make(MANO, friction=math.nan, keypoint_weight=math.nan, width=-5)


def test_good_kwargs_pass_the_checks():
    good = {
        "grasps": [],  # its contents are the loader's business
        "protocol": "dgrasp",
        "object_mass": np.float32(0.2),
        "friction": 0,
        "lift_height": 1,
        "slide_threshold": 0.999,
        "render_mode": "rgb_array",
        "width": np.int64(640),
        "height": 1,
        "physics": PhysicsConfig(),
        "keypoint_weight": -1,
        "success_weight": np.float64(0.0),
        "hand_config": ManoHandConfig(),
        "fits": REPO / "missing.jsonl",  # existence is load_fits' business
        "finger_kp": 1e-3,
        "condim": np.int8(6),
        "torsional_friction": 0.0,
    }
    check_kwargs(good)
    check_kwargs(dict.fromkeys(["object_mass", "friction", "render_mode", "physics"]))
    check_kwargs(dict.fromkeys(["hand_config", "fits", "finger_kp", "condim"]))


def test_every_constructor_argument_has_a_check():
    names = set()
    for cls in (LiftEnv, MANOLiftEnv, ShadowLiftEnv):
        names |= set(inspect.signature(cls.__init__).parameters) - {"self", "kwargs"}
    assert names <= set(_CHECKS), f"no check for {sorted(names - set(_CHECKS))}"


def test_env_from_kwargs_that_passed_still_works():
    grasps = load_grasps(GRASPS)
    env = gym.make(MANO, grasps=grasps, friction=np.float64(1.0), width=np.int64(64), height=48)
    env.reset(seed=0)
    _, reward, *_ = env.step(np.zeros(env.action_space.shape))
    assert np.isfinite(reward)
    assert env.unwrapped.width == 64
    env.close()


# ---------------------------------------------------------------------------- human rendering
_HUMAN = r"""
import os, sys
import mujoco
import gymnasium as gym
import semgrasp_env
from semgrasp_env._headless import launch_viewer
from semgrasp_env.errors import ConfigError, SemGraspError

grasps, check = sys.argv[1], sys.argv[2] == "1"
print("MUJOCO_GL", os.environ.get("MUJOCO_GL"), flush=True)
try:
    gym.make("SemGrasp/MANOLift-v1", grasps=grasps, render_mode="human")
    print("make: no error")
except ConfigError as exc:
    print("make:", exc, flush=True)
model = mujoco.MjModel.from_xml_string("<mujoco/>")
try:
    launch_viewer(model, mujoco.MjData(model))
    print("launch: no error")
except SemGraspError as exc:
    print("launch:", exc, flush=True)
if check:
    from gymnasium.utils.env_checker import check_env
    env = gym.make("SemGrasp/MANOLift-v1", grasps=grasps)
    try:
        check_env(env.unwrapped)  # its default render check makes a "human" env
        print("check_env: no error")
    except SemGraspError as exc:
        print("check_env:", exc, flush=True)
print("alive")
"""


def _run_headless(tmp_path, mujoco_gl: str | None, check: bool, display: str | None = None):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.pop("MUJOCO_GL", None)
    env.pop("PYOPENGL_PLATFORM", None)
    if mujoco_gl is not None:
        env["MUJOCO_GL"] = mujoco_gl
    if display is not None:
        env["DISPLAY"] = display
    proc = subprocess.run(
        [sys.executable, "-c", _HUMAN, str(GRASPS), "1" if check else "0"],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "alive" in proc.stdout and "could not initialize GLFW" not in out, out
    return proc.stdout


@pytest.mark.parametrize("mujoco_gl", [None, "glfw", "egl", "osmesa"])
def test_human_rendering_without_a_display_is_an_error(tmp_path, mujoco_gl):
    out = _run_headless(tmp_path, mujoco_gl, check=mujoco_gl is None)
    assert "make: render_mode='human' needs a display" in out, out
    assert "launch: render_mode='human' needs a display" in out, out
    assert "xvfb-run" in out and "rgb_array" in out
    if mujoco_gl is None:
        assert "check_env: render_mode='human' needs a display" in out, out


def test_human_rendering_with_an_unusable_display_is_an_error(tmp_path):
    """DISPLAY names a display nobody serves: GLFW fails, and that is an error, not exit 1."""
    out = _run_headless(tmp_path, None, check=False, display=":987")
    assert "make: no error" in out, out  # a display is set, so the kwarg is fine
    assert "launch: render_mode='human': GLFW cannot open the display ':987'" in out, out
