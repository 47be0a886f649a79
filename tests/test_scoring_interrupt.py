"""Ctrl-C and kill -9 of `semgrasp-env score` leave results.jsonl valid; a rerun completes
it without duplicates, and orphaned workers stop by themselves."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from scoring_grasps import can_grasps

from semgrasp_env.grasp_io import save_grasps

N = 8


def _start(grasps: Path, out: Path, workers: int) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "semgrasp_env",
        "score",
        str(grasps),
        "--out",
        str(out),
        "--workers",
        str(workers),
        "--pictures",
        "0",
        "--quiet",
    ]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_lines(out: Path, n: int, proc: subprocess.Popen, timeout: float = 60) -> None:
    path = out / "results.jsonl"
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and path.read_text().count("\n") >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError(f"no {n} result lines after {timeout} s")


def _children(pid: int) -> list[int]:
    kids = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids += [int(k) for k in (task / "children").read_text().split()]
    return kids


def _valid_lines(out: Path) -> list[dict]:
    data = (out / "results.jsonl").read_text()
    rows = [json.loads(x) for x in data.splitlines()]  # every line parses
    assert data.endswith("\n") or not data
    return rows


def test_interrupt_and_kill_then_resume(tmp_path):
    grasps = tmp_path / "grasps.npz"
    save_grasps(grasps, can_grasps(N))
    out = tmp_path / "out"

    # Ctrl-C: exit 130, a one-line message, no traceback, results kept.
    proc = _start(grasps, out, workers=1)
    _wait_for_lines(out, 1, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    first = _valid_lines(out)
    assert 1 <= len(first) < N

    # kill -9 of the main process while two workers run: the lines stay valid and the
    # workers notice their parent is gone and stop.
    proc = _start(grasps, out, workers=2)
    _wait_for_lines(out, len(first) + 1, proc)
    workers = _children(proc.pid)
    assert workers, "expected worker processes"
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    end = time.monotonic() + 30
    while any(Path(f"/proc/{w}").exists() and _state(w) != "Z" for w in workers):
        assert time.monotonic() < end, "orphaned workers did not stop"
        time.sleep(0.1)
    second = _valid_lines(out)
    assert len(second) > len(first)

    # The rerun completes the run without duplicates.
    proc = _start(grasps, out, workers=1)
    stdout, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    rows = _valid_lines(out)
    keys = [(r["id"], r["hand"], r["trial"]) for r in rows]
    assert len(keys) == len(set(keys)) == N
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n"] == N and summary["episodes_run"] == N - len(second)
    assert "success" in stdout


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return "X"
