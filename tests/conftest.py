"""Test-wide setup: caches and user data in a temporary folder, MuJoCo logs out of the repo."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# Headless rendering: must be chosen before mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "osmesa")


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
