"""Reading, validating and writing reference grasp files (``.npz``, ``.json``, ``.jsonl``).

Format (``shared/DESIGN.md``): ``.npz`` holds arrays with a leading N (strings as unicode
arrays); ``.json`` a list of objects; ``.jsonl`` one object per line. Per grasp:

- ``object``: a bundled/registered object name or a mesh path (relative paths resolve
  against the grasp file's folder);
- exactly one form: MANO ``global_orient`` (3), ``transl`` (3), ``hand_pose`` (45 or 15x3),
  optional ``betas`` (10); or the paper's ``T`` (4x4 wrist pose) + ``theta`` (15x3); or
  keypoints ``joints`` (21x3);
- optional ``text`` (the instruction) and ``id`` (default: the entry index).

Every problem is reported with the grasp (id and entry), the field, what is wrong and the
likely fix. :func:`load_grasps` raises on the first invalid entry;
:func:`load_grasps_partial` returns the valid grasps and the rejected entries.
"""

from __future__ import annotations

import difflib
import functools
import json
import math
import os
import warnings
from collections.abc import Collection, Iterable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from semgrasp_env.errors import GraspFileError, GraspValidationError, NonZeroBetasWarning
from semgrasp_env.grasp import ReferenceGrasp, T_theta_to_mano
from semgrasp_env.mano.constants import JOINT_NAMES
from semgrasp_env.objects import is_mesh_path, object_names

__all__ = [
    "GRASP_SUFFIXES",
    "GraspLoad",
    "RejectedEntry",
    "load_grasps",
    "load_grasps_partial",
    "save_grasps",
]

#: Grasp file suffixes understood by the loaders.
GRASP_SUFFIXES = (".npz", ".json", ".jsonl")

#: Translations longer than this (metres) are taken for millimetres.
MAX_TRANSLATION_M = 1.0

_FORMS = {
    "MANO": ("global_orient", "transl", "hand_pose"),
    "paper": ("T", "theta"),
    "keypoint": ("joints",),
}
_KNOWN_FIELDS = {"id", "object", "text", "betas", *(f for fs in _FORMS.values() for f in fs)}
_SHAPES = {
    "global_orient": (3,),
    "transl": (3,),
    "hand_pose": (45,),
    "betas": (10,),
    "T": (4, 4),
    "theta": (15, 3),
    "joints": (21, 3),
}
_ALT_SHAPES = {"hand_pose": (15, 3), "theta": (45,)}


class RejectedEntry(NamedTuple):
    """An entry of a grasp file that failed validation.

    Attributes:
        entry: Position of the entry in the file (0-based; for ``.jsonl``, the line - 1).
        id: The entry's ``id`` if it had a readable one, else None.
        reason: What is wrong and the likely fix, naming the grasp and the field.
        field: The offending field, or None for entry-level problems.
    """

    entry: int
    id: str | None
    reason: str
    field: str | None = None


class GraspLoad(NamedTuple):
    """Result of :func:`load_grasps_partial`: the valid grasps and the rejected entries."""

    grasps: list[ReferenceGrasp]
    rejected: list[RejectedEntry]


def load_grasps(
    path: str | os.PathLike, *, objects: Collection[str] | None = None
) -> list[ReferenceGrasp]:
    """Load and validate a grasp file; every entry must be valid.

    Args:
        path: A ``.npz``, ``.json`` or ``.jsonl`` grasp file.
        objects: Object names to accept; defaults to the bundled and registered objects.

    Raises:
        GraspFileError: The file is missing or cannot be parsed.
        GraspValidationError: An entry is invalid (the first one; the message says how many
            are invalid in all).
    """
    grasps, errors = _load(path, objects)
    if errors:
        first, n_bad = errors[0], len(errors)
        if n_bad == 1:
            raise first
        extra = (
            f" ({n_bad} of {n_bad + len(grasps)} entries are invalid; "
            "load_grasps_partial() loads the valid ones)"
        )
        raise GraspValidationError(
            first.reason + extra, index=first.index, grasp_id=first.grasp_id, field=first.field
        )
    return grasps


def load_grasps_partial(
    path: str | os.PathLike, *, objects: Collection[str] | None = None
) -> GraspLoad:
    """Load a grasp file, keeping the valid grasps and reporting the invalid entries.

    Args:
        path: A ``.npz``, ``.json`` or ``.jsonl`` grasp file.
        objects: Object names to accept; defaults to the bundled and registered objects.

    Raises:
        GraspFileError: The file as a whole is missing or cannot be parsed.
    """
    grasps, errors = _load(path, objects)
    rejected = [RejectedEntry(e.index, e.grasp_id, str(e), e.field) for e in errors]
    return GraspLoad(grasps, rejected)


def _load(path, objects) -> tuple[list[ReferenceGrasp], list[GraspValidationError]]:
    from semgrasp_env.paths import BUNDLED_GRASP_SETS, grasp_file

    path = Path(path)
    if not path.exists() and str(path).removesuffix(".npz") in BUNDLED_GRASP_SETS:
        path = grasp_file(path)  # a bundled set by name (default, train, heldout)
    known = set(object_names() if objects is None else objects)
    grasps: list[ReferenceGrasp] = []
    errors: list[GraspValidationError] = []
    seen: set[str] = set()
    for index, record in _read_entries(path):
        raw_id = record.get("id") if isinstance(record, dict) else None
        gid = None if raw_id is None else str(_scalar(raw_id))
        try:
            if isinstance(record, Exception):
                raise GraspValidationError(str(record), index=index)
            grasp = _parse_entry(record, index, path.parent, known)
            if grasp.id in seen:
                raise GraspValidationError(
                    f"duplicate id {grasp.id!r}; ids must be unique within a file",
                    index=index,
                    grasp_id=grasp.id,
                    field="id",
                )
        except GraspValidationError as exc:
            if exc.grasp_id is None and gid is not None:
                exc = GraspValidationError(exc.reason, index=index, grasp_id=gid, field=exc.field)
            errors.append(exc)
            continue
        seen.add(grasp.id)
        grasps.append(grasp)
    shaped = [g for g in grasps if g.betas is not None and np.any(g.betas != 0)]
    if shaped:
        warnings.warn(
            f"{len(shaped)} grasp(s) in {path.name} have non-zero betas (e.g. {shaped[0].id!r}); "
            "the simulated hand is the mean-shape MANO hand, so betas are kept but ignored",
            NonZeroBetasWarning,
            stacklevel=3,
        )
    return grasps, errors


def _read_entries(path: Path) -> list[tuple[int, dict | Exception]]:
    if path.suffix.lower() not in GRASP_SUFFIXES:
        raise GraspFileError(
            f"{path}: unknown grasp file type {path.suffix!r}; "
            f"use one of {', '.join(GRASP_SUFFIXES)}"
        )
    if not path.is_file():
        raise GraspFileError(f"{path}: no such grasp file")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return list(enumerate(_read_npz(path)))
    text = read_text(path)
    if suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise GraspFileError(
                f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
            ) from None
        if not isinstance(data, list):
            raise GraspFileError(
                f"{path}: a .json grasp file holds a list of grasp objects, "
                f"got {type(data).__name__}; wrap the grasps in [...]"
            )
        return list(enumerate(data))
    entries: list[tuple[int, dict | Exception]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            entries.append((lineno - 1, json.loads(line)))
        except json.JSONDecodeError as exc:
            entries.append(
                (
                    lineno - 1,
                    ValueError(f"line {lineno} is not valid JSON (column {exc.colno}: {exc.msg})"),
                )
            )
    return entries


def _os_error(path: Path, exc: OSError, what: str) -> GraspFileError:
    """A one-line :class:`GraspFileError` for an OSError while reading ``path``."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    return GraspFileError(f"{path}: cannot read the {what} ({reason})")


def read_text(path: Path) -> str:
    """The text of a .json/.jsonl grasp file: UTF-8 (a BOM is allowed).

    Raises:
        GraspFileError: The file cannot be read, is binary, or is not UTF-8 (the message
            names the byte and position, and whether it looks like Latin-1).
    """
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise _os_error(path, exc, "grasp file") from None
    if b"\x00" in data[:65536]:
        raise GraspFileError(
            f"{path}: a binary file (it holds NUL bytes), not {path.suffix} text; a grasp "
            f"file named {path.suffix} is UTF-8 JSON text"
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        byte = data[exc.start]
        try:
            data.decode("latin-1")
            printable = all(b >= 0x20 or b in (9, 10, 13) for b in data[:65536])
        except UnicodeDecodeError:  # pragma: no cover - latin-1 decodes every byte
            printable = False
        hint = (
            "it looks like Latin-1 (or another 8-bit encoding) text: re-save it as UTF-8, "
            "e.g. iconv -f latin1 -t utf-8"
            if printable
            else "is it a binary file? a grasp file is UTF-8 JSON text"
        )
        raise GraspFileError(
            f"{path}: not UTF-8 text (byte 0x{byte:02x} at line {line}, offset {exc.start}); {hint}"
        ) from None


#: How every .npz (a zip archive) begins: a local file header, or an empty archive.
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
_NPY_MAGIC = b"\x93NUMPY"


def _read_npz(path: Path) -> list[dict]:
    import zipfile
    import zlib

    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise _os_error(path, exc, "grasp file") from None
    if not head.startswith(_ZIP_MAGIC):
        if head.startswith(_NPY_MAGIC):
            raise GraspFileError(
                f"{path}: a single .npy array, not an .npz archive of named arrays; save "
                "the grasps with np.savez(path, object=..., global_orient=..., ...)"
            )
        what = "an empty file" if not head else f"it begins with bytes {head[:4]!r}"
        raise GraspFileError(
            f"{path}: not an .npz file ({what}; an .npz is a zip archive written by "
            "np.savez): is it another kind of file, or truncated?"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            raise GraspFileError(
                f"{path}: holds Python object arrays, which are not loaded (unsafe); save "
                "strings as unicode arrays, e.g. np.array(names, dtype=str)"
            ) from None
        raise GraspFileError(f"{path}: not a readable .npz file ({_first_line(exc)})") from None
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as exc:
        raise GraspFileError(
            f"{path}: a truncated or corrupt .npz archive ({_first_line(exc)}); write it "
            "again (np.savez)"
        ) from None
    except OSError as exc:
        raise _os_error(path, exc, ".npz file") from None
    except MemoryError:
        raise GraspFileError(f"{path}: an array of the .npz is too large to load") from None
    if not arrays:
        raise GraspFileError(f"{path}: the .npz file holds no arrays")
    lengths = {k: (v.shape[0] if v.ndim else None) for k, v in arrays.items()}
    scalars = [k for k, n in lengths.items() if n is None]
    if scalars:
        raise GraspFileError(
            f"{path}: arrays {scalars} are scalars; every array of a .npz "
            "grasp file has a leading grasp dimension N"
        )
    if len(set(lengths.values())) > 1:
        raise GraspFileError(
            f"{path}: arrays disagree on the number of grasps: {lengths}; "
            "every array needs the same leading N"
        )
    n = next(iter(lengths.values()))
    records = []
    for i in range(n):
        rec: dict[str, Any] = {k: v[i] for k, v in arrays.items()}
        if "text" in rec and str(rec["text"]) == "":
            rec["text"] = None
        records.append(rec)
    return records


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _scalar(value):
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value.item()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _parse_entry(raw: Any, index: int, base_dir: Path, known: set[str]) -> ReferenceGrasp:
    if not isinstance(raw, dict):
        raise GraspValidationError(
            f"entry is a {type(raw).__name__}, expected an object with fields such as "
            "'object', 'global_orient', 'transl', 'hand_pose'",
            index=index,
        )
    gid = str(_scalar(raw["id"])) if raw.get("id") is not None else str(index)

    def fail(field: str | None, reason: str):
        raise GraspValidationError(reason, index=index, grasp_id=gid, field=field)

    unknown = [k for k in raw if k not in _KNOWN_FIELDS]
    obj = _parse_object(raw.get("object"), base_dir, known, fail)

    present = {form: [f for f in fields if f in raw] for form, fields in _FORMS.items()}
    given = [form for form, fields in present.items() if fields]
    if len(given) > 1:
        parts = [f"{form} ({', '.join(present[form])})" for form in given]
        fail(None, f"two grasp forms at once: {' and '.join(parts)}; give exactly one form")
    if not given:
        hint = _typo_hint(unknown)
        fail(
            None,
            "no grasp: give MANO global_orient + transl + hand_pose, or T + theta, "
            f"or joints{hint}",
        )
    form = given[0]
    for field in _FORMS[form]:
        if field not in raw:
            fail(field, f"missing field {field!r} of the {form} form{_typo_hint(unknown)}")
    values = {f: _array(raw[f], f, fail) for f in _FORMS[form]}
    betas = None
    if raw.get("betas") is not None:
        if form == "keypoint":
            fail("betas", "betas are MANO shape parameters; the joints form has none: remove them")
        betas = _array(raw["betas"], "betas", fail)

    text = _scalar(raw.get("text"))
    if text is not None and not isinstance(text, str):
        fail("text", f"text must be a string, got {type(text).__name__}")

    if form == "keypoint":
        _check_metres(np.abs(values["joints"]).max(), "joints", "largest |coordinate|", fail)
        return ReferenceGrasp(id=gid, object=obj, joints=values["joints"], text=text)
    if form == "paper":
        T = values["T"]
        R = T[:3, :3]
        if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6):
            fail("T", f"last row must be [0, 0, 0, 1], got {T[3].tolist()}")
        if not (np.allclose(R.T @ R, np.eye(3), atol=1e-4) and np.linalg.det(R) > 0):
            fail(
                "T",
                f"T[:3, :3] is not a rotation matrix (det {np.linalg.det(R):.4f}); "
                "give a rigid wrist pose (orthonormal, det +1)",
            )
        _check_metres(np.linalg.norm(T[:3, 3]), "T", "|translation|", fail)
        _check_rotvecs(values["theta"], "theta", fail)
        go, transl, hand_pose = T_theta_to_mano(T, values["theta"])
    else:
        go, transl, hand_pose = values["global_orient"], values["transl"], values["hand_pose"]
        _check_rotvecs(go[None], "global_orient", fail)
        _check_rotvecs(hand_pose.reshape(15, 3), "hand_pose", fail)
        _check_metres(np.linalg.norm(transl), "transl", "|transl|", fail)
    return ReferenceGrasp(
        id=gid,
        object=obj,
        global_orient=go,
        transl=transl,
        hand_pose=hand_pose,
        betas=betas,
        text=text,
    )


def _typo_hint(unknown: Sequence[str]) -> str:
    return _typo_hint_of(tuple(unknown)) if unknown else ""


@functools.lru_cache(maxsize=1024)
def _typo_hint_of(unknown: tuple[str, ...]) -> str:
    hints = []
    for key in unknown:
        close = difflib.get_close_matches(key, sorted(_KNOWN_FIELDS), n=1)
        if close:
            hints.append(f"{key!r} (did you mean {close[0]!r}?)")
    return f"; unknown field(s) {', '.join(hints)}" if hints else ""


def _parse_object(value, base_dir: Path, known: set[str], fail) -> str:
    value = _scalar(value)
    if value is None:
        fail("object", "missing field 'object': give a bundled object name or a mesh path")
    if not isinstance(value, str) or not value.strip():
        fail("object", f"object must be a non-empty string, got {value!r}")
    if is_mesh_path(value):
        path = Path(value).expanduser()
        if not path.is_absolute():
            path = base_dir / path
        if not path.is_file():
            fail(
                "object",
                f"mesh file {str(path)!r} not found (relative mesh paths resolve "
                "against the grasp file's folder)",
            )
        return str(path.resolve())
    if value not in known:
        fail("object", _unknown_object(value, tuple(sorted(known))))
    return value


@functools.lru_cache(maxsize=1024)
def _unknown_object(value: str, known: tuple[str, ...]) -> str:
    # Cached: a file of 10^5 entries naming the same missing object pays difflib once.
    close = difflib.get_close_matches(value, known, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    listing = ", ".join(known) or "none"
    return (
        f"unknown object {value!r}; {hint}known objects: {listing}. Give a mesh "
        "path or register one: semgrasp-env objects add MESH --name NAME"
    )


def _array(value, field: str, fail) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        fail(field, f"must be numbers of shape {_SHAPES[field]}, got {value!r:.60}")
    want = _SHAPES[field]
    squeezed = arr
    while squeezed.ndim > len(want) and squeezed.shape[0] == 1:
        squeezed = squeezed[0]
    if squeezed.shape == _ALT_SHAPES.get(field):
        squeezed = squeezed.reshape(want)
    if squeezed.shape != want:
        alt = f" or {_ALT_SHAPES[field]}" if field in _ALT_SHAPES else ""
        fail(field, f"wrong shape {arr.shape}, expected {want}{alt}")
    if not np.all(np.isfinite(squeezed)):
        bad = np.argwhere(~np.isfinite(squeezed))[0].tolist()
        fail(
            field,
            f"holds NaN or inf (first at index {bad}); the generator's output is "
            "broken for this grasp: drop or regenerate it",
        )
    return squeezed


def _check_rotvecs(rotvecs: np.ndarray, field: str, fail) -> None:
    norms = np.linalg.norm(rotvecs, axis=-1)
    worst = int(np.argmax(norms))
    if norms[worst] > 2 * math.pi:
        which = "" if field == "global_orient" else f" (joint {JOINT_NAMES[worst + 1]})"
        fail(
            field,
            f"rotation vector{which} has length {norms[worst]:.2f} rad > 2 pi: "
            "axis-angle is in radians; were degrees given? use np.deg2rad",
        )


def _check_metres(length: float, field: str, what: str, fail) -> None:
    if length > MAX_TRANSLATION_M:
        fail(
            field,
            f"{what} = {length:.1f} looks like millimetres (grasps are in metres "
            f"within {MAX_TRANSLATION_M} m of the object): divide by 1000",
        )


def save_grasps(
    path: str | os.PathLike, grasps: Iterable[ReferenceGrasp], *, form: str = "mano"
) -> Path:
    """Write grasps to a ``.npz``, ``.json`` or ``.jsonl`` file (atomically).

    Args:
        path: Destination; the suffix chooses the format.
        grasps: Grasps to write. A ``.npz`` file needs them all in one form.
        form: For MANO-form grasps: ``"mano"`` (global_orient, transl, hand_pose, betas)
            or ``"T"`` (the paper's T + theta). Keypoint-form grasps are written as joints.

    Returns:
        The path written. Mesh-path objects inside the destination's folder are written
        relative to it, others as given. In ``.npz`` a missing text is written as "".
    """
    path = Path(path)
    grasps = list(grasps)
    if path.suffix.lower() not in GRASP_SUFFIXES:
        raise GraspFileError(
            f"{path}: unknown grasp file type {path.suffix!r}; "
            f"use one of {', '.join(GRASP_SUFFIXES)}"
        )
    if form not in ("mano", "T"):
        raise ValueError(f"form must be 'mano' or 'T', got {form!r}")
    records = [_record(g, form, path.parent) for g in grasps]
    tmp = path.with_name(f".{path.name}.tmp")
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        keys = {tuple(sorted(r)) for r in records}
        fields = {k for r in records for k in r if k not in ("text", "betas")}
        if len({tuple(sorted(set(r) & fields)) for r in records}) > 1:
            raise GraspFileError(
                f"{path}: .npz needs every grasp in one form; these mix "
                f"{sorted(keys)}; write .json or .jsonl instead"
            )
        arrays: dict[str, np.ndarray] = {}
        for key in sorted(fields):
            arrays[key] = np.array([r[key] for r in records])
        arrays["text"] = np.array([r.get("text") or "" for r in records], dtype=str)
        if any("betas" in r for r in records):
            arrays["betas"] = np.array([r.get("betas", [0.0] * 10) for r in records])
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
    else:
        with open(tmp, "w", encoding="utf-8") as fh:
            if suffix == ".json":
                json.dump(records, fh, indent=1)
            else:
                for r in records:
                    fh.write(json.dumps(r) + "\n")
    os.replace(tmp, path)
    return path


def _record(grasp: ReferenceGrasp, form: str, out_dir: Path) -> dict[str, Any]:
    obj = grasp.object
    if is_mesh_path(obj) and Path(obj).is_absolute():
        try:
            obj = str(Path(obj).relative_to(out_dir.resolve()))
        except ValueError:
            pass
    rec: dict[str, Any] = {"id": grasp.id, "object": obj}
    if grasp.text is not None:
        rec["text"] = grasp.text
    if grasp.form == "joints":
        rec["joints"] = grasp.joints.tolist()
        return rec
    if form == "T":
        T, theta = grasp.T_theta()
        rec["T"], rec["theta"] = T.tolist(), theta.tolist()
    else:
        rec["global_orient"] = grasp.global_orient.tolist()
        rec["transl"] = grasp.transl.tolist()
        rec["hand_pose"] = grasp.hand_pose.tolist()
    if np.any(grasp.betas != 0):
        rec["betas"] = grasp.betas.tolist()
    return rec
