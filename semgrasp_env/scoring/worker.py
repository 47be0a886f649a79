"""Scoring chunks of grasps inside one process: environments, policies, metrics, records.

A :class:`Job` is everything a worker needs (picklable, sent once); a :class:`Chunk` is a
run of (grasp, trial) items of one hand and one object, so a worker builds one lift
environment per object and its MuJoCo models compile once per object. Every item yields
exactly one result record: "scored", or "error" with the exception in ``failure`` (the
traceback goes to the run's log), so a failing grasp never stops a run.
"""

from __future__ import annotations

import dataclasses
import logging
import time
import traceback
from collections.abc import Iterator, Mapping
from typing import Any, NamedTuple

from semgrasp_env._threads import torch_threads
from semgrasp_env.errors import ConfigError
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.scoring.envs import make_env
from semgrasp_env.scoring.episode import run_episode
from semgrasp_env.scoring.physical import MetricsConfig, PhysicalMetrics, PhysicalProbe
from semgrasp_env.scoring.policy import PolicySource, load_policy

__all__ = ["LOG_NAME", "Chunk", "Job", "Worker", "base_record", "configure_logging"]

#: Log file of a run (MuJoCo warnings, tracebacks of errors), in the output folder.
LOG_NAME = "score.log"

logger = logging.getLogger("semgrasp_env.scoring")


@dataclasses.dataclass(frozen=True)
class Job:
    """What every worker of a run shares.

    Attributes:
        grasps: The valid grasps of the input.
        entries: File position of each grasp.
        policy: The policy as given (name or path), for the records.
        sources: Resolved policy per hand.
        protocol: "semgrasp" or "dgrasp".
        seed: Run seed; trial k resets its episode with ``seed + k``.
        deterministic: Passed to the policy's ``predict``.
        metrics: Physical-metric settings, or None to skip them.
        env_kwargs: Extra keyword arguments of the environments (object_mass, physics...).
        log_path: Where workers log MuJoCo warnings and tracebacks (None: not at all).
        max_penetration_cm: If set, a lift that held fails ("penetrating") when the grasp
            as given is deeper than this inside the object: the MANO-like hand at the
            reference, whichever hand lifts (cm).
    """

    grasps: tuple[ReferenceGrasp, ...]
    entries: tuple[int, ...]
    policy: str
    sources: Mapping[str, PolicySource]
    protocol: str = "semgrasp"
    seed: int = 0
    deterministic: bool = True
    metrics: MetricsConfig | None = dataclasses.field(default_factory=MetricsConfig)
    env_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    log_path: str | None = None
    max_penetration_cm: float | None = None


class Chunk(NamedTuple):
    """A run of items of one hand and one object: ``items`` are (grasp index, trial)."""

    hand: str
    object: str
    items: tuple[tuple[int, int], ...]


def base_record(job: Job, index: int, hand: str, trial: int) -> dict[str, Any]:
    """The identifying fields of the record of grasp ``index``, ``hand``, ``trial``."""
    g = job.grasps[index]
    return {
        "id": g.id,
        "entry": job.entries[index],
        "object": g.object,
        "text": g.text,
        "hand": hand,
        "policy": job.policy,
        "protocol": job.protocol,
        "trial": trial,
        "seed": job.seed + trial,
    }


def error_record(job: Job, index: int, hand: str, trial: int, message: str) -> dict[str, Any]:
    """A record of an item that could not be scored (``status`` "error")."""
    return {
        **base_record(job, index, hand, trial),
        "status": "error",
        "success": False,
        "failure": f"error: {message}",
        "seconds": 0.0,
    }


_LOGGERS = ("semgrasp_env.mujoco", "semgrasp_env.scoring")


class _LogRoute(NamedTuple):
    handler: logging.Handler
    previous: tuple[tuple[bool, int], ...]  # (propagate, level) of each logger before


class _LogFile(logging.FileHandler):
    """A log file that never disturbs the run: a write that fails (a full disk, a
    read-only folder) drops the message instead of printing a traceback."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            super().emit(record)  # opens the file on the first message
        except OSError:
            pass

    def handleError(self, record: logging.LogRecord) -> None:
        pass


def configure_logging(log_path: str | None) -> _LogRoute | None:
    """Send MuJoCo warnings and scoring tracebacks to ``log_path`` (not the terminal).

    The file is opened on the first message; if it cannot be written the messages are
    dropped (the results matter, the log is a help)."""
    if log_path is None:
        return None
    handler = _LogFile(log_path, encoding="utf-8", delay=True)
    handler.setFormatter(logging.Formatter("%(asctime)s %(process)d %(name)s: %(message)s"))
    previous = []
    for name in _LOGGERS:
        log = logging.getLogger(name)
        previous.append((log.propagate, log.level))
        log.addHandler(handler)
        log.propagate = False
        log.setLevel(logging.INFO)
    return _LogRoute(handler, tuple(previous))


def remove_logging(route: _LogRoute | None) -> None:
    """Undo :func:`configure_logging`."""
    if route is None:
        return
    for name, (propagate, level) in zip(_LOGGERS, route.previous, strict=True):
        log = logging.getLogger(name)
        log.removeHandler(route.handler)
        log.propagate = propagate
        log.setLevel(level)
    route.handler.close()


class _Slot(NamedTuple):
    object: str
    env: Any
    local: dict[int, int]  # grasp index in the job -> index in the env
    policy: Any
    probe: PhysicalProbe | None
    given: PhysicalProbe | None  # the MANO-like hand at the grasp given (penetration rule)


class Worker:
    """Scores chunks; keeps the environment of the last object per hand.

    Args:
        job: The run's shared settings and grasps.
    """

    def __init__(self, job: Job) -> None:
        self.job = job
        self._slots: dict[str, _Slot] = {}
        self._metrics: dict[tuple[str, int], PhysicalMetrics] = {}
        self._given: dict[int, float] = {}  # grasp index -> penetration as given (cm)

    def _slot(self, hand: str, obj: str) -> _Slot:
        slot = self._slots.get(hand)
        if slot is not None and slot.object == obj:
            return slot
        if slot is not None:
            _close(slot)
            del self._slots[hand]
        job = self.job
        indices = [i for i, g in enumerate(job.grasps) if g.object == obj]
        grasps = [job.grasps[i] for i in indices]
        env = make_env(hand, grasps, protocol=job.protocol, env_kwargs=job.env_kwargs)
        given = None
        try:
            policy = load_policy(job.sources[hand], env)
            probe = PhysicalProbe(env, job.metrics) if job.metrics is not None else None
            if job.max_penetration_cm is not None:
                # The grasp as given is a MANO grasp: measure it with the MANO-like hand.
                if hand == "mano":
                    given = probe or PhysicalProbe(env)
                else:
                    given = PhysicalProbe(make_env("mano", grasps))
        except BaseException:
            env.close()
            raise
        slot = _Slot(obj, env, {g: k for k, g in enumerate(indices)}, policy, probe, given)
        self._slots[hand] = slot
        return slot

    def run(self, chunk: Chunk) -> Iterator[dict[str, Any]]:
        """Yield one record per item of ``chunk``, in order."""
        job = self.job
        try:
            slot = self._slot(chunk.hand, chunk.object)
        except Exception as exc:
            logger.error(
                "setting up %s / %s failed:\n%s", chunk.hand, chunk.object, traceback.format_exc()
            )
            for index, trial in chunk.items:
                yield error_record(job, index, chunk.hand, trial, _message(exc))
            return
        for index, trial in chunk.items:
            yield self._score(slot, chunk.hand, index, trial)

    def _score(self, slot: _Slot, hand: str, index: int, trial: int) -> dict[str, Any]:
        job = self.job
        start = time.perf_counter()
        try:
            local = slot.local[index]
            # One torch thread for the policy's small network (several are slower beside
            # any other work), and the caller's count back after (in-process runs).
            with torch_threads(1):
                result = run_episode(
                    slot.env, slot.policy, local, job.seed + trial, deterministic=job.deterministic
                )
            metrics = None
            if slot.probe is not None:
                key = (hand, index)
                if key not in self._metrics:
                    # The displacement of the grasp as the scripted close forms it (the same
                    # for every trial, policy and worker): a scripted episode has just made
                    # it; otherwise the probe runs that close itself.
                    scripted = job.sources[hand].kind == "scripted" and job.deterministic
                    release = slot.env.unwrapped.release_state if scripted else None
                    self._metrics[key] = slot.probe.measure(local, release=release)
                metrics = self._metrics[key]
            given = None
            if slot.given is not None:
                if job.grasps[index].form != "mano":
                    raise ConfigError(
                        "max_penetration_cm measures the grasp as given with the MANO-like "
                        "hand, which needs MANO parameters; this grasp has only keypoints "
                        "(score it without --max-penetration)"
                    )
                if index not in self._given:
                    # The MANO hand's metrics already hold it; else measure it alone.
                    mano = hand == "mano" and metrics is not None
                    self._given[index] = (
                        metrics.penetration_cm if mano else slot.given.penetration_cm(local)
                    )
                given = self._given[index]
        except Exception as exc:
            logger.error(
                "grasp %r (%s, trial %d) failed:\n%s",
                job.grasps[index].id,
                hand,
                trial,
                traceback.format_exc(),
            )
            return error_record(job, index, hand, trial, _message(exc))
        record = {
            **base_record(job, index, hand, trial),
            "status": "scored",
            "success": result.success,
            "lift_m": result.lift_m,
            "max_slide_m": result.max_slide_m,
            "failure": result.failure,
            "seconds": time.perf_counter() - start,
            "reference_residual_m": result.reference_residual_m,
            "formation_error_m": result.formation_error_m,
            "failure_phase": result.failure_phase,
            "failure_s": result.failure_s,
            "contacts_at_release": _listed(result.contacts_at_release),
            "contacts_lost": _listed(result.contacts_lost),
        }
        if metrics is not None:
            record.update(metrics._asdict())
        if given is not None:
            record["grasp_penetration_cm"] = given
            if result.success and given > job.max_penetration_cm:
                record["success"], record["failure"] = False, "penetrating"
        return record

    def close(self) -> None:
        """Close every environment (and its renderer)."""
        for slot in self._slots.values():
            _close(slot)
        self._slots.clear()


def _close(slot: _Slot) -> None:
    slot.env.close()
    if slot.given is not None and slot.given.env is not slot.env.unwrapped:
        slot.given.env.close()


def _listed(digits) -> list[str] | None:
    return None if digits is None else list(digits)


def _message(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    first = text[0] if text else ""
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__
