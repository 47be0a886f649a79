"""Faults of `semgrasp-env score` with real processes (issue 19): two runs on one folder,
kill -9 of a worker and of the main process, Ctrl-C on a large run and to the process
group, retries of error lines. Every process a test starts is killed at its end."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from process_tree import children as _children
from process_tree import descendants as _descendants
from process_tree import running as _running
from scoring_grasps import can_grasps

from semgrasp_env.cli import main
from semgrasp_env.grasp_io import save_grasps
from semgrasp_env.scoring.results import MAX_ATTEMPTS

FAST = {"workers": 1, "progress": False}


class _Procs:
    """Processes started by a test; whatever is still alive at its end is killed."""

    def __init__(self) -> None:
        self.started: list[subprocess.Popen] = []
        self.pids: set[int] = set()

    def score(self, grasps: Path, out: Path, *extra: str, **popen) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "semgrasp_env", "score", str(grasps), "--out", str(out)]
        cmd += ["--pictures", "0", "--quiet", "--no-metrics", *extra]
        p = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen
        )
        self.started.append(p)
        return p

    def cleanup(self) -> None:
        for p in self.started:
            self.pids |= set(_descendants(p.pid))
            if p.poll() is None:
                p.kill()
                p.communicate(timeout=30)
        for pid in self.pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


@pytest.fixture
def procs():
    tracker = _Procs()
    yield tracker
    tracker.cleanup()


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except (FileNotFoundError, ProcessLookupError):
        return ""


def _workers(pid: int) -> list[int]:
    return [k for k in _children(pid) if "spawn_main" in _cmdline(k)]


def _tracker(pid: int) -> list[int]:
    return [k for k in _children(pid) if "resource_tracker" in _cmdline(k)]


def _wait(condition, timeout: float, what: str, proc: subprocess.Popen | None = None) -> None:
    end = time.monotonic() + timeout
    while not condition():
        if proc is not None and proc.poll() is not None:
            _, err = proc.communicate()
            raise AssertionError(f"exited {proc.returncode} before {what}: {err[-2000:]}")
        if time.monotonic() > end:
            raise AssertionError(f"not within {timeout} s: {what}")
        time.sleep(0.02)


def _lines(out: Path) -> list[dict]:
    path = out / "results.jsonl"
    if not path.exists():
        return []
    data = path.read_text()
    assert data.endswith("\n") or not data
    return [json.loads(x) for x in data.splitlines()]


def _n_lines(out: Path) -> int:
    path = out / "results.jsonl"
    return path.read_bytes().count(b"\n") if path.exists() else 0


def _keys(rows):
    return [(r["id"], r["hand"], r["trial"]) for r in rows]


def _grasp_file(tmp_path: Path, n: int) -> Path:
    path = tmp_path / f"grasps{n}.npz"
    save_grasps(path, can_grasps(n))
    return path


def test_two_runs_on_one_folder_the_second_names_the_first_and_exits_2(tmp_path, procs):
    grasps = _grasp_file(tmp_path, 3)
    out = tmp_path / "out"
    a = procs.score(grasps, out, "--workers", "1")
    b = procs.score(grasps, out, "--workers", "1")
    results = {p.pid: (p, *p.communicate(timeout=180)) for p in (a, b)}
    codes = sorted(p.returncode for p, _, _ in results.values())
    rows = _lines(out)
    assert len(rows) == 3 and len(set(_keys(rows))) == 3  # not every result twice
    # Both take the lock ~1.5 s in (after their imports) and hold it ~2 s: the second is
    # refused. (Only a start more than that much later would find the first one done.)
    assert codes == [0, 2], [(p.returncode, err[-500:]) for p, _, err in results.values()]
    winner = next(p for p, _, _ in results.values() if p.returncode == 0)
    _, _, err = next(r for r in results.values() if r[0].returncode == 2)
    assert "is in use by another scoring run" in err and "Traceback" not in err
    assert f"pid {winner.pid} on {socket.gethostname()}, started " in err
    assert len(err.strip().splitlines()) == 1

    # A lock left by a run that is gone (here: a pid that has exited) is taken over.
    gone = subprocess.Popen(["true"])
    gone.wait()
    holder = {"pid": gone.pid, "host": socket.gethostname(), "started": "2020-01-01T00:00:00"}
    (out / "run.lock").write_text(json.dumps(holder))
    c = procs.score(grasps, out, "--workers", "1")
    _, err = c.communicate(timeout=180)
    assert c.returncode == 0, err
    assert f"took over the folder from a run that is gone (pid {gone.pid}" in err
    assert len(_lines(out)) == 3


def test_kill9_of_a_worker_costs_one_item_and_a_rerun_retries_it(tmp_path, procs):
    n = 6 * 3  # grasps x trials: each worker has several items still to do at the kill
    grasps = _grasp_file(tmp_path, 6)
    out = tmp_path / "out"
    p = procs.score(grasps, out, "--workers", "2", "--trials", "3")
    _wait(lambda: _n_lines(out) >= 1, 120, "a first result", p)
    time.sleep(0.1)  # both workers are inside an item, not between two
    victim = _workers(p.pid)[0]
    os.kill(victim, signal.SIGKILL)
    _, err = p.communicate(timeout=180)
    assert p.returncode == 1, err  # scored, but one item hit an error
    rows = _lines(out)
    assert len(rows) == n and len(set(_keys(rows))) == n
    errors = [r for r in rows if r["status"] == "error"]
    assert len(errors) == 1, [r["failure"] for r in errors]
    assert "worker process died while scoring it (killed by SIGKILL)" in errors[0]["failure"]
    assert errors[0]["attempts"] == 1

    # The rerun retries the error line: one line per item, the retry in place of it.
    again = procs.score(grasps, out, "--workers", "1", "--trials", "3")
    _, err = again.communicate(timeout=180)
    assert again.returncode == 0, err
    rows = _lines(out)
    assert len(rows) == n and len(set(_keys(rows))) == n
    retried = next(r for r in rows if _keys([r]) == _keys(errors))
    assert retried["status"] == "scored" and retried["attempts"] == 2
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n"] == n and summary["errors"] == 0 and summary["episodes_run"] == 1


def test_kill9_of_the_main_process_during_startup_takes_its_workers_along(tmp_path, procs):
    grasps = _grasp_file(tmp_path, 4)
    p = procs.score(grasps, tmp_path / "out", "--workers", "2")
    _wait(lambda: len(_workers(p.pid)) == 2, 60, "two workers started", p)
    workers, tracker = _workers(p.pid), _tracker(p.pid)
    procs.pids |= {*workers, *tracker}
    os.kill(p.pid, signal.SIGKILL)  # the workers are still importing
    p.communicate(timeout=30)
    start = time.monotonic()
    _wait(lambda: not any(_running(w) for w in workers), 10, "the workers exit")
    _wait(lambda: not any(_running(t) for t in tracker), 10, "the resource tracker exits")
    assert time.monotonic() - start < 10


def test_ctrl_c_on_a_large_run_exits_at_once_and_keeps_what_was_done(tmp_path, procs):
    base = can_grasps(6)
    grasps = tmp_path / "big.npz"
    save_grasps(grasps, [dataclasses.replace(base[i % 6], id=f"g{i}") for i in range(12000)])
    out = tmp_path / "out"
    # 36,000 items: the chunks not yet taken (~190 KB) overfilled the task queue's pipe,
    # whose feeder thread then blocked the exit forever.
    p = procs.score(grasps, out, "--workers", "2", "--trials", "3")
    _wait(lambda: _n_lines(out) >= 2, 180, "first results", p)
    workers = _workers(p.pid)
    procs.pids |= set(workers)
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    took = time.monotonic() - sent
    assert p.returncode == 130, err
    assert took < 10, f"{took:.1f} s to exit after Ctrl-C"
    assert "interrupted" in err and "Traceback" not in err
    rows = _lines(out)
    assert len(rows) >= 2 and len(set(_keys(rows))) == len(rows)
    _wait(lambda: not any(_running(w) for w in workers), 10, "the workers exit")


def test_ctrl_c_to_the_process_group_while_workers_start(tmp_path, procs):
    """The terminal sends SIGINT to every process of the group: workers still importing
    must not print KeyboardInterrupt tracebacks; the run exits 130."""
    grasps = _grasp_file(tmp_path, 4)
    p = procs.score(grasps, tmp_path / "out", "--workers", "2", start_new_session=True)
    _wait(lambda: len(_workers(p.pid)) == 2, 60, "the workers started", p)
    workers = _workers(p.pid)
    procs.pids |= set(workers)
    time.sleep(0.4)  # they are importing (~1 s): Python's own SIGINT handler is installed
    # The main process may be importing trimesh for the objects; its optional imports catch
    # BaseException, so the objects package holds a Ctrl-C until the import is done
    # (semgrasp_env._interrupts). Press Ctrl-C until the run ends.
    for _ in range(60):
        os.killpg(p.pid, signal.SIGINT)
        try:
            _, err = p.communicate(timeout=0.5)
            break
        except subprocess.TimeoutExpired:
            continue
    else:
        raise AssertionError("still running after 30 s of Ctrl-C")
    assert p.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.strip().splitlines()[-1] == "semgrasp-env score: interrupted"
    _wait(lambda: not any(_running(w) for w in workers), 10, "the workers exit")


def test_error_lines_are_retried_up_to_the_cap_then_named(tmp_path, monkeypatch, capsys):
    import semgrasp_env.scoring.worker as worker

    real = worker.run_episode

    def flaky(env, policy, index, seed, **kw):
        if env.unwrapped.grasps[index].id == "can1":
            raise RuntimeError("solver exploded")
        return real(env, policy, index, seed, **kw)

    monkeypatch.setattr(worker, "run_episode", flaky)
    grasps = _grasp_file(tmp_path, 2)
    out = tmp_path / "out"
    argv = ["score", str(grasps), "--out", str(out), "--workers", "1", "--quiet"]
    argv += ["--pictures", "0", "--no-metrics"]
    for attempt in range(1, MAX_ATTEMPTS + 2):
        assert main(argv) == 1
        rows = _lines(out)
        assert len(rows) == 2  # one line per grasp, whatever the attempts
        bad = next(r for r in rows if r["id"] == "can1")
        assert bad["status"] == "error" and bad["attempts"] == min(attempt, MAX_ATTEMPTS)
        summary = json.loads((out / "summary.json").read_text())
        assert summary["episodes_run"] == (2 if attempt == 1 else int(attempt <= MAX_ATTEMPTS))
    assert summary["not_retried"] == 1 and summary["errors"] == 1
    text = capsys.readouterr().out
    assert f"1 episode(s) ended in an error {MAX_ATTEMPTS} times and are no longer retried" in text
    assert "no longer retried by a rerun" in (out / "report.md").read_text()


def test_a_negative_seed_and_a_corrupt_policy_are_usage_errors_before_anything_runs(
    tmp_path, capsys
):
    grasps = _grasp_file(tmp_path, 1)
    broken = tmp_path / "broken.zip"
    broken.write_bytes(b"PK\x03\x04" + bytes(200))  # a zip's first bytes, then nothing
    truncated = tmp_path / "policy" / "model.zip"
    truncated.parent.mkdir()
    import zipfile

    with zipfile.ZipFile(truncated, "w") as zf:
        zf.writestr("data", json.dumps({"policy_class": "x"}))
        zf.writestr("policy.pth", bytes(4096))
    truncated.write_bytes(truncated.read_bytes()[:-300])
    cases = {
        ("--seed", "-5"): "seed (--seed) must be an integer from 0",
        ("--policy", str(broken)): "is not a readable model .zip",
        ("--policy", str(truncated.parent)): "is not a readable model .zip",
    }
    for extra, expected in cases.items():
        out = tmp_path / f"out{len(os.listdir(tmp_path))}"
        code = main(["score", str(grasps), "--out", str(out), "--quiet", *extra])
        err = capsys.readouterr().err
        assert code == 2, err
        assert expected in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists()  # the folder was not pinned to a run that cannot work


def test_many_invalid_entries_are_written_in_batches_and_summarised(tmp_path, monkeypatch):
    import semgrasp_env.scoring.results as results_mod
    from semgrasp_env import score_grasps

    save_grasps(tmp_path / "one.json", can_grasps(1))
    entry = json.loads((tmp_path / "one.json").read_text())[0]
    n = 20000
    with open(tmp_path / "bad.jsonl", "w") as fh:
        for i in range(n):
            row = dict(entry, id=f"g{i}")
            if i % 2:
                row["object"] = "teapot"
            else:
                row["hand_pose"] = row["hand_pose"][:44]
            fh.write(json.dumps(row) + "\n")
    syncs = []
    real = results_mod.os.fsync
    monkeypatch.setattr(results_mod.os, "fsync", lambda fd: (syncs.append(fd), real(fd))[1])
    start = time.monotonic()
    s = score_grasps(
        tmp_path / "bad.jsonl", tmp_path / "out", pictures=0, workers=1, progress=False
    )
    took = time.monotonic() - start
    assert s["n"] == 0 and s["rejected"] == n and s["not_scored_total"] == n
    assert len(syncs) <= 5, len(syncs)  # not one per line
    assert took < 90, took
    reasons = {g["reason"]: g["count"] for g in s["not_scored_by_reason"]}
    assert reasons == {"object: unknown object …": n // 2, "hand_pose: wrong shape (N,), "
                       "expected (N,) or (N, N)": n // 2}  # fmt: skip
    assert all(len(g["examples"]) == 3 for g in s["not_scored_by_reason"])
    assert len(s["not_scored"]) == 50
    assert (tmp_path / "out" / "summary.json").stat().st_size < 50_000
    assert (tmp_path / "out" / "report.md").stat().st_size < 50_000
    assert len(_lines(tmp_path / "out")) == n  # every entry is still a line
