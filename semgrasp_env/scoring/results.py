"""The results store: ``results.jsonl`` written line by line, resumable, crash-safe.

One JSON object per line: one line per grasp, hand and trial (:data:`RECORD_FIELDS`), plus
one line per hand for each entry of the grasp file that could not be scored (``status``
"rejected"). Each line is written with a single ``write`` on a file opened for appending
and flushed to disk, so a process killed at any moment (Ctrl-C, ``kill -9``) leaves every
earlier line intact; at worst the line being written is torn, and :meth:`ResultsStore.open`
cuts such a tail off before appending. A rerun reads the lines back and skips every
(grasp, hand, trial) already present, so it never duplicates a line.

``run.json`` beside it pins what the results mean (grasp file content, policy, protocol,
seed, environment settings, package version); a rerun with other settings in the same
folder is refused instead of mixing incomparable results.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from semgrasp_env.errors import SemGraspError

__all__ = [
    "MANIFEST_NAME",
    "RECORD_FIELDS",
    "RESULTS_NAME",
    "STATUSES",
    "ResultsError",
    "ResultsStore",
    "check_manifest",
    "record_key",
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
)

#: Values of ``status``: scored by the lift test, rejected by validation (malformed entry,
#: unknown object), or an error while scoring (the message is in ``failure``).
STATUSES = ("scored", "rejected", "error")


class ResultsError(SemGraspError):
    """The output folder cannot be used (it holds another run's results, or is not writable)."""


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

    Use :meth:`open`; then :meth:`append` each finished record, :meth:`done` to know what
    to skip, :meth:`records` for everything written so far, and :meth:`close`.

    Attributes:
        path: The ``results.jsonl`` file.
        repaired: Bytes cut off a torn last line when the store was opened (0 normally).
    """

    def __init__(self, path: Path, records: list[dict], repaired: int) -> None:
        self.path = path
        self.repaired = repaired
        self._records = records
        self._keys = {record_key(r) for r in records}
        self._fd: int | None = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    @classmethod
    def open(cls, out_dir: str | os.PathLike) -> ResultsStore:
        """Open (creating) ``out_dir/results.jsonl``, reading back what is there.

        A last line without its newline, or one that is not valid JSON, is the trace of a
        killed writer: it is cut off (see :attr:`repaired`) and that result is redone.

        Raises:
            ResultsError: The folder cannot be created, or an earlier line (not the last)
                is not a result line: the file is not one this store wrote.
        """
        out = Path(out_dir)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ResultsError(f"cannot create the output folder {out}: {exc.strerror}") from None
        path = out / RESULTS_NAME
        data = path.read_bytes() if path.exists() else b""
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
        if repaired:
            with open(path, "r+b") as f:
                f.truncate(good_end)
                f.flush()
                os.fsync(f.fileno())
        # A record written twice (impossible through this store) counts once: last wins.
        unique = {record_key(r): r for r in records}
        return cls(path, list(unique.values()), repaired)

    def done(self) -> set[tuple]:
        """Keys (:func:`record_key`) of the lines already written."""
        return set(self._keys)

    def records(self) -> list[dict]:
        """Every line written so far (read back at open, plus those appended since)."""
        return list(self._records)

    def append(self, record: Mapping[str, Any]) -> bool:
        """Write one result line now (flushed to disk); skip it if its key is present.

        Returns:
            True if written, False if a line with the same key was already there.
        """
        if self._fd is None:
            raise ResultsError(f"{self.path}: the store is closed")
        key = record_key(record)
        if key in self._keys:
            return False
        line = _encode(record)
        written = os.write(self._fd, line)
        if written != len(line):  # pragma: no cover - a full disk
            raise ResultsError(f"{self.path}: short write (disk full?)")
        os.fsync(self._fd)
        self._keys.add(key)
        self._records.append(json.loads(line))
        return True

    def extend(self, records: Iterable[Mapping[str, Any]]) -> int:
        """Append several records; return how many were new."""
        return sum(self.append(r) for r in records)

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __iter__(self) -> Iterator[dict]:
        return iter(self.records())

    def __len__(self) -> int:
        return len(self._records)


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
        for key in sorted(set(previous) | set(current)):
            if previous.get(key) != current.get(key):
                raise ResultsError(
                    f"{Path(out_dir)} holds results of another run ({key}: "
                    f"{previous.get(key)!r} there, {current.get(key)!r} now); pass another "
                    "--out folder, or delete that one to start over"
                )
        return
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(current, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)
