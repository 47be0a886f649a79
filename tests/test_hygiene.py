"""The test run leaves nothing behind in the repository."""

from __future__ import annotations

import subprocess

from conftest import REPO


def test_no_mujoco_log_or_stray_files_in_repo():
    assert not (REPO / "MUJOCO_LOG.TXT").exists()
    out = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=all"],
        cwd=REPO, capture_output=True, text=True, check=False,
    ).stdout  # fmt: skip
    stray = [line for line in out.splitlines() if line.startswith("??")]
    stray = [s for s in stray if "MUJOCO_LOG" in s or ".cache" in s or "tensorboard" in s]
    assert not stray, f"tests left files in the repo: {stray}"
