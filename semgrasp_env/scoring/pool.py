"""Spreading the chunks of a run over worker processes (or running them in-process).

:func:`plan_chunks` groups the items of a run by hand and object (so each worker compiles
an object's models once) and cuts big groups so that every worker gets a share.
:class:`WorkerPool` yields result records as they come. With more than one worker it
starts that many ``spawn`` processes (fresh interpreters: no state inherited from the
caller, safe with MuJoCo and torch); they ignore Ctrl-C, which the caller handles by
stopping them, and they stop themselves if the caller dies (``kill -9``). A worker that
dies (e.g. a segfault) has the items it had not finished recorded as errors.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import queue
import signal
from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from semgrasp_env.errors import SemGraspError
from semgrasp_env.scoring.worker import (
    Chunk,
    Job,
    Worker,
    configure_logging,
    error_record,
    remove_logging,
)

__all__ = ["WorkerPool", "default_workers", "plan_chunks"]

#: Chunks per worker the planner aims at (more: better balance, more env rebuilds).
CHUNKS_PER_WORKER = 3


def default_workers() -> int:
    """The CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def plan_chunks(job: Job, items: Sequence[tuple[int, str, int]], workers: int) -> list[Chunk]:
    """Group ``items`` (grasp index, hand, trial) into chunks of one hand and object.

    Groups larger than ``len(items) / (workers * CHUNKS_PER_WORKER)`` are cut (a grasp's
    trials stay together where they fit); the biggest groups come first.
    """
    groups: dict[tuple[str, str], list[tuple[int, int]]] = defaultdict(list)
    for index, hand, trial in sorted(items, key=lambda it: (it[1], it[0], it[2])):
        groups[(hand, job.grasps[index].object)].append((index, trial))
    size = max(1, math.ceil(len(items) / (max(1, workers) * CHUNKS_PER_WORKER)))
    chunks = []
    for (hand, obj), group in sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0])):
        for start in range(0, len(group), size):
            chunks.append(Chunk(hand, obj, tuple(group[start : start + size])))
    return chunks


class WorkerPool:
    """The workers of one run: started early, fed chunks later.

    With ``workers`` > 1, entering starts that many ``spawn`` processes, which import the
    package while the caller prepares the chunks (the imports take ~1 s); :meth:`run`
    then hands them the chunks. With one worker everything runs in this process. Leaving
    stops the processes that are still alive.

    Args:
        job: The run.
        workers: Processes to use; 1 runs in this process.
    """

    def __init__(self, job: Job, workers: int) -> None:
        self.job = job
        self.workers = max(1, int(workers))
        self._ctx = mp.get_context("spawn")
        self._procs: list = []
        self._tasks = self._results = None

    def __enter__(self) -> WorkerPool:
        if self.workers > 1:
            self._tasks, self._results = self._ctx.Queue(), self._ctx.Queue()
            self._procs = [
                self._ctx.Process(
                    target=_worker_main,
                    args=(self.job, self._tasks, self._results, os.getpid()),
                    daemon=True,
                    name=f"semgrasp-score-{i}",
                )
                for i in range(self.workers)
            ]
            try:
                for p in self._procs:
                    p.start()
            except BaseException:
                self.__exit__()
                raise
        return self

    def __exit__(self, *exc) -> None:
        for p in self._procs:
            if p.is_alive():
                p.terminate()
        for p in self._procs:
            if p.pid is not None:
                p.join(timeout=5)
        if self._tasks is not None:
            self._tasks.close()
            self._results.close()
        self._procs = []

    def run(
        self, chunks: Sequence[Chunk], on_idle: Callable[[], None] | None = None
    ) -> Iterator[dict[str, Any]]:
        """Yield the record of every item of ``chunks`` (from :func:`plan_chunks`) as it is
        finished. Call once.

        Args:
            chunks: The chunks to run.
            on_idle: Called once, in this process, when the first worker process runs out
                of chunks while others still work: a core is free, and the caller may use
                it to prepare what follows the run. Never called with one worker.
        """
        if not chunks:
            return
        if not self._procs:
            yield from _run_here(self.job, chunks)
        else:
            yield from _run_processes(
                self.job, chunks, self._procs, self._tasks, self._results, on_idle
            )


def _run_here(job: Job, chunks: Sequence[Chunk]) -> Iterator[dict[str, Any]]:
    handler = configure_logging(job.log_path)
    worker = Worker(job)
    try:
        for chunk in chunks:
            yield from worker.run(chunk)
    finally:
        worker.close()
        remove_logging(handler)


def _worker_main(job: Job, tasks, results, parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    configure_logging(job.log_path)
    worker = Worker(job)
    results.put(("ready", None, os.getpid()))
    try:
        while True:
            cid, chunk = tasks.get()
            if chunk is None:
                results.put(("idle", None, os.getpid()))
                break
            results.put(("start", cid, os.getpid()))
            for record in worker.run(chunk):
                if os.getppid() != parent:  # the parent is gone: stop
                    return
                results.put(("record", cid, record))
            results.put(("done", cid, None))
    finally:
        worker.close()


def _run_processes(job: Job, chunks: Sequence[Chunk], procs, tasks, results, on_idle=None):
    for cid, chunk in enumerate(chunks):
        tasks.put((cid, chunk))
    for _ in procs:
        tasks.put((None, None))
    pending = {cid: list(chunk.items) for cid, chunk in enumerate(chunks)}
    owner: dict[int, int] = {}  # chunk -> pid of the worker on it
    ready: set[int] = set()
    while pending:
        try:
            kind, cid, payload = results.get(timeout=0.5)
        except queue.Empty:
            _check_started(procs, ready)
            yield from _reap(job, chunks, procs, pending, owner)
            if pending and not any(p.is_alive() for p in procs):
                # Everyone exited, yet items are missing: record them, never hang.
                for cid in list(pending):
                    yield from _lost(job, chunks[cid], pending.pop(cid), "worker exited")
            continue
        if kind == "ready":
            ready.add(payload)
        elif kind == "start":
            owner[cid] = payload
        elif kind == "record":
            items = pending.get(cid)
            if items:
                items.pop(0)  # records of a chunk arrive in item order
            yield payload
        elif kind == "done":
            pending.pop(cid, None)
            owner.pop(cid, None)
        elif kind == "idle" and on_idle is not None:
            on_idle()
            on_idle = None


def _check_started(procs, ready: set[int]) -> None:
    """Raise if a worker died before it was ready (it could not even start)."""
    for p in procs:
        if p.pid is not None and not p.is_alive() and p.pid not in ready and p.exitcode:
            raise SemGraspError(
                f"a scoring worker process failed to start (exit code {p.exitcode}; its own "
                "error is printed above). Workers are started with 'spawn', which re-imports "
                "the main script: from a script, call score_grasps under "
                '`if __name__ == "__main__":`, or pass workers=1'
            )


def _reap(job, chunks, procs, pending, owner) -> Iterator[dict[str, Any]]:
    """Record the unfinished items of chunks whose worker died."""
    dead = {p.pid: p.exitcode for p in procs if not p.is_alive() and p.exitcode not in (0, None)}
    for cid, pid in list(owner.items()):
        if pid in dead and cid in pending:
            reason = f"worker process died (exit code {dead[pid]})"
            yield from _lost(job, chunks[cid], pending.pop(cid), reason)
            owner.pop(cid)


def _lost(job: Job, chunk: Chunk, items, reason: str) -> Iterator[dict[str, Any]]:
    for index, trial in items:
        yield error_record(job, index, chunk.hand, trial, reason)
