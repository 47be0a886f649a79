"""Scoring on a Ray cluster: the chunks of a run as Ray tasks (``score --backend ray``).

:class:`RayPool` has :class:`~semgrasp_env.scoring.pool.WorkerPool`'s interface: entering
connects to a cluster (``ray.init(address=...)``; without an address it starts a local
one on this machine and stops it on leaving), :meth:`RayPool.run` yields the records of
the chunks (:func:`~semgrasp_env.scoring.pool.plan_chunks`: one hand and object each, so a
task compiles one scene) as their tasks finish, and the caller writes them to
``results.jsonl`` as with the local pool: the same contract, resume, ``run.json`` pinning,
summary and report.

What travels with the work (a worker on another machine has no ``$SEMGRASP_ENV_DATA``
and no copy of the caller's files): :func:`pack` reads, once, the files of every object
the run uses that is not bundled with the package (a registered object's folder: its
mesh, ``hulls.npz`` and ``meta.json``; a mesh path: the file and the hulls this machine
decomposed, as a registered object) and of each hand's PPO policy; the
:class:`Shipment` goes into Ray's object store once (``ray.put``), every node fetches it
once, and a task writes it, content-addressed, under the node's temporary folder before
it scores (:func:`unpack`). Nothing is decomposed twice.

Faults:

- A worker process killed mid-chunk: the task returns the chunk's records only when the
  chunk is done, so Ray retries it (``max_retries``, system failures only) and every item
  is scored and written exactly once. A chunk whose retries are spent becomes ``error``
  records (a rerun retries them, as for the local pool).
- The caller dies (``kill -9``): ``results.jsonl`` holds what was written; a rerun
  resumes. A cluster this call started goes with it (Ray's own process reaper); on an
  existing cluster the tasks of a dead driver are cancelled by Ray.
- Ctrl-C: the caller's alone (the tasks ignore SIGINT, as the local pool's workers do):
  a local instance this call started is stopped (which ends its tasks), the pending tasks
  on a cluster that outlives the call are cancelled, and the results so far are kept.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import tempfile
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from semgrasp_env.errors import ConfigError
from semgrasp_env.scoring.worker import Chunk, Job, error_record

__all__ = ["MAX_RETRIES", "RayPool", "Shipment", "pack", "ray_available", "unpack"]

#: How often Ray reruns a chunk whose worker process died.
MAX_RETRIES = 3

#: The error of a Ray backend that Ray is not installed for.
_NO_RAY = (
    "the ray backend needs Ray: pip install 'semgrasp-env[ray]' (or score with the local "
    "pool: --backend local)"
)


def ray_available() -> bool:
    """Whether Ray can be imported here."""
    import importlib.util

    return importlib.util.find_spec("ray") is not None


class Shipment(NamedTuple):
    """The files a run's workers need and may not have: objects and policies.

    Attributes:
        digest: SHA-256 of everything below (names the folder the files are written to).
        objects: Object as the grasps name it -> (name on the worker, {file: bytes}) of
            its registered-object folder.
        policies: Hand -> (model file, {file: bytes}) of its PPO policy (paths relative
            to the policy's folder).
    """

    digest: str
    objects: Mapping[str, tuple[str, Mapping[str, bytes]]]
    policies: Mapping[str, tuple[str, Mapping[str, bytes]]]


def _object_files(name: str) -> tuple[str, dict[str, bytes]]:
    """The worker-side name and folder files of a registered object or a mesh path."""
    from semgrasp_env.objects import (
        DecompositionConfig,
        decompose,
        is_mesh_path,
        object_info,
        read_mesh,
        save_hulls,
    )

    if not is_mesh_path(name):
        folder = Path(object_info(name)["folder"])
        return name, {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}
    path = Path(name).expanduser()
    data = path.read_bytes()
    alias = "mesh-" + hashlib.sha256(data).hexdigest()[:16]
    mesh_file = "mesh" + path.suffix.lower()
    # The hulls this machine made (cached, so no CoACD here), keyed on the mesh as read.
    hulls = decompose(read_mesh(path), DecompositionConfig(), progress=False, label=path.name)
    with tempfile.TemporaryDirectory() as tmp:
        save_hulls(Path(tmp) / "hulls.npz", hulls)
        hull_bytes = (Path(tmp) / "hulls.npz").read_bytes()
    meta = {"name": path.stem, "mesh": mesh_file, "source": str(path),
            "hulls": {"file": "hulls.npz", "count": len(hulls.hulls), **hulls.params}}  # fmt: skip
    return alias, {
        mesh_file: data,
        "hulls.npz": hull_bytes,
        "meta.json": json.dumps(meta, indent=2).encode(),
    }


def _policy_files(model: Path) -> tuple[str, dict[str, bytes]]:
    """The files ``policies.load(model)`` reads, relative to the model's grandparent."""
    from semgrasp_env.policies import layout

    root = model.parent.parent
    files = {p.relative_to(root).as_posix(): p.read_bytes()
             for p in layout.policy_files(model).existing()}  # fmt: skip
    return model.relative_to(root).as_posix(), files


def pack(job: Job, objects: Sequence[str]) -> Shipment:
    """Read the files of ``objects`` (those of the run's chunks) that are not bundled, and
    of the job's PPO policies, into a :class:`Shipment`."""
    from semgrasp_env.objects.registry import bundled_names

    bundled = set(bundled_names())
    shipped_objects = {o: _object_files(o) for o in sorted(set(objects)) if o not in bundled}
    shipped_policies = {
        hand: _policy_files(Path(src.model))
        for hand, src in sorted(job.sources.items())
        if src.kind != "scripted" and src.model is not None
    }
    h = hashlib.sha256()
    for group in (shipped_objects, shipped_policies):
        for key, (name, files) in sorted(group.items()):
            h.update(f"{key}\0{name}\0".encode())
            for file, data in sorted(files.items()):
                h.update(f"{file}\0{len(data)}\0".encode())
                h.update(data)
    return Shipment(h.hexdigest(), shipped_objects, shipped_policies)


def _write(root: Path, files: Mapping[str, bytes]) -> None:
    """Write ``files`` under ``root`` unless there already (atomically: tasks of one node
    may unpack the same shipment side by side)."""
    for name, data in files.items():
        target = root / name
        if target.is_file() and target.stat().st_size == len(data):
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.")
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, target)


def unpack(shipment: Shipment, job: Job, root: Path | None = None) -> Job:
    """Write a shipment's files on this node and return the job as this node runs it.

    The objects become registered objects of a data folder of this shipment
    (``$SEMGRASP_ENV_DATA`` of this process is set to it), the policies files of their
    own; the returned job's grasps name the objects as written, its sources the policies.
    """
    from semgrasp_env.policies import layout
    from semgrasp_env.scoring.policy import PolicySource

    root = root or Path(tempfile.gettempdir()) / "semgrasp-env-ray" / shipment.digest[:32]
    for alias, files in shipment.objects.values():
        _write(root / "data" / "objects" / alias, files)
    os.environ["SEMGRASP_ENV_DATA"] = str(root / "data")
    sources = dict(job.sources)
    for hand, (model, files) in shipment.policies.items():
        folder = root / "policies" / hand
        _write(folder, files)
        local = folder / model
        stats = layout.checkpoint_stats(local)
        kind = job.sources[hand].kind  # "sb3" or "selector"
        sources[hand] = PolicySource(kind, local, stats if stats.is_file() else None)
    aliases = {o: alias for o, (alias, _) in shipment.objects.items()}
    grasps = tuple(
        dataclasses.replace(g, object=aliases[g.object]) if g.object in aliases else g
        for g in job.grasps
    )
    return dataclasses.replace(job, grasps=grasps, sources=sources)


# The run this process last scored for: (run token, its Worker, its log route).
_CURRENT: list = []


def _worker_for(token: str, job: Job, shipment: Shipment):
    """This process's Worker of run ``token``, set up (files unpacked, logging routed) at
    its first task and kept between its tasks, as a local worker process keeps its one:
    consecutive chunks of one object reuse the environment."""
    from semgrasp_env.scoring.worker import Worker, configure_logging, remove_logging

    if _CURRENT and _CURRENT[0][0] == token:
        return _CURRENT[0][1]
    while _CURRENT:
        _, worker, route = _CURRENT.pop()
        worker.close()
        remove_logging(route)
    route = configure_logging(job.log_path if Path(job.log_path or "").parent.is_dir() else None)
    worker = Worker(unpack(shipment, job))
    _CURRENT.append((token, worker, route))
    return worker


def _ignore_sigint() -> None:
    """The terminal's Ctrl-C is the caller's to handle (as for the local pool's workers):
    a worker that also took it would fail its task while the caller leaves the cluster."""
    import signal

    with contextlib.suppress(ValueError):  # not the main thread: nothing to do
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def warm_up() -> int:
    """Import what scoring needs (a Ray worker process's first task, while the caller
    still prepares the chunks); return the process id."""
    import importlib

    _ignore_sigint()

    for module in ("semgrasp_env.envs", "semgrasp_env.scoring.worker"):  # MuJoCo, Gymnasium
        importlib.import_module(module)
    return os.getpid()


def score_chunk(token: str, job: Job, shipment: Shipment, chunk: Chunk) -> list[dict[str, Any]]:
    """Score one chunk on this node (the body of a Ray task): every record at once."""
    _ignore_sigint()
    worker = _worker_for(token, job, shipment)
    shipped = shipment.objects.get(chunk.object)
    local = chunk if shipped is None else chunk._replace(object=shipped[0])
    records = list(worker.run(local))
    for record in records:  # the name the caller knows
        record["object"] = chunk.object
    return records


class RayPool:
    """The tasks of one run on a Ray cluster (see the module docstring).

    Args:
        job: The run.
        workers: Tasks at a time (None: every CPU of the cluster).
        address: The cluster (``ray.init(address=...)``: "auto", "ray://host:10001",
            "host:6379"); None starts a local one on this machine (stopped on leaving).
        limit: At most this many workers (the items to score).
    """

    def __init__(
        self, job: Job, workers: int | None, address: str | None = None, *, limit: int = 1
    ) -> None:
        if not ray_available():
            raise ConfigError(_NO_RAY)
        self.job = job
        self.address = address
        self._requested = workers
        self._limit = max(1, int(limit))
        self.workers = 1
        self._started = False

    def __enter__(self) -> RayPool:
        import ray

        if not ray.is_initialized():
            try:
                ray.init(
                    address=self.address,
                    include_dashboard=False,
                    log_to_driver=False,
                    configure_logging=False,
                )
            except (ConnectionError, ValueError, RuntimeError) as exc:
                where = self.address or "a local cluster"
                raise ConfigError(f"cannot start or reach Ray at {where}: {exc}") from None
            self._started = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = max(1, min(self._requested or cpus, self._limit))
        # Worker processes import the package while the caller checks the objects (the
        # tasks run whether or not their results are kept).
        warm = ray.remote(num_cpus=1)(warm_up)
        for _ in range(self.workers):
            warm.remote()
        return self

    def __exit__(self, *exc) -> None:
        if self._started:
            import ray

            ray.shutdown()
            self._started = False

    def run(
        self, chunks: Sequence[Chunk], on_idle: Callable[[], None] | None = None
    ) -> Iterator[dict[str, Any]]:
        """Yield the record of every item of ``chunks`` as their tasks finish.

        Args:
            chunks: The chunks to run.
            on_idle: Called once, in this process, when fewer tasks than workers are left:
                a core of this machine may be free.
        """
        if not chunks:
            return
        import ray

        job = self.job
        shipment = pack(job, [c.object for c in chunks])
        remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(score_chunk)
        token = uuid.uuid4().hex
        job_ref, shipment_ref = ray.put(job), ray.put(shipment)
        queue = list(reversed(chunks))  # popped from the end: in plan order
        running: dict[Any, Chunk] = {}
        try:
            while queue or running:
                while queue and len(running) < self.workers:
                    chunk = queue.pop()
                    running[remote.remote(token, job_ref, shipment_ref, chunk)] = chunk
                if on_idle is not None and not queue and len(running) < self.workers:
                    on_idle()
                    on_idle = None
                ready, _ = ray.wait(list(running), num_returns=1, timeout=1.0)
                for ref in ready:
                    chunk = running.pop(ref)
                    try:
                        records = ray.get(ref)
                    except Exception as exc:  # retries spent, or the task itself failed
                        why = f"Ray task failed ({type(exc).__name__}: {_last_line(exc)})"
                        records = [
                            error_record(job, i, chunk.hand, t, f"{why}; rerun to retry it")
                            for i, t in chunk.items
                        ]
                    yield from records
        finally:
            # Tasks left (Ctrl-C, or the caller stopped reading). On an instance this pool
            # started, leaving it (__exit__) ends them; cancelling them first races with
            # their replies and can crash the driver's core worker (Ray 2.61: "Check
            # failed: ... Tried to complete task that was not pending", seen in 1 of ~10
            # Ctrl-Cs on a loaded machine; force=True did it more often). On a cluster
            # that outlives this call, ask Ray to cancel them.
            if not self._started:
                for ref in running:
                    with contextlib.suppress(Exception):
                        ray.cancel(ref, force=False)


def _last_line(exc: BaseException) -> str:
    """The last line of an exception's text (Ray's errors end with the cause)."""
    lines = str(exc).strip().splitlines()
    return lines[-1][:200] if lines else ""
