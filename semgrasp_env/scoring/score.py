"""``score_grasps``: the success rate of a file of generated grasps, with a report.

The steps: resolve hands and policy (fail fast on a bad choice), read the grasps keeping
the valid ones and recording the rejected entries, check the output folder (a rerun
resumes, a different run is refused), score what is not done yet over the worker pool
(results are written as they come), then write ``summary.json``, the plots, a few
pictures and ``report.md``. Output contract: ``shared/DESIGN.md``, "Scoring output".
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from semgrasp_env import __version__
from semgrasp_env.errors import ConfigError, GraspFileError, SemGraspError
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.grasp_io import load_grasps_partial, read_text
from semgrasp_env.scoring.envs import HAND_ENV_IDS, resolve_hands
from semgrasp_env.scoring.lock import FolderLock
from semgrasp_env.scoring.physical import MetricsConfig
from semgrasp_env.scoring.pictures import pick_for_pictures, render_pictures
from semgrasp_env.scoring.policy import check_policy, resolve_policy
from semgrasp_env.scoring.pool import WorkerPool, default_workers, plan_chunks
from semgrasp_env.scoring.report import plot_all, preload, write_grasp_table, write_report
from semgrasp_env.scoring.results import (
    MAX_ATTEMPTS,
    ResultsError,
    ResultsStore,
    check_manifest,
    os_error_message,
    write_text_atomic,
)
from semgrasp_env.scoring.summary import summarize
from semgrasp_env.scoring.worker import LOG_NAME, Job, error_record

__all__ = ["SUMMARY_NAME", "score_grasps"]

SUMMARY_NAME = "summary.json"


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _sha256_grasps(grasps: Sequence[ReferenceGrasp]) -> str:
    h = hashlib.sha256()
    for g in grasps:
        h.update(json.dumps([g.id, g.object, g.text]).encode())
        for name in ("global_orient", "transl", "hand_pose", "joints"):
            value = getattr(g, name)
            h.update(b"-" if value is None else np.ascontiguousarray(value).tobytes())
    return h.hexdigest()


def _entry_positions(path: Path, n_entries: int) -> list[int]:
    """File positions of the entries, as the loaders number them (.jsonl: line - 1)."""
    if path.suffix.lower() == ".jsonl":
        text = read_text(path)
        return [i for i, line in enumerate(text.splitlines()) if line.strip()]
    return list(range(n_entries))


def _read_grasps(grasps) -> tuple[list[ReferenceGrasp], list[int], list, str, str]:
    """-> (grasps, their entries, rejected entries, content hash, source description)."""
    if grasps is None:
        from semgrasp_env.paths import asset_path

        grasps = asset_path("grasps", "default.npz")
    if isinstance(grasps, (str, os.PathLike)):
        path = Path(grasps).expanduser()
        good, rejected = load_grasps_partial(path)
        bad = {r.entry for r in rejected}
        positions = _entry_positions(path, len(good) + len(rejected))
        entries = [p for p in positions if p not in bad]
        if len(entries) != len(good):  # numbering differs from the loader's: plain order
            entries = list(range(len(good)))
        return good, entries, list(rejected), _sha256_file(path), str(path.resolve())
    good = list(grasps)
    for i, g in enumerate(good):
        if not isinstance(g, ReferenceGrasp):
            raise ConfigError(
                f"grasps[{i}] is a {type(g).__name__}; pass ReferenceGrasp objects or a path"
            )
    ids = [g.id for g in good]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise ConfigError(f"grasp ids must be unique, {dup!r} appears more than once")
    return good, list(range(len(good))), [], _sha256_grasps(good), "<list of ReferenceGrasp>"


def _check_objects(grasps: Sequence[ReferenceGrasp], env_kwargs: Mapping[str, Any]):
    """Load each object once (this also builds the hulls of a new mesh, before the
    workers start); return {object: error message} for those that cannot be used."""
    from semgrasp_env import objects

    broken: dict[str, str] = {}
    for name in sorted({g.object for g in grasps}):
        try:
            objects.load_object(name, mass=env_kwargs.get("object_mass"))
        except SemGraspError as exc:
            broken[name] = f"object {name!r} cannot be used: {exc}"
    return broken


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    write_text_atomic(path, json.dumps(data, indent=2, ensure_ascii=False) + "\n")


def score_grasps(
    grasps: str | os.PathLike | Sequence[ReferenceGrasp] | None,
    out: str | os.PathLike,
    *,
    hand: str | Sequence[str] = "mano",
    policy: str | os.PathLike = "scripted",
    trials: int = 1,
    workers: int | None = None,
    seed: int = 0,
    protocol: str = "semgrasp",
    deterministic: bool = True,
    metrics: bool | MetricsConfig = True,
    pictures: int = 4,
    env_kwargs: Mapping[str, Any] | None = None,
    max_penetration_cm: float | None = None,
    progress: bool = True,
    command: str | None = None,
    backend: str = "local",
    address: str | None = None,
) -> dict[str, Any]:
    """Score grasps by lift success and write ``results.jsonl``, ``summary.json`` and
    ``report.md`` into ``out``.

    Args:
        grasps: A grasp file (``.npz``/``.json``/``.jsonl``), a list of
            :class:`~semgrasp_env.ReferenceGrasp`, or None for the bundled default set.
            Invalid entries of a file are recorded ("rejected") and the others scored.
        out: Output folder. Rerunning with the same folder resumes: what is in its
            ``results.jsonl`` is skipped. A folder holding another run (other grasps,
            policy, protocol, seed or settings) is refused.
        hand: "mano", "shadow", "both", or a sequence of hands.
        policy: "scripted", "mano" / "shadow" (that hand's shipped PPO policy),
            "trained" (each hand's shipped policy), a path to an SB3 PPO ``.zip``, or a
            variant selector ``.pt`` (``semgrasp-env distil``).
        trials: Episodes per grasp and hand; trial k resets with seed ``seed + k``.
        workers: Worker processes (None: every core this process may use; 1: in-process);
            with ``backend="ray"``, Ray tasks at a time (None: every CPU of the cluster).
        seed: Run seed.
        protocol: "semgrasp" (lift 10 cm) or "dgrasp" (the table drops away).
        deterministic: Deterministic actions (``predict(deterministic=...)``).
        metrics: Compute the physical metrics (True, False, or a :class:`MetricsConfig`).
        pictures: Grasps per hand to render (reference and after the lift); 0 for none.
        env_kwargs: More keyword arguments of the lift environments (``object_mass``,
            ``friction``, ``lift_height``, ``slide_threshold``, ``physics``...).
        max_penetration_cm: None (default): success is the lift test's verdict alone
            (DESIGN.md). A number (cm): a held lift also fails, as "penetrating", when the
            grasp as given reaches deeper than this into the object (the MANO-like hand at
            the reference, whichever hand lifts; ``grasp_penetration_cm`` in the records).
            0.5 is the rule of Grasp-as-You-Say (DexGYS): held, and max penetration < 5 mm.
        progress: Show a tqdm progress bar (on stderr).
        command: The command line, quoted in the report.
        backend: "local" (default: this machine's process pool) or "ray" (the chunks as
            Ray tasks on the cluster ``ray.init(address=address)`` reaches, objects and
            policies shipped through Ray's object store;
            :mod:`semgrasp_env.scoring.ray_pool`; ``pip install semgrasp-env[ray]``). The
            results do not depend on it, so a run may be resumed with the other.
        address: The Ray cluster (``"auto"``, ``"ray://HOST:10001"``, ``"HOST:6379"``);
            None starts a local Ray instance for the call. Only with ``backend="ray"``.

    Returns:
        The summary (also written to ``out/summary.json``): see
        :func:`semgrasp_env.scoring.summary.summarize` for its keys; it adds
        ``n_entries`` (entries in the input), ``grasps`` (their source), ``out``,
        ``seconds`` (wall time of this call), ``episodes_run``, ``pictures_error``
        (None, or why pictures could not be rendered), ``plots_error`` (None, or {plot:
        why it is missing}), ``not_retried`` (error lines that reached ``max_attempts``),
        ``max_attempts``, ``stale_lock`` (None, or the holder of a lock left by a run that
        is gone, taken over), ``slide_threshold_m``, ``max_penetration_cm`` and
        ``metrics_settings``. Besides ``summary.json`` and ``report.md`` it writes
        ``grasps.csv`` (every episode, failures first, with its reason) and keeps
        ``run.lock`` (who uses the folder).

    Raises:
        ConfigError: Bad arguments (unknown hand or policy name, trials < 1, ...).
        GraspFileError: The grasp file cannot be read at all.
        AssetError: A shipped policy is not there, or a policy file cannot be loaded.
        ResultsError: ``out`` holds another run's results, another run is using it
            (:class:`~semgrasp_env.scoring.lock.FolderLockedError`, naming it), or it cannot
            be written (read-only, a full disk: the message names the file and the error;
            the results written before are intact and a rerun resumes).
        KeyboardInterrupt: Interrupted; everything finished so far is in
            ``results.jsonl`` and a rerun completes the run.

    Faults: an ``error`` line (an exception while scoring, a worker process that died) is
    retried by a rerun, up to :data:`~semgrasp_env.scoring.results.MAX_ATTEMPTS` attempts;
    the summary's ``not_retried`` counts those that reached it.
    """
    start = time.perf_counter()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**31:
        raise ConfigError(
            f"seed (--seed) must be an integer from 0 to 2**31 - 1 (episodes reset with "
            f"seed + trial), got {seed!r}"
        )
    if int(trials) != trials or trials < 1:
        raise ConfigError(f"trials must be a positive integer, got {trials!r}")
    if workers is not None and (int(workers) != workers or workers < 1):
        raise ConfigError(f"workers must be a positive integer, got {workers!r}")
    if backend not in ("local", "ray"):
        raise ConfigError(f"backend must be 'local' or 'ray', got {backend!r}")
    if address is not None and backend != "ray":
        raise ConfigError("address (--address) is the Ray cluster's: pass backend='ray' with it")
    if backend == "ray":
        from semgrasp_env.scoring.ray_pool import _NO_RAY, ray_available

        if not ray_available():
            raise ConfigError(_NO_RAY)
    if int(pictures) != pictures or pictures < 0:
        raise ConfigError(f"pictures must be a non-negative integer, got {pictures!r}")
    from semgrasp_env.envs.protocol import PROTOCOLS

    if protocol not in PROTOCOLS:
        raise ConfigError(f"unknown protocol {protocol!r}; use one of {PROTOCOLS}")
    env_kwargs = dict(env_kwargs or {})
    for key in ("grasps", "protocol", "render_mode"):
        if key in env_kwargs:
            raise ConfigError(f"env_kwargs must not set {key!r}; it is an argument of its own")
    metrics_config = (
        metrics if isinstance(metrics, MetricsConfig) else (MetricsConfig() if metrics else None)
    )
    if max_penetration_cm is not None:
        if isinstance(max_penetration_cm, bool) or not (
            isinstance(max_penetration_cm, (int, float)) and 0 <= max_penetration_cm < 100
        ):
            raise ConfigError(
                "max_penetration_cm (--max-penetration) must be a depth in cm, >= 0 (e.g. "
                f"0.5), or None for the lift verdict alone; got {max_penetration_cm!r}"
            )
        max_penetration_cm = float(max_penetration_cm)
    hands = resolve_hands(hand)
    policy_name = str(policy)
    sources = {h: resolve_policy(policy, h) for h in hands}
    for h, src in sources.items():
        check_policy(src, f"policy {policy_name!r} ({h})")

    good, entries, rejected, digest, source = _read_grasps(grasps)
    if not good and not rejected:
        raise GraspFileError(f"{source}: holds no grasps")

    out_dir = Path(out).expanduser()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ResultsError(
            f"cannot create the output folder {os_error_message(exc, out_dir)}"
        ) from None
    lock = FolderLock.acquire(out_dir, command)
    try:
        return _score_locked(
            start, lock, out_dir, good, entries, rejected, digest, source, hands, policy_name,
            sources, trials, workers, seed, protocol, deterministic, metrics_config, pictures,
            env_kwargs, max_penetration_cm, progress, command, backend, address,
        )  # fmt: skip
    finally:
        lock.release()


def _score_locked(
    start, lock, out_dir, good, entries, rejected, digest, source, hands, policy_name,
    sources, trials, workers, seed, protocol, deterministic, metrics_config, pictures,
    env_kwargs, max_penetration_cm, progress, command, backend="local", address=None,
) -> dict[str, Any]:  # fmt: skip
    """The run, once its folder is locked (see :func:`score_grasps`)."""
    store = ResultsStore.open(out_dir)
    preloading = threading.Thread(target=preload, name="semgrasp-preload", daemon=True)
    try:
        check_manifest(
            out_dir,
            {
                "grasps_sha256": digest,
                "policy": policy_name,
                "protocol": protocol,
                "seed": int(seed),
                "deterministic": bool(deterministic),
                "metrics": None if metrics_config is None else dataclasses.asdict(metrics_config),
                "env_kwargs": {k: repr(v) for k, v in sorted(env_kwargs.items())},
                "max_penetration_cm": max_penetration_cm,
                "version": __version__,
                # The dynamics the verdicts were made under (a version bump changes them).
                "env_ids": {h: HAND_ENV_IDS[h] for h in sorted(hands)},
            },
        )
        job = Job(
            grasps=tuple(good),
            entries=tuple(entries),
            policy=policy_name,
            sources=sources,
            protocol=protocol,
            seed=int(seed),
            deterministic=bool(deterministic),
            metrics=metrics_config,
            env_kwargs=env_kwargs,
            log_path=str(out_dir / LOG_NAME),
            max_penetration_cm=max_penetration_cm,
        )
        # Rejected entries: one batch (one write per MB, one sync), not a sync per line.
        store.extend(
            {
                "id": r.id if r.id is not None else f"entry{r.entry}",
                "entry": r.entry,
                "hand": h,
                "policy": policy_name,
                "protocol": protocol,
                "status": "rejected",
                "success": False,
                "failure": f"invalid: {r.reason}",
                "seconds": 0.0,
            }
            for r in rejected
            for h in hands
        )
        done = store.finished()  # error lines with attempts left are run again
        todo = [
            (i, h, k)
            for h in hands
            for i, g in enumerate(good)
            for k in range(trials)
            if (g.id, h, k) not in done
        ]
        # Workers start (importing takes them ~1 s) while the objects are checked here;
        # they get no chunk before the check, which also builds a new mesh's hulls once.
        if backend == "ray" and todo:
            from semgrasp_env.scoring.ray_pool import RayPool

            pool_of_run = RayPool(job, workers, address, limit=len(todo))
        else:
            pool_of_run = WorkerPool(job, max(1, min(workers or default_workers(), len(todo))))
        with pool_of_run as pool:
            broken = _check_objects([good[i] for i, _, _ in todo], env_kwargs) if todo else {}
            store.extend(
                error_record(job, i, h, k, broken[good[i].object])
                for i, h, k in todo
                if good[i].object in broken
            )
            todo = [(i, h, k) for i, h, k in todo if good[i].object not in broken]
            chunks = plan_chunks(job, todo, pool.workers)
            total = len(hands) * len(good) * trials
            # The first worker to run out of chunks frees a core: import matplotlib for
            # the plots there, in a thread, while the others finish.
            ran = _run(pool, chunks, store, total, progress, on_idle=preloading.start)
        records = store.records()
        exhausted = store.exhausted()
    finally:
        store.close()

    threshold = float(env_kwargs.get("slide_threshold", 0.04))
    extra = {
        "n_entries": len(good) + len(rejected),
        "grasps": source,
        "out": str(out_dir.resolve()),
        "slide_threshold_m": threshold,
        "max_penetration_cm": max_penetration_cm,
        "metrics_settings": None if metrics_config is None else dataclasses.asdict(metrics_config),
        "episodes_run": ran,
        "seconds": None,
        "pictures_error": None,
        "plots_error": None,
        "not_retried": len(exhausted),
        "max_attempts": MAX_ATTEMPTS,
        "stale_lock": lock.stale,
    }
    summary = summarize(
        records,
        hands=hands,
        policy=policy_name,
        protocol=protocol,
        seed=int(seed),
        trials=trials,
        extra=extra,
    )
    summary["seconds"] = time.perf_counter() - start
    try:
        _write_outputs(
            out_dir, summary, records, good, hands, sources, preloading, threshold, pictures,
            protocol, seed, deterministic, env_kwargs, max_penetration_cm, command, start,
        )  # fmt: skip
    except ResultsError as exc:  # a full disk: the results are whole, the rest can wait
        raise ResultsError(
            f"{exc}; results.jsonl is complete ({len(records)} lines): free some space and "
            "rerun the same command to write the summary and the report"
        ) from None
    return summary


def _write_outputs(
    out_dir, summary, records, good, hands, sources, preloading, threshold, pictures,
    protocol, seed, deterministic, env_kwargs, max_penetration_cm, command, start,
) -> None:  # fmt: skip
    """summary.json, the plots, the pictures, grasps.csv and report.md (then summary.json
    again, with the timing and what the pictures and plots said)."""
    _write_json(out_dir / SUMMARY_NAME, summary)

    if preloading.ident is not None:  # started: let it finish
        preloading.join()
    failed: dict[str, str] = {}
    plots = plot_all(records, summary, out_dir, threshold_m=threshold, failed=failed)
    if failed:
        summary["plots_error"] = failed
    shown, note = [], None
    if pictures:
        try:
            for h in hands:
                chosen = pick_for_pictures(records, h, pictures)
                shown += render_pictures(
                    good,
                    chosen,
                    h,
                    sources[h],
                    out_dir,
                    protocol=protocol,
                    seed=int(seed),
                    deterministic=deterministic,
                    env_kwargs=env_kwargs,
                )
        except OSError as exc:  # a full disk: the numbers stand without pictures
            summary["pictures_error"] = os_error_message(exc)
            note = f"Pictures could not be written ({summary['pictures_error']})."
        except Exception as exc:  # no OpenGL backend: the numbers stand without pictures
            summary["pictures_error"] = f"{type(exc).__name__}: {exc}"
            note = (
                f"Pictures could not be rendered ({summary['pictures_error']}). On a machine "
                "without a display set MUJOCO_GL=osmesa (or egl) and rerun the command."
            )
    summary["seconds"] = time.perf_counter() - start
    write_grasp_table(out_dir, records, shown, max_penetration_cm)
    write_report(
        out_dir,
        summary,
        plots,
        shown,
        pictures_note=note,
        command=command,
        records=records,
        plots_failed=failed,
    )
    _write_json(out_dir / SUMMARY_NAME, summary)


def _run(pool, chunks, store, total, progress, on_idle=None) -> int:
    from tqdm.auto import tqdm

    todo = sum(len(c.items) for c in chunks)
    ran = 0
    bar = tqdm(
        total=total,
        initial=total - todo,
        desc="scoring",
        unit="ep",
        disable=not progress,
        dynamic_ncols=True,
    )
    held = n = 0
    try:
        for record in pool.run(chunks, on_idle=on_idle):
            store.append(record)
            ran += 1
            if record["status"] == "scored":
                n += 1
                held += bool(record["success"])
            if n:
                bar.set_postfix_str(f"held {held}/{n} ({100 * held / n:.0f} %)", refresh=False)
            bar.update(1)
    finally:
        bar.close()
    return ran
