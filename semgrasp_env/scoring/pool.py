"""Spreading the chunks of a run over worker processes (or running them in-process).

:func:`plan_chunks` groups the items of a run by hand and object (so each worker compiles
an object's models once) and cuts big groups so that every worker gets a share.
:class:`WorkerPool` yields result records as they come. With more than one worker it
starts that many ``spawn`` processes (fresh interpreters: no state inherited from the
caller, safe with MuJoCo and torch), each with a pipe of its own: the caller hands a
worker its next chunk when it asks for one, so nothing is queued where nobody reads it
(Ctrl-C ends a run of any size at once), and a worker that dies holds no lock another
one waits for.

Faults:

- Ctrl-C: workers ignore SIGINT (they are started with it ignored, so even one still
  importing never prints a KeyboardInterrupt); the caller stops them.
- The caller dies (``kill -9``): each worker gets SIGKILL from the kernel at once
  (Linux ``PR_SET_PDEATHSIG``; elsewhere its pipe's end tells it at the next message),
  and one still importing checks its parent as soon as it runs.
- A worker dies (a segfault, ``kill -9``): the item it was scoring becomes an ``error``
  record ("worker process died ..."; a rerun retries it), the rest of its chunk goes to
  the other workers, and a replacement worker is started (up to as many as the pool
  has), so the run goes on.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import os
import pickle
import signal
import sys
from collections import defaultdict, deque
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import wait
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

#: How long a stopped worker gets to exit after SIGTERM before SIGKILL (s).
_STOP_S = 2.0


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
        self._handles: list[_Handle] = []

    def __enter__(self) -> WorkerPool:
        if self.workers > 1:
            try:
                for _ in range(self.workers):
                    self._handles.append(self._start())
            except BaseException:
                self.__exit__()
                raise
        return self

    def _start(self) -> _Handle:
        """Start one worker process, ignoring SIGINT from its first instruction.

        The job is not an argument of the process (``spawn`` would write it to the child
        while the child imports, one worker after the other, and it may be megabytes): the
        worker asks for it once imported ("hello"), so the workers import side by side.
        """
        here, there = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=_worker_main,
            args=(there, os.getpid()),
            daemon=True,
            name=f"semgrasp-score-{len(self._handles)}",
        )
        try:
            with _sigint_ignored():  # a disposition exec keeps (a blocked mask it does not)
                proc.start()
        except BaseException:
            here.close()
            raise
        finally:
            there.close()  # the child has its own copy: EOF here when it dies
        return _Handle(proc, here)

    def __exit__(self, *exc) -> None:
        handles, self._handles = self._handles, []
        for h in handles:
            with contextlib.suppress(OSError):
                h.conn.close()
            if h.proc.is_alive():
                with contextlib.suppress(OSError):
                    h.proc.terminate()
        for h in handles:
            if h.proc.pid is not None:
                h.proc.join(timeout=_STOP_S)
                if h.proc.is_alive():  # pragma: no cover - stuck in C code
                    h.proc.kill()
                    h.proc.join(timeout=_STOP_S)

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
        if not self._handles:
            yield from _run_here(self.job, chunks)
        else:
            yield from _run_processes(
                self.job, chunks, self._handles, on_idle=on_idle, restart=self._restart
            )

    def _restart(self) -> _Handle:
        h = self._start()
        self._handles.append(h)
        return h


class _Handle:
    """A worker process, the caller's end of its pipe, and what it is doing."""

    def __init__(self, proc, conn) -> None:
        self.proc = proc
        self.conn = conn
        self.ready = False
        self.stopped = False  # told there is nothing more
        self.chunk: tuple[int, Chunk, list] | None = None  # (cid, chunk, items left)

    def send(self, message) -> bool:
        try:
            self.conn.send(message)
        except (OSError, ValueError):  # it died meanwhile: its sentinel says so next
            return False
        return True

    def send_bytes(self, data: bytes) -> bool:
        try:
            self.conn.send_bytes(data)
        except (OSError, ValueError):
            return False
        return True


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while a child is forked and exec'd: the child starts with it ignored
    (Python keeps an ignored SIGINT ignored), so a Ctrl-C to the process group never
    interrupts a worker's imports. Only the main thread can change it; a Ctrl-C that lands
    in these few milliseconds is lost."""
    import threading

    old = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or old is None:
        yield  # (None: a handler installed outside Python, which could not be put back)
        return
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _run_here(job: Job, chunks: Sequence[Chunk]) -> Iterator[dict[str, Any]]:
    handler = configure_logging(job.log_path)
    worker = Worker(job)
    try:
        for chunk in chunks:
            yield from worker.run(chunk)
    finally:
        worker.close()
        remove_logging(handler)


def _die_with_parent(parent: int) -> None:
    """Have the kernel SIGKILL this process when its parent dies (Linux), and exit now if
    the parent is gone already (it died while this process was importing)."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            pr_set_pdeathsig = 1
            libc.prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            pass
    if os.getppid() != parent:
        os._exit(0)


def _worker_main(conn, parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    _die_with_parent(parent)
    try:
        conn.send(("hello", os.getpid()))
        job = pickle.loads(conn.recv_bytes())  # EOFError: the parent is gone
    except (EOFError, OSError):
        return
    configure_logging(job.log_path)
    worker = Worker(job)
    try:
        conn.send(("ready", os.getpid()))
        while True:
            message = conn.recv()  # EOFError: the parent is gone
            if message[0] == "stop":
                break
            _, cid, chunk = message
            for record in worker.run(chunk):
                conn.send(("record", cid, record))
            conn.send(("done", cid))
    except (EOFError, OSError):
        pass  # the parent is gone (or stopped us): nobody to report to
    finally:
        worker.close()


def _signal_name(exitcode: int | None) -> str:
    if exitcode is None:
        return "still running"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


def _run_processes(
    job: Job,
    chunks: Sequence[Chunk],
    handles: list,
    *,
    on_idle: Callable[[], None] | None = None,
    restart: Callable[[], Any] | None = None,
) -> Iterator[dict[str, Any]]:
    """Hand out ``chunks`` to the workers of ``handles`` and yield their records.

    A worker says "hello" once imported and gets the job; then it asks for a chunk
    ("ready", then "done" after each) and gets the next one, or "stop". A worker that
    dies: its current item is an error record, the rest of its chunk is handed out again,
    and ``restart`` (if given) starts a replacement, at most as many times as there were
    workers.
    """
    todo = deque(enumerate(chunks))
    next_cid = len(chunks)
    restarts = len(handles) if restart is not None else 0
    deaths: list[str] = []
    live = list(handles)
    payload: bytes | None = None

    def hand_out(h) -> None:
        nonlocal on_idle
        if todo:
            cid, chunk = todo.popleft()
            h.chunk = (cid, chunk, list(chunk.items))
            if not h.send(("chunk", cid, chunk)):
                todo.appendleft((cid, chunk))  # its death hands it back
                h.chunk = None
            return
        h.chunk, h.stopped = None, True
        h.send(("stop",))
        if on_idle is not None and any(o.chunk is not None for o in live):
            on_idle()
            on_idle = None

    while todo or any(h.chunk is not None for h in live):
        if todo and all(h.stopped for h in live):
            # Chunks are left (a dead worker's), and every worker alive was told there was
            # nothing more: start one, or record them (never hang).
            if restarts > 0:
                restarts -= 1
                live.append(restart())
            else:
                why = "no scoring worker left (" + "; ".join(deaths) + ")"
                while todo:
                    _, chunk = todo.popleft()
                    yield from _lost(job, chunk, chunk.items, why)
                continue
        by_conn = {h.conn: h for h in live}
        by_sentinel = {h.proc.sentinel: h for h in live}
        for obj in wait([*by_conn, *by_sentinel], timeout=1.0):
            h = by_conn.get(obj) or by_sentinel.get(obj)
            if h not in live:
                continue
            # Messages first: a worker that sent records and then died has them in its
            # pipe still (its sentinel may be ready before they are read).
            try:
                pending = h.conn.poll(0)
            except (EOFError, OSError):
                pending = False
            if not pending and obj in by_conn:
                continue
            message = None
            if pending:
                try:
                    message = h.conn.recv()
                except (EOFError, OSError):
                    message = None
            if message is None:  # its pipe closed or its process ended
                h.proc.join(timeout=_STOP_S)
                live.remove(h)
                if h.stopped and h.chunk is None and h.proc.exitcode == 0:
                    continue
                how = _signal_name(h.proc.exitcode)
                if not h.ready and (h.proc.exitcode or 0) > 0:
                    raise SemGraspError(
                        f"a scoring worker process failed to start ({how}; its own error "
                        "is printed above). Workers are started with 'spawn', which "
                        "re-imports the main script: from a script, call score_grasps "
                        'under `if __name__ == "__main__":`, or pass workers=1'
                    )
                deaths.append(how)
                if h.chunk is not None:
                    _, chunk, left = h.chunk
                    h.chunk = None
                    if left:
                        yield error_record(
                            job,
                            left[0][0],
                            chunk.hand,
                            left[0][1],
                            f"worker process died while scoring it ({how}); rerun the "
                            "command to retry it",
                        )
                        if left[1:]:
                            todo.appendleft((next_cid, chunk._replace(items=tuple(left[1:]))))
                            next_cid += 1
                if todo and restarts > 0:  # a replacement keeps the pool's size
                    restarts -= 1
                    live.append(restart())
                continue
            kind = message[0]
            if kind == "hello":  # imported: now the job (pickled once for every worker)
                if payload is None:
                    payload = pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)
                h.send_bytes(payload)
            elif kind == "ready":
                h.ready = True
                hand_out(h)
            elif kind == "record":
                if h.chunk is not None and h.chunk[2]:
                    h.chunk[2].pop(0)  # records of a chunk arrive in item order
                yield message[2]
            elif kind == "done":
                h.chunk = None
                hand_out(h)


def _lost(job: Job, chunk: Chunk, items, reason: str) -> Iterator[dict[str, Any]]:
    for index, trial in items:
        yield error_record(job, index, chunk.hand, trial, reason)
