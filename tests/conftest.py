"""Test-wide setup: caches and user data in a temporary folder, MuJoCo logs out of the repo,
Ctrl-C as under a terminal, and the ``needs_gl`` marker for tests that render.

Rendering: the tests use the OpenGL backend the package itself picks
(``semgrasp_env._headless``: ``MUJOCO_GL`` if set, else ``osmesa`` where Debian's
``libosmesa6`` is installed and ``egl`` otherwise, on a machine without a display). A test
marked ``@pytest.mark.needs_gl`` first checks, once per session and in a subprocess, that
this backend can render; if it cannot, the test is skipped with the reason (and the
backends that would work, if any).
"""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import semgrasp_env  # noqa: F401  (first: it picks MUJOCO_GL before anything imports mujoco)

REPO = Path(__file__).resolve().parents[1]

# Draw one frame offscreen; print nothing on success, the error otherwise.
_PROBE = """
import mujoco
model = mujoco.MjModel.from_xml_string(
    '<mujoco><worldbody><light pos="0 0 1"/><geom size=".1"/></worldbody></mujoco>')
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
renderer = mujoco.Renderer(model, 16, 16)
renderer.update_scene(data)
frame = renderer.render()
renderer.close()
assert frame.std() > 0, 'the frame is blank'
"""


def pytest_configure(config):
    # A job that a non-interactive shell starts in the background (`make test &`, a CI
    # script's `( ... & )`) starts with SIGINT ignored, and every process it starts inherits
    # that: the command-line runs of the Ctrl-C tests would ignore the SIGINT they are sent
    # and finish (exit 0, not 130). Python's own handler here resets to the default in the
    # processes the tests start, as under a terminal.
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    config.addinivalue_line(
        "markers",
        "needs_gl: renders offscreen with OpenGL; skipped with the reason where no backend works",
    )


def _probe(backend: str | None) -> str | None:
    """None if MuJoCo renders with ``backend`` (None: as the environment says), else why not."""
    env = dict(os.environ)
    if backend is not None:
        env["MUJOCO_GL"] = backend
        env.pop("PYOPENGL_PLATFORM", None)  # mujoco sets it to match MUJOCO_GL
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
    except subprocess.TimeoutExpired:
        return "rendering one frame took over 120 s"
    if proc.returncode == 0:
        return None
    lines = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit code {proc.returncode}"


@functools.cache
def gl_unavailable() -> str | None:
    """None if offscreen rendering works in this test session, else a skip reason."""
    backend = os.environ.get("MUJOCO_GL") or "glfw (MuJoCo's default)"
    error = _probe(None)
    if error is None:
        return None
    others = [b for b in ("osmesa", "egl") if b != os.environ.get("MUJOCO_GL")]
    working = [b for b in others if _probe(b) is None]
    hint = (
        f"; MUJOCO_GL={working[0]} works here: rerun with it"
        if working
        else "; no backend works here: install Debian's libosmesa6 (CPU) or use a GPU with EGL"
    )
    return f"no OpenGL rendering with MUJOCO_GL={backend}: {error}{hint}"


def pytest_runtest_setup(item):
    if item.get_closest_marker("needs_gl") is not None:
        reason = gl_unavailable()
        if reason:
            pytest.skip(reason)


@pytest.fixture(autouse=True, scope="session")
def _isolated_dirs(tmp_path_factory):
    """Send caches/user data to a temp folder and run from it (MuJoCo writes MUJOCO_LOG.TXT
    into the working directory on warnings)."""
    root = tmp_path_factory.mktemp("semgrasp_home")
    old_env = {k: os.environ.get(k) for k in ("SEMGRASP_ENV_CACHE", "SEMGRASP_ENV_DATA")}
    os.environ["SEMGRASP_ENV_CACHE"] = str(root / "cache")
    os.environ["SEMGRASP_ENV_DATA"] = str(root / "data")
    old_cwd = os.getcwd()
    os.chdir(root)
    yield root
    os.chdir(old_cwd)
    for k, v in old_env.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
