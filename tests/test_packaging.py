"""The built wheel ships the packages and the bundled assets and works outside the repo."""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from conftest import REPO

IGNORE = shutil.ignore_patterns(
    ".venv",
    ".git",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    ".pytest_cache",
    ".ruff_cache",
    "runs",
)


def run(cmd, **kw):
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert proc.returncode == 0, f"{cmd[:3]} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


@pytest.mark.slow
def test_wheel_installs_into_a_fresh_venv_and_finds_assets(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(REPO, src, ignore=IGNORE)
    wheels = tmp_path / "wheels"
    run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-build-isolation",
            "--no-deps",
            "-q",
            "-w",
            wheels,
            src,
        ]
    )
    (wheel,) = wheels.glob("semgrasp_env-*.whl")

    venv = tmp_path / "venv"
    run([sys.executable, "-m", "venv", "--without-pip", venv])
    py = venv / "bin" / "python"
    run([sys.executable, "-m", "pip", "--python", py, "install", "--no-deps", "-q", wheel])
    # Dependencies come from the test venv's site-packages (appended after the new venv's).
    site = run([py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"]).strip()
    (Path(site) / "deps.pth").write_text(sysconfig.get_path("purelib") + "\n")

    probe = (
        "import importlib.util, semgrasp_env, semgrasp_env.paths as p\n"
        "from semgrasp_env import policies, retarget\n"
        "from semgrasp_env.retarget import tasks\n"
        "assert importlib.util.find_spec('retarget') is None, 'top-level retarget installed'\n"
        "assert importlib.util.find_spec('policies') is None, 'top-level policies installed'\n"
        "from semgrasp_env.policies.loading import shipped_dir\n"
        "assert shipped_dir('mano').joinpath('model.zip').is_file()\n"
        "assert 'venv' in semgrasp_env.__file__, semgrasp_env.__file__\n"
        "print(p.assets_dir())\n"
        "print(p.asset_path('ASSETS.md').read_text().splitlines()[0])\n"
    )
    out = run([py, "-c", probe], cwd=tmp_path).splitlines()
    assert out[0].startswith(str(venv)) and out[0].endswith("semgrasp_env/assets")
    assert out[1] == "# Bundled assets"
    version = run([venv / "bin" / "semgrasp-env", "--version"], cwd=tmp_path)
    assert version.strip().startswith("semgrasp-env ")
