"""Scoring on Ray (issue 20): the same records as the local pool, objects and policies
shipped to the workers, a killed worker retried, a killed driver resumed. The tests start
a local Ray instance on this machine only and stop it; they skip without Ray."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from process_tree import descendants, running
from scoring_grasps import can_grasps

from semgrasp_env import objects
from semgrasp_env.errors import ConfigError
from semgrasp_env.grasp_io import save_grasps
from semgrasp_env.scoring import score_grasps
from semgrasp_env.scoring.policy import resolve_policy
from semgrasp_env.scoring.ray_pool import pack, unpack
from semgrasp_env.scoring.worker import Job

ray = pytest.importorskip("ray")

QUIET = {"progress": False, "pictures": 0, "metrics": False}


def _box(tmp_path: Path, name: str = "box.obj") -> Path:
    import trimesh

    path = tmp_path / name
    trimesh.creation.box((0.06, 0.05, 0.07)).export(path)
    return path


def _on(grasps, obj: str):
    return [dataclasses.replace(g, object=obj, id=f"{obj}-{g.id}") for g in grasps]


def _records(out: Path) -> dict:
    rows = {}
    for line in (out / "results.jsonl").read_text().splitlines():
        r = json.loads(line)
        key = (r["id"], r["hand"], r["trial"])
        assert key not in rows, f"{key} written twice"
        r.pop("seconds")
        rows[key] = r
    return rows


def test_pack_and_unpack_carry_objects_and_policies(tmp_path, monkeypatch):
    """A registered object and a mesh path, packed here, load on a node that has neither
    the data folder nor the hull cache, without decomposing; so does a PPO policy."""
    monkeypatch.setenv("SEMGRASP_ENV_DATA", str(tmp_path / "data"))  # this test's registry
    objects.register_object(_box(tmp_path), "ray_box", progress=False)
    mesh = str(_box(tmp_path, "loose.obj"))
    grasps = [*_on(can_grasps(1), "ray_box"), *_on(can_grasps(1), mesh), *can_grasps(1)]
    want = {o: objects.load_object(o, progress=False) for o in ("ray_box", mesh)}
    job = Job(grasps=tuple(grasps), entries=(0, 1, 2), policy="mano",
              sources={"mano": resolve_policy("mano", "mano")})  # fmt: skip
    shipment = pack(job, [g.object for g in grasps])
    assert set(shipment.objects) == {"ray_box", mesh}  # the bundled can stays home
    assert "model.zip" in shipment.policies["mano"][0]
    # The node: another data folder, an empty cache, and no CoACD.
    monkeypatch.setenv("SEMGRASP_ENV_CACHE", str(tmp_path / "node-cache"))
    monkeypatch.setenv("SEMGRASP_ENV_DATA", str(tmp_path / "node-data"))

    def no_coacd(*args, **kwargs):
        raise AssertionError("the node decomposed an object")

    monkeypatch.setattr("semgrasp_env.objects.decomposition._coacd", no_coacd)
    local = unpack(shipment, job, root=tmp_path / "node")
    assert os.environ["SEMGRASP_ENV_DATA"] == str(tmp_path / "node" / "data")
    names = [g.object for g in local.grasps]
    assert names[0] == "ray_box" and names[1].startswith("mesh-") and names[2] == "can"
    for original, name in zip(("ray_box", mesh), names[:2], strict=True):
        got = objects.load_object(name, progress=False)
        assert len(got.hulls) == len(want[original].hulls)
        for a, b in zip(got.hulls, want[original].hulls, strict=True):
            np.testing.assert_allclose(a.vertices, b.vertices)
    from semgrasp_env import policies

    model = local.sources["mano"].model
    assert model.is_file() and str(model).startswith(str(tmp_path / "node"))
    assert policies.load(model).metadata["hand"] == "mano"


def test_ray_scores_as_the_local_pool_does(tmp_path, monkeypatch):
    monkeypatch.setenv("SEMGRASP_ENV_DATA", str(tmp_path / "data"))  # this test's registry
    objects.register_object(_box(tmp_path), "ray_box2", progress=False)
    grasps = [*can_grasps(3), *_on(can_grasps(2), "ray_box2")]
    path = save_grasps(tmp_path / "g.json", grasps)
    local = score_grasps(path, tmp_path / "local", workers=1, **QUIET)
    remote = score_grasps(path, tmp_path / "ray", backend="ray", workers=2, **QUIET)
    assert remote["n"] == local["n"] == 5
    assert _records(tmp_path / "ray") == _records(tmp_path / "local")
    assert not ray.is_initialized()  # the local instance this call started is stopped
    # A run may be resumed with the other backend: nothing left to do.
    again = score_grasps(path, tmp_path / "ray", workers=1, **QUIET)
    assert again["episodes_run"] == 0


def test_bad_backend_arguments_are_named():
    with pytest.raises(ConfigError, match="backend must be 'local' or 'ray'"):
        score_grasps(None, "x", backend="dask")
    with pytest.raises(ConfigError, match="pass backend='ray' with it"):
        score_grasps(None, "x", address="auto")


def _ray_workers_scoring() -> list[int]:
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                cmd = (proc / "cmdline").read_bytes()
            except OSError:
                continue
            if cmd.startswith(b"ray::score_chunk"):
                pids.append(int(proc.name))
    return pids


def test_a_killed_ray_worker_is_retried_and_its_grasps_scored_once(tmp_path):
    grasps = can_grasps(12)
    path = save_grasps(tmp_path / "g.json", grasps)
    out = tmp_path / "run"
    result: dict = {}

    def run():
        try:
            result["summary"] = score_grasps(path, out, backend="ray", workers=1, **QUIET)
        except BaseException as exc:  # pragma: no cover - reported below
            result["error"] = exc

    thread = threading.Thread(target=run)
    thread.start()
    killed = None
    end = time.monotonic() + 120
    while killed is None and thread.is_alive() and time.monotonic() < end:
        busy = _ray_workers_scoring()
        if busy:
            time.sleep(0.3)  # mid-chunk: the chunk's environment is built and scoring
            os.kill(busy[0], signal.SIGKILL)
            killed = busy[0]
        time.sleep(0.02)
    thread.join(timeout=300)
    assert "error" not in result, result.get("error")
    assert killed is not None, "no Ray worker was seen scoring"
    rows = _records(out)  # each item once
    assert len(rows) == 12
    assert all(r["status"] == "scored" for r in rows.values())
    assert result["summary"]["n"] == 12


@contextlib.contextmanager
def _cli_run(path: Path, out: Path, **popen):
    """``semgrasp-env score --backend ray`` in a subprocess, once its first result is
    written: yields (the process, the set of processes under it so far); at the end kills
    whatever of them is left (what Ray's own clean-up has not stopped yet)."""
    cmd = [sys.executable, "-m", "semgrasp_env", "score", str(path), "--out", str(out),
           "--pictures", "0", "--quiet", "--no-metrics", "--backend", "ray",
           "--workers", "1"]  # fmt: skip
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)
    family: set[int] = set()
    try:
        lines = out / "results.jsonl"
        end = time.monotonic() + 120
        while time.monotonic() < end and p.poll() is None:
            family |= set(descendants(p.pid))
            if lines.exists() and lines.read_text().count("\n") >= 1:
                break
            time.sleep(0.05)
        assert p.poll() is None, p.communicate()[1][-2000:]
        family |= set(descendants(p.pid))
        yield p, family
    finally:
        if p.poll() is None:
            p.kill()
        for pid in family:
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


def test_kill9_of_the_driver_resumes(tmp_path):
    path = save_grasps(tmp_path / "g.json", can_grasps(16))
    out = tmp_path / "run"
    with _cli_run(path, out) as (p, _):
        os.kill(p.pid, signal.SIGKILL)
        p.communicate(timeout=30)
        first = (out / "results.jsonl").read_text().count("\n")
        assert 1 <= first < 16
    summary = score_grasps(path, out, backend="ray", workers=1, **QUIET)
    assert summary["n"] == 16 and summary["episodes_run"] == 16 - first
    assert len(_records(out)) == 16


def test_ctrl_c_to_the_process_group_keeps_the_results_and_leaves_no_ray(tmp_path):
    """The terminal's Ctrl-C reaches the driver and the Ray processes it started: the run
    exits 130 with what it wrote, without a traceback, and Ray's processes end."""
    path = save_grasps(tmp_path / "g.json", can_grasps(16))
    out = tmp_path / "run"
    with _cli_run(path, out, start_new_session=True) as (p, family):
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
        assert p.returncode == 130, err[-2000:]
        assert "Traceback" not in err, err[-2000:]
        assert err.strip().splitlines()[-1] == "semgrasp-env score: interrupted"
        rows = _records(out)
        assert 1 <= len(rows) < 16 and all(r["status"] == "scored" for r in rows.values())
        end = time.monotonic() + 20
        while time.monotonic() < end and any(running(pid) for pid in family):
            time.sleep(0.1)
        assert not [pid for pid in family if running(pid)], "Ray processes outlived the run"
