"""A read-only output folder and a full disk (0-120 KB free) under `semgrasp-env score`
(issue 19): one line naming the path and the error, exit 2, the results already written
intact, and a rerun that completes once there is space. The folder is a small tmpfs
mounted in a private mount namespace (``unshare``); skipped where that is not allowed."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from scoring_grasps import can_grasps

from semgrasp_env.grasp_io import save_grasps

N = 3


def _unshare() -> list[str] | None:
    if shutil.which("unshare") is None or not sys.platform.startswith("linux"):
        return None
    for cmd in (["unshare", "--mount", "--map-root-user"], ["unshare", "--mount"]):
        probe = "d=$(mktemp -d) && mount -t tmpfs -o size=64k tmpfs $d && umount $d && rmdir $d"
        try:
            ok = subprocess.run([*cmd, "sh", "-c", probe], capture_output=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if ok.returncode == 0:
            return cmd
    return None


UNSHARE = _unshare()
pytestmark = pytest.mark.skipif(UNSHARE is None, reason="cannot mount a tmpfs (unshare)")


def _run(tmp_path: Path, script: str, timeout: float = 300) -> None:
    """Run ``script`` (bash) in a private mount namespace; it sees $LOGS and ``score``."""
    grasps = tmp_path / "grasps.npz"
    if not grasps.exists():
        save_grasps(grasps, can_grasps(N))
    logs = tmp_path / "logs"
    logs.mkdir(exist_ok=True)
    text = (
        f"set -u\nPY='{sys.executable}'\nGRASPS='{grasps}'\nLOGS='{logs}'\n"
        'score() { "$PY" -m semgrasp_env score "$GRASPS" --workers 1 --pictures 0 --quiet '
        '--no-metrics "$@"; }\n' + script
    )
    done = subprocess.run(
        [*UNSHARE, "bash", "-c", text], capture_output=True, text=True, timeout=timeout
    )
    assert done.returncode == 0, done.stdout + done.stderr


def _result(logs: Path, name: str) -> tuple[int, str, str]:
    rc = int((logs / f"{name}.rc").read_text())
    return rc, (logs / f"{name}.out").read_text(), (logs / f"{name}.err").read_text()


def _rows(folder: Path) -> list[dict]:
    data = (folder / "results.jsonl").read_text() if (folder / "results.jsonl").exists() else ""
    assert data.endswith("\n") or not data  # no torn line left behind
    return [json.loads(x) for x in data.splitlines()]


def _one_line(err: str, *needles: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], err


def test_a_read_only_output_folder_is_one_line_and_exit_2(tmp_path):
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    _run(
        tmp_path,
        f"""
M='{mnt}'
mount -t tmpfs -o size=4m tmpfs "$M"
mount -o remount,ro "$M"
score --out "$M/new" > $LOGS/new.out 2> $LOGS/new.err; echo $? > $LOGS/new.rc
mount -o remount,rw "$M"
score --out "$M/run" > $LOGS/first.out 2> $LOGS/first.err; echo $? > $LOGS/first.rc
mount -o remount,ro "$M"
score --out "$M/run" > $LOGS/ro.out 2> $LOGS/ro.err; echo $? > $LOGS/ro.rc
cp -a "$M/run" $LOGS/run
""",
    )
    logs = tmp_path / "logs"
    rc, _, err = _result(logs, "new")
    assert rc == 2
    _one_line(err, f"{mnt}/new", "Read-only file system (EROFS)")
    assert _result(logs, "first")[0] == 0
    rc, _, err = _result(logs, "ro")
    assert rc == 2
    _one_line(err, str(mnt / "run"), "Read-only file system (EROFS)")
    assert len(_rows(logs / "run")) == N  # what was there is intact


@pytest.mark.parametrize("free_kb", [0, 8, 12, 40])
def test_a_full_disk_is_one_line_the_results_stay_and_a_rerun_completes(tmp_path, free_kb):
    """Each file takes a 4 KB page: 0 KB free fails at the lock, 8 at the results, 12 at
    the summary, 40 at the plots or the files after them. Where results were written, a
    rerun with space completes the run (every case: 4 x 2 runs cost ~30 s)."""
    rerun = free_kb in (8, 40)
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    size_kb = 1024
    _run(
        tmp_path,
        f"""
M='{mnt}'
mount -t tmpfs -o size={size_kb}k tmpfs "$M"
head -c {(size_kb - free_kb) * 1024} /dev/zero > "$M/filler" 2>/dev/null
score --out "$M/out" > $LOGS/full.out 2> $LOGS/full.err; echo $? > $LOGS/full.rc
mkdir -p $LOGS/full && cp -a "$M/out/." $LOGS/full/ 2>/dev/null
rm "$M/filler"
if [ {int(rerun)} = 1 ]; then
  score --out "$M/out" > $LOGS/rerun.out 2> $LOGS/rerun.err; echo $? > $LOGS/rerun.rc
  cp -a "$M/out" $LOGS/rerun
fi
""",
    )
    logs = tmp_path / "logs"
    rc, out, err = _result(logs, "full")
    assert "Traceback" not in out + err, err
    if rc == 2:  # the disk filled up: one line naming a file of the folder and ENOSPC
        _one_line(err, f"{mnt}/out", "No space left on device (ENOSPC)")
    else:  # it filled up at most at the plots: they are named, the rest is there
        assert rc == 0, out + err
        drawn = len(list((logs / "full" / "plots").glob("*.png")))
        assert drawn == 4 or "not drawn: OSError" in out or "ENOSPC" in out, out
    rows = _rows(logs / "full") if (logs / "full" / "results.jsonl").exists() else []
    assert len({(r["id"], r["trial"]) for r in rows}) == len(rows) <= N
    if not rerun:
        return
    rc, out, err = _result(logs, "rerun")
    assert rc == 0, err
    rows = _rows(logs / "rerun")
    assert len(rows) == N and len({r["id"] for r in rows}) == N
    for name in ("summary.json", "report.md", "grasps.csv"):
        assert (logs / "rerun" / name).stat().st_size > 0
    assert len(list((logs / "rerun" / "plots").glob("*.png"))) == 4
