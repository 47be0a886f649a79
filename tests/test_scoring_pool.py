"""The worker pool's planning and its message loop (no processes: scripted messages)."""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import threading
import time

from scoring_grasps import can_grasps

from semgrasp_env.scoring.pool import CHUNKS_PER_WORKER, _run_processes, plan_chunks
from semgrasp_env.scoring.worker import Chunk, Job


def _job(grasps):
    return Job(grasps=tuple(grasps), entries=tuple(range(len(grasps))), policy="scripted",
               sources={})  # fmt: skip


def test_chunks_keep_one_object_and_share_the_work():
    cans = can_grasps(4)
    balls = [dataclasses.replace(g, id=f"ball-{g.id}", object="ball") for g in cans[:2]]
    job = _job(cans + balls)
    items = [(i, "mano", k) for i in range(len(job.grasps)) for k in range(3)]
    chunks = plan_chunks(job, items, workers=2)
    # Every item once; a chunk holds one hand and one object; none is above the share.
    assert sorted((i, k) for c in chunks for i, k in c.items) == sorted((i, k) for i, _, k in items)
    for c in chunks:
        assert {job.grasps[i].object for i, _ in c.items} == {c.object}
    size = -(-len(items) // (2 * CHUNKS_PER_WORKER))  # 18 items -> 3 per chunk
    assert max(len(c.items) for c in chunks) == size
    assert chunks[0].object == "can"  # the bigger group first


class _Proc:
    """A stand-in worker process: its sentinel becomes ready when it "dies"."""

    def __init__(self, pid):
        self.pid, self.exitcode = pid, None
        self.sentinel, self._alive = os.pipe()

    def is_alive(self):
        return self.exitcode is None

    def join(self, timeout=None):
        pass

    def die(self, exitcode):
        self.exitcode = exitcode
        os.close(self._alive)


class _FakeWorker:
    """A thread speaking the worker protocol over a real pipe: a record per item of each
    chunk it is handed (``delay`` s each), then "done"; ``die_at`` kills it instead of
    sending the record of that item."""

    def __init__(self, pid, delay=0.0, die_at=None):
        self.here, self.there = mp.Pipe()
        self.proc = _Proc(pid)
        self.delay, self.die_at = delay, die_at
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        self.there.send(("ready", self.proc.pid))
        while True:
            message = self.there.recv()
            if message[0] == "stop":
                self.proc.die(0)
                return
            _, cid, chunk = message
            for index, trial in chunk.items:
                time.sleep(self.delay)
                if (index, trial) == self.die_at:
                    self.proc.die(-9)
                    self.there.close()
                    return
                self.there.send(("record", cid, {"id": f"g{index}", "worker": self.proc.pid}))
            self.there.send(("done", cid))


class _Handle:
    def __init__(self, fake):
        self.proc, self.conn = fake.proc, fake.here
        self.ready = self.stopped = False
        self.chunk = None

    def send(self, message):
        try:
            self.conn.send(message)
        except OSError:
            return False
        return True


def test_on_idle_is_called_once_when_a_worker_runs_out_of_chunks():
    job = _job(can_grasps(3))
    chunks = [Chunk("mano", "can", ((i, 0),)) for i in range(3)]
    fast, slow = _FakeWorker(1), _FakeWorker(2, delay=0.4)
    calls, seen = [], []
    for record in _run_processes(
        job, chunks, [_Handle(fast), _Handle(slow)], on_idle=lambda: calls.append(len(seen))
    ):
        seen.append(record["id"])
    assert sorted(seen) == ["g0", "g1", "g2"]
    # Once: when the fast worker asked for more and there was none, while the slow one
    # still had its chunk (before its record).
    assert len(calls) == 1 and calls[0] < 3
    assert seen[-1] in ("g0", "g1")  # the slow worker's chunk finished last


def test_a_worker_that_dies_loses_only_the_item_it_was_scoring():
    job = _job(can_grasps(4))
    chunks = [Chunk("mano", "can", tuple((i, 0) for i in range(4)))]
    dying, other = _FakeWorker(1, die_at=(1, 0)), _FakeWorker(2, delay=0.2)
    started = []

    def restart():
        started.append(_FakeWorker(3))
        return _Handle(started[-1])

    handles = [_Handle(dying), _Handle(other)]
    records = list(_run_processes(job, chunks, handles, restart=restart))
    assert len(started) == 1  # a replacement took the rest of the chunk
    lost = [r for r in records if r.get("status") == "error"]
    assert len(lost) == 1 and lost[0]["id"] == "can1"
    assert "worker process died while scoring it (killed by SIGKILL)" in lost[0]["failure"]
    # The rest of its chunk went to the other worker: every item has one record.
    assert sorted(r["id"] for r in records if r.get("status") != "error") == ["g0", "g2", "g3"]
    assert {r["worker"] for r in records if r["id"] in ("g2", "g3")} == {3}

    # Without replacements, what is left once every worker is gone is recorded, no hang.
    job = _job(can_grasps(4))
    dying, other = _FakeWorker(1, die_at=(1, 0)), _FakeWorker(2, delay=0.2)
    records = list(_run_processes(job, chunks, [_Handle(dying), _Handle(other)]))
    assert [r["id"] for r in records] == ["g0", "can1", "can2", "can3"]
    assert "no scoring worker left (killed by SIGKILL)" in records[-1]["failure"]
