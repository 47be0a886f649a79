"""The worker pool's planning and its message loop (no processes: scripted messages)."""

from __future__ import annotations

import dataclasses
import queue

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
    def __init__(self, pid):
        self.pid, self.exitcode = pid, None

    def is_alive(self):
        return True


def test_on_idle_is_called_once_when_a_worker_runs_out_of_chunks():
    grasps = can_grasps(3)
    job = _job(grasps)
    chunks = [Chunk("mano", "can", ((i, 0),)) for i in range(3)]
    tasks, results = queue.Queue(), queue.Queue()
    script = [
        ("ready", None, 1), ("ready", None, 2),
        ("start", 0, 1), ("start", 1, 2),
        ("record", 0, {"id": "a"}), ("done", 0, None),
        ("start", 2, 1),
        ("record", 1, {"id": "b"}), ("done", 1, None), ("idle", None, 2),
        ("record", 2, {"id": "c"}), ("done", 2, None), ("idle", None, 1),
    ]  # fmt: skip
    for message in script:
        results.put(message)
    calls, seen = [], []
    for record in _run_processes(
        job, chunks, [_Proc(1), _Proc(2)], tasks, results, on_idle=lambda: calls.append(len(seen))
    ):
        seen.append(record["id"])
    assert seen == ["a", "b", "c"]
    assert calls == [2]  # once, after worker 2 went idle, before the last record
    # Every chunk was handed out, then one stop per worker.
    handed = [tasks.get_nowait() for _ in range(5)]
    assert [cid for cid, _ in handed] == [0, 1, 2, None, None]
