"""The results store: ``results.jsonl`` written line by line, resumable, crash-safe.

One JSON object per line: one line per grasp, hand and trial (:data:`RECORD_FIELDS`), plus
one line per hand for each entry of the grasp file that could not be scored (``status``
"rejected"). Each line is written with a single ``write`` on a file opened for appending
as soon as it is known (so a process killed at any moment, Ctrl-C or ``kill -9``, leaves
every earlier line intact; at worst the line being written is torn, and
:meth:`ResultsStore.open` cuts such a tail off before appending), and the file is synced
to disk at most once a second and when the store closes (a batch of lines, e.g. the
rejected entries of a file, is one write and one sync).

A rerun reads the lines back and skips every (grasp, hand, trial) already scored or
rejected. An ``error`` line (an exception, a worker process that died) is retried by the
next run, up to :data:`MAX_ATTEMPTS` attempts in all (its ``attempts`` field counts them);
the retry's line supersedes it, and the file is rewritten (atomically) without
superseded lines when the store closes or is next opened, so it holds one line per
(grasp, hand, trial).

A write that fails (a full disk, a read-only folder) raises :class:`ResultsError` naming
the file and the error; the lines written before stay intact (a partly written line is
cut off again at once, or at the next open).

``run.json`` beside it pins what the results mean (grasp file content, policy, protocol,
seed, environment settings, package version); a rerun with other settings in the same
folder is refused instead of mixing incomparable results.
"""

from __future__ import annotations

import errno
import json
import math
import os
import time
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from semgrasp_env.errors import SemGraspError

__all__ = [
    "MANIFEST_NAME",
    "MAX_ATTEMPTS",
    "RECORD_FIELDS",
    "RESULTS_NAME",
    "STATUSES",
    "ResultsError",
    "ResultsStore",
    "check_manifest",
    "os_error_message",
    "record_key",
    "write_text_atomic",
]

RESULTS_NAME = "results.jsonl"
MANIFEST_NAME = "run.json"

#: Fields of every line, in the order they are written. Lengths in metres unless the name
#: says otherwise (``_cm``, ``_cm3``); ``seconds`` is the wall time of the item (the
#: episode, plus the physical metrics on a grasp's first trial in a worker).
RECORD_FIELDS = (
    "id",  # grasp id (for a rejected entry without a readable id: "entry<N>")
    "entry",  # position of the grasp in its file (0-based)
    "object",
    "text",
    "hand",
    "policy",
    "protocol",
    "trial",  # 0..K-1 (None for a rejected entry)
    "seed",  # episode seed: run seed + trial
    "status",  # "scored" | "rejected" | "error"
    "success",
    "lift_m",
    "max_slide_m",
    "failure",  # None, a lift failure ("slid", "unstable", ...), or why it was not scored
    "seconds",
    "reference_residual_m",
    "formation_error_m",  # mean keypoint distance from the reference when the close ends
    "penetration_cm",
    "intersection_cm3",
    "displacement_cm",
    "grasp_penetration_cm",  # the grasp as given (MANO-like hand), with --max-penetration
    "failure_phase",  # phase of the protocol when a failed episode ended ("lift", ...)
    "failure_s",  # when it ended, seconds after the object's release (None: not released)
    "contacts_at_release",  # digits touching the object at release ("thumb", "index"...)
    "contacts_lost",  # of those, the digits not touching it when the episode ended
    "attempts",  # runs of this item so far (an error line is retried up to MAX_ATTEMPTS)
)

#: Runs of an item that keeps ending in an ``error`` line before reruns stop retrying it.
MAX_ATTEMPTS = 3

#: The store syncs the file to disk at most this often while appending (s).
SYNC_INTERVAL_S = 1.0

#: Bytes per ``write`` when a batch of lines is written.
_BATCH_BYTES = 1 << 20

#: Values of ``status``: scored by the lift test, rejected by validation (malformed entry,
#: unknown object), or an error while scoring (the message is in ``failure``).
STATUSES = ("scored", "rejected", "error")


class ResultsError(SemGraspError):
    """The output folder cannot be used (another run's results, another run in progress,
    not writable, a full disk)."""


def os_error_message(exc: OSError, path: str | os.PathLike | None = None) -> str:
    """One line for an OSError: the path, the error's meaning and its errno name, e.g.
    ``"out/results.jsonl: No space left on device (ENOSPC)"``."""
    where = path if path is not None else exc.filename
    meaning = exc.strerror or (os.strerror(exc.errno) if exc.errno else str(exc))
    name = errno.errorcode.get(exc.errno or -1)
    text = f"{meaning} ({name})" if name else meaning or type(exc).__name__
    return f"{where}: {text}" if where is not None else text


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename: the old file
    stays whole if writing fails.

    Raises:
        ResultsError: Writing failed (the message names the file and the error).
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise ResultsError(f"cannot write {os_error_message(exc, path)}") from None


def record_key(record: Mapping[str, Any]) -> tuple:
    """Identity of a line: what a rerun skips. Rejected entries are keyed by file position."""
    if record.get("status") == "rejected":
        return ("rejected", int(record["entry"]), str(record["hand"]))
    return (str(record["id"]), str(record["hand"]), int(record["trial"]))


def _clean(value: Any) -> Any:
    """JSON-safe value: numpy scalars to Python, non-finite floats to None."""
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _encode(record: Mapping[str, Any]) -> bytes:
    unknown = set(record) - set(RECORD_FIELDS)
    if unknown:
        raise ValueError(f"unknown result fields {sorted(unknown)}")
    row = {k: _clean(record.get(k)) for k in RECORD_FIELDS}
    if row["status"] not in STATUSES:
        raise ValueError(f"status must be one of {STATUSES}, got {row['status']!r}")
    return (json.dumps(row, allow_nan=False, ensure_ascii=False) + "\n").encode("utf-8")


class ResultsStore:
    """Append-only ``results.jsonl`` in an output folder.

    Use :meth:`open`; then :meth:`append` each finished record (:meth:`extend` for a
    batch), :meth:`done` / :meth:`finished` to know what to skip, :meth:`records` for
    everything written so far (one per key: a retried error line's latest), and
    :meth:`close`.

    Attributes:
        path: The ``results.jsonl`` file.
        repaired: Bytes cut off a torn last line when the store was opened (0 normally).
    """

    def __init__(self, path: Path, records: list[dict], repaired: int) -> None:
        self.path = path
        self.repaired = repaired
        self._by_key: dict[tuple, dict] = {record_key(r): r for r in records}
        self._superseded = 0  # lines on disk replaced by a later line of the same key
        self._fd: int | None = None
        try:
            self._fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC, 0o644)
            self._size = os.fstat(self._fd).st_size
        except OSError as exc:
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None
            raise ResultsError(f"cannot write {os_error_message(exc, path)}") from None
        self._synced = time.monotonic()
        self._dirty = False

    @classmethod
    def open(cls, out_dir: str | os.PathLike) -> ResultsStore:
        """Open (creating) ``out_dir/results.jsonl``, reading back what is there.

        A last line without its newline, or one that is not valid JSON, is the trace of a
        killed writer: it is cut off (see :attr:`repaired`) and that result is redone.
        Lines superseded by a later line of the same key (a retried error) are dropped
        and the file rewritten without them.

        Raises:
            ResultsError: The folder cannot be created or written, or an earlier line (not
                the last) is not a result line: the file is not one this store wrote.
        """
        out = Path(out_dir)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ResultsError(
                f"cannot create the output folder {os_error_message(exc, out)}"
            ) from None
        path = out / RESULTS_NAME
        try:
            data = path.read_bytes() if path.exists() else b""
        except OSError as exc:
            raise ResultsError(f"cannot read {os_error_message(exc, path)}") from None
        records: list[dict] = []
        good_end = 0
        lines = data.split(b"\n")
        for i, line in enumerate(lines):
            last = i == len(lines) - 1
            if last and not line:
                break  # the file ends with a newline
            try:
                record = json.loads(line)
                record_key(record)
                if last:
                    raise ValueError("no newline")
            except (ValueError, KeyError, TypeError, AttributeError):
                if i >= len(lines) - 2 and (last or not lines[-1]):
                    break  # the last line is torn: cut it off
                raise ResultsError(
                    f"{path}, line {i + 1}: not a result line; this file was not written by "
                    "semgrasp-env score (or was edited): pass another --out folder"
                ) from None
            records.append(record)
            good_end += len(line) + 1
        repaired = len(data) - good_end
        # A key written twice (a retried error line) counts once: the last line wins.
        unique = {record_key(r): r for r in records}
        try:
            if len(unique) < len(records):
                _rewrite(path, unique.values())
            elif repaired:
                with open(path, "r+b") as f:
                    f.truncate(good_end)
                    f.flush()
                    os.fsync(f.fileno())
        except OSError as exc:
            raise ResultsError(f"cannot repair {os_error_message(exc, path)}") from None
        return cls(path, list(unique.values()), repaired)

    def done(self) -> set[tuple]:
        """Keys (:func:`record_key`) of the lines already written."""
        return set(self._by_key)

    def finished(self) -> set[tuple]:
        """Keys a rerun skips: every line but the ``error`` lines that have attempts left
        (fewer than :data:`MAX_ATTEMPTS`)."""
        return {k for k, r in self._by_key.items() if not _retry(r)}

    def exhausted(self) -> list[dict]:
        """The ``error`` lines that are no longer retried (:data:`MAX_ATTEMPTS` reached)."""
        return [
            r
            for r in self._by_key.values()
            if r.get("status") == "error" and _attempts(r) >= MAX_ATTEMPTS
        ]

    def records(self) -> list[dict]:
        """Every line written so far, one per key (read back at open, plus those appended
        since; a retried item's latest line)."""
        return list(self._by_key.values())

    def _accept(self, record: Mapping[str, Any]) -> dict | None:
        """The record to write for ``record`` (with ``attempts`` set), or None to skip it."""
        key = record_key(record)
        previous = self._by_key.get(key)
        if previous is not None and not _retry(previous):
            return None
        row = dict(record)
        row["attempts"] = 1 if previous is None else _attempts(previous) + 1
        return row

    def append(self, record: Mapping[str, Any]) -> bool:
        """Write one result line now; skip it if its key is present (unless the line there
        is an ``error`` with attempts left: the new line supersedes it).

        Returns:
            True if written, False if a line with the same key was already there.

        Raises:
            ResultsError: The write failed (a full disk...); earlier lines are intact.
        """
        row = self._accept(record)
        if row is None:
            return False
        line = _encode(row)
        self._write(line)
        self._add(json.loads(line))
        if time.monotonic() - self._synced >= SYNC_INTERVAL_S:
            self.sync()
        return True

    def extend(self, records: Iterable[Mapping[str, Any]]) -> int:
        """Append several records, in writes of up to 1 MB and one sync; return how many
        were new."""
        n = 0
        block: list[bytes] = []
        keys: set[tuple] = set()
        size = 0
        for record in records:
            row = self._accept(record)
            if row is None or record_key(row) in keys:
                continue
            keys.add(record_key(row))
            line = _encode(row)
            block.append(line)
            size += len(line)
            if size >= _BATCH_BYTES:
                n += self._write_block(block)
                block, keys, size = [], set(), 0
        n += self._write_block(block)
        self.sync()
        return n

    def _write_block(self, block: list[bytes]) -> int:
        if not block:
            return 0
        self._write(b"".join(block))
        for line in block:
            self._add(json.loads(line))
        return len(block)

    def _add(self, row: dict) -> None:
        key = record_key(row)
        if key in self._by_key:
            self._superseded += 1
        self._by_key[key] = row

    def _write(self, data: bytes) -> None:
        if self._fd is None:
            raise ResultsError(f"{self.path}: the store is closed")
        try:
            written = os.write(self._fd, data)
            if written != len(data):  # a full disk takes part of it
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        except OSError as exc:
            try:  # cut the torn part off again at once (needs no space)
                os.ftruncate(self._fd, self._size)
            except OSError:
                pass
            raise ResultsError(
                f"cannot write {os_error_message(exc, self.path)}; the "
                f"{len(self._by_key)} lines written before are intact"
            ) from None
        self._size += written
        self._dirty = True

    def sync(self) -> None:
        """Flush what was written to the disk (``fsync``).

        Raises:
            ResultsError: The disk refused (a full disk on some filesystems).
        """
        if self._fd is None or not self._dirty:
            return
        try:
            os.fsync(self._fd)
        except OSError as exc:
            raise ResultsError(f"cannot write {os_error_message(exc, self.path)}") from None
        self._dirty = False
        self._synced = time.monotonic()

    def close(self) -> None:
        """Sync and close the file; drop superseded lines (idempotent)."""
        if self._fd is None:
            return
        try:
            self.sync()
        finally:
            os.close(self._fd)
            self._fd = None
        if self._superseded:
            try:
                _rewrite(self.path, self._by_key.values())
                self._superseded = 0
            except OSError as exc:  # the next open compacts it; readers keep the last line
                raise ResultsError(
                    f"cannot rewrite {os_error_message(exc, self.path)} (its lines are "
                    "intact; the next run tidies it)"
                ) from None

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __iter__(self) -> Iterator[dict]:
        return iter(self.records())

    def __len__(self) -> int:
        return len(self._by_key)


def _attempts(record: Mapping[str, Any]) -> int:
    value = record.get("attempts")
    return int(value) if isinstance(value, int) and value > 0 else 1


def _retry(record: Mapping[str, Any]) -> bool:
    """An ``error`` line with attempts left: a rerun runs its item again."""
    return record.get("status") == "error" and _attempts(record) < MAX_ATTEMPTS


def _rewrite(path: Path, records: Iterable[Mapping[str, Any]]) -> None:
    """Replace ``path`` by ``records`` (through a synced temporary file and a rename)."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            for r in records:
                fh.write(_encode({k: v for k, v in r.items() if k in RECORD_FIELDS}))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def check_manifest(out_dir: str | os.PathLike, manifest: Mapping[str, Any]) -> None:
    """Write ``run.json`` for a new run, or check that a rerun matches it.

    Args:
        out_dir: The output folder (must exist).
        manifest: JSON-able settings that give results their meaning.

    Raises:
        ResultsError: ``out_dir`` holds a run with different settings (the message names
            the first one that differs and the fix).
    """
    path = Path(out_dir) / MANIFEST_NAME
    current = json.loads(json.dumps(manifest, sort_keys=True))
    if path.exists():
        try:
            previous = json.loads(path.read_text(encoding="utf-8"))
        except (ValueError, OSError):
            raise ResultsError(f"{path} is unreadable; delete it or pass another --out") from None
        if not isinstance(previous, dict):
            raise ResultsError(f"{path} is not a run's settings; delete it or pass another --out")
        for key in sorted(set(previous) | set(current)):
            if previous.get(key) != current.get(key):
                raise ResultsError(
                    f"{Path(out_dir)} holds results of another run ({key}: "
                    f"{previous.get(key)!r} there, {current.get(key)!r} now); pass another "
                    "--out folder, or delete that one to start over"
                )
        return
    write_text_atomic(path, json.dumps(current, indent=2, sort_keys=True) + "\n")
