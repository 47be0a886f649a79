"""Object names: bundled objects, the user registry, and loading any of them (or a mesh path).

- Bundled: ``assets/objects/<name>/`` with ``mesh.obj``, ``meta.json`` and precomputed
  ``hulls.npz`` (made by ``assets/objects/generate.py``).
- Registered: ``data_dir("objects")/<name>/`` (``$SEMGRASP_ENV_DATA``, else the XDG data
  dir), written by :func:`register_object` / ``semgrasp-env objects add``: the validated mesh
  in metres, its hulls and a meta.json.
- A mesh path: read, validated and decomposed on the fly (hulls cached in
  ``cache_dir("hulls")``).

``meta.json`` fields: ``name``, ``category``, ``mass`` (kg), ``mesh`` (file name), optional
``parts`` (part -> [start, stop) face range of the mesh), ``friction`` (sliding or all three),
``hulls`` ({"file": ..., CoACD parameters}), and free-form ``description``/``source``.
"""

from __future__ import annotations

import difflib
import json
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from semgrasp_env.errors import AssetError
from semgrasp_env.objects import is_mesh_path
from semgrasp_env.objects.asset import DEFAULT_FRICTION, DEFAULT_MASS, ObjectAsset
from semgrasp_env.objects.decomposition import (
    DecompositionConfig,
    HullSet,
    decompose,
    load_hulls,
    mesh_hash,
    save_hulls,
)
from semgrasp_env.objects.mesh_io import check_size, read_mesh
from semgrasp_env.paths import assets_dir, data_dir

__all__ = [
    "NAME_PATTERN",
    "bundled_names",
    "ensure_registered",
    "load_object",
    "object_info",
    "refresh_object",
    "register_object",
    "registered_names",
]

#: Allowed object names: lower-case letters, digits, '_' and '-', starting alphanumeric.
NAME_PATTERN = re.compile(r"^[a-z0-9][a-z0-9_\-]{0,63}$")


def _bundled_root() -> Path:
    return assets_dir() / "objects"


def _names(root: Path) -> list[str]:
    return sorted(p.parent.name for p in root.glob("*/meta.json")) if root.is_dir() else []


def bundled_names() -> list[str]:
    """Sorted names of the bundled objects."""
    return _names(_bundled_root())


def registered_names() -> list[str]:
    """Sorted names of the user-registered objects."""
    return _names(data_dir("objects"))


def _folder(name: str) -> tuple[Path, str]:
    for root, origin in ((_bundled_root(), "bundled"), (data_dir("objects"), "registered")):
        if (root / name / "meta.json").is_file():
            return root / name, origin
    known = bundled_names() + registered_names()
    close = difflib.get_close_matches(name, known, n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    raise AssetError(
        f"unknown object {name!r}{hint}; known objects: {', '.join(known) or 'none'}. Give a "
        "mesh path instead, or register the mesh with "
        "`semgrasp-env objects add MESH --name NAME`"
    )


def object_info(name: str) -> dict[str, Any]:
    """The meta.json of a bundled or registered object, plus ``origin`` and ``folder``.

    Raises:
        AssetError: Unknown name or unreadable meta.json.
    """
    folder, origin = _folder(name)
    try:
        meta = json.loads((folder / "meta.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise AssetError(f"{folder / 'meta.json'}: unreadable ({exc}); re-register or "
                         "regenerate the object") from None  # fmt: skip
    return {**meta, "origin": origin, "folder": str(folder)}


def load_object(
    name_or_path: str | Path,
    *,
    scale: float = 1.0,
    mass: float | None = None,
    decomposition: DecompositionConfig | None = None,
    progress: bool = True,
) -> ObjectAsset:
    """Load a bundled or registered object by name, or any mesh file by path.

    Args:
        name_or_path: An object name (``semgrasp-env objects list``) or a mesh path
            (relative paths resolve against the current directory).
        scale: Multiplies the object about its origin (for a mesh path: file units ->
            metres, e.g. 0.001 for millimetres). Mass is not scaled.
        mass: Mass in kg; default: the object's metadata, else :data:`DEFAULT_MASS`.
        decomposition: CoACD parameters; default ones use the bundled/registered hulls.
        progress: Show progress if CoACD has to run.

    Returns:
        The :class:`ObjectAsset`, in the object's canonical frame.

    Raises:
        AssetError: Unknown name, unusable mesh (:class:`MeshError`), failed decomposition.
    """
    config = decomposition or DecompositionConfig()
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or is_mesh_path(text):
        path = Path(name_or_path).expanduser()
        mesh = read_mesh(path)
        check_size(mesh, scale, str(path))
        hulls = decompose(mesh, config, progress=progress, label=path.name)
        meta: dict[str, Any] = {"name": path.stem, "origin": "file", "source": str(path)}
    else:
        meta = object_info(text)
        folder = Path(meta["folder"])
        mesh = read_mesh(folder / meta.get("mesh", "mesh.obj"))
        check_size(mesh, scale, f"object {text!r}")
        hulls = _stored_hulls(folder, meta, mesh, config)
        if hulls is None:
            hulls = decompose(mesh, config, progress=progress, label=text)
    if scale != 1.0:
        mesh.apply_scale(scale)
        hulls = hulls.scaled(scale)
    faces = len(mesh.faces)
    parts = {}
    for part, (start, stop) in (meta.get("parts") or {}).items():
        if not 0 <= start < stop <= faces:
            raise AssetError(f"object {meta['name']!r}: part {part!r} face range "
                             f"[{start}, {stop}) is outside the mesh's {faces} faces; "
                             "regenerate the object")  # fmt: skip
        parts[part] = np.arange(start, stop)
    metadata = {
        **meta,
        "scale": scale,
        "repairs": list(mesh.metadata.get("repairs", [])),
        "hull_params": hulls.params,
        "hull_origin": hulls.origin,
    }
    return ObjectAsset(
        name=str(meta["name"]),
        mesh=mesh,
        hulls=hulls.hulls,
        mass=float(mass if mass is not None else meta.get("mass", DEFAULT_MASS)),
        friction=_friction(meta.get("friction")),
        category=str(meta.get("category", "object")),
        parts=parts,
        metadata=metadata,
    )


def _friction(value) -> tuple[float, float, float]:
    if value is None:
        return DEFAULT_FRICTION
    if np.isscalar(value):
        return (float(value), *DEFAULT_FRICTION[1:])
    triple = tuple(float(v) for v in value)
    if len(triple) != 3:
        raise AssetError(f"meta.json friction must be a number or 3 numbers, got {value!r}")
    return triple  # type: ignore[return-value]


def _stored_hulls(folder: Path, meta: dict, mesh, config: DecompositionConfig) -> HullSet | None:
    """The object's own hulls.npz when it matches the mesh and parameters, else None."""
    entry = meta.get("hulls") or {}
    path = folder / entry.get("file", "hulls.npz")
    if not path.is_file():
        return None
    hulls = load_hulls(path)
    if hulls.params != config.params() or hulls.mesh_hash != mesh_hash(mesh):
        return None
    return hulls


def refresh_object(name: str, *, progress: bool = True) -> bool:
    """Re-decompose a registered object whose stored hulls are stale.

    An object registered under other decomposition parameters than today's defaults (e.g.
    under the 64-hull cap ``MAX_HULLS`` had before it became 256) keeps its
    ``hulls.npz``: :func:`load_object` then decomposes its mesh again in every fresh hull
    cache. This rewrites the object's ``hulls.npz`` and the ``hulls`` entry of its
    ``meta.json`` under the default :class:`DecompositionConfig`; the mesh, mass, parts
    and everything else stay. Each file is replaced atomically, hulls first.

    Args:
        name: A registered object's name.
        progress: Show progress while CoACD runs.

    Returns:
        True if the hulls were rewritten, False if they were current.

    Raises:
        AssetError: A bundled object (``assets/objects/generate.py`` regenerates those), an
            unknown name, an unreadable mesh or a failed decomposition.
    """
    if name in bundled_names():
        raise AssetError(f"{name!r} is a bundled object; its hulls ship with the package "
                         "(assets/objects/generate.py regenerates them)")  # fmt: skip
    meta = object_info(name)  # unknown names: AssetError with close matches
    folder = Path(meta["folder"])
    mesh = read_mesh(folder / meta.get("mesh", "mesh.obj"))
    config = DecompositionConfig()
    if _stored_hulls(folder, meta, mesh, config) is not None:
        return False
    hulls = decompose(mesh, config, progress=progress, label=name)
    file = (meta.get("hulls") or {}).get("file", "hulls.npz")
    save_hulls(folder / file, hulls)
    _rewrite_meta(meta, hulls={"file": file, "count": len(hulls.hulls), **hulls.params})
    return True


def _rewrite_meta(meta: dict[str, Any], **fields: Any) -> None:
    """Replace (atomically) the meta.json that :func:`object_info` read as ``meta``, with
    ``fields`` changed."""
    folder = Path(meta["folder"])
    stored = {k: v for k, v in meta.items() if k not in ("origin", "folder")}
    stored.update(fields)
    tmp = folder / "meta.json.tmp"
    tmp.write_text(json.dumps(stored, indent=2) + "\n")
    tmp.replace(folder / "meta.json")


def register_object(
    mesh_path: str | Path,
    name: str,
    scale: float = 1.0,
    mass: float | None = None,
    *,
    category: str = "object",
    overwrite: bool = False,
    decomposition: DecompositionConfig | None = None,
    progress: bool = True,
) -> ObjectAsset:
    """Add a mesh to the user registry under ``name`` (validated, in metres, with hulls).

    Args:
        mesh_path: The mesh file.
        name: Registry name (lower-case letters, digits, '_' or '-'); not a bundled name.
        scale: File units -> metres (0.001 for millimetres).
        mass: Mass in kg (default :data:`DEFAULT_MASS`).
        category: Free-form category label.
        overwrite: Replace an existing registered object of that name.
        decomposition: CoACD parameters (default :class:`DecompositionConfig()`).
        progress: Show progress while CoACD runs.

    Returns:
        The registered object, loaded (``load_object(name)``).

    Raises:
        AssetError: Bad name, name taken, unusable mesh, failed decomposition.
    """
    import trimesh

    if not NAME_PATTERN.match(name):
        raise AssetError(f"object name {name!r} is not allowed; use lower-case letters, digits, "
                         "'_' or '-' (at most 64 characters), e.g. 'my_mug'")  # fmt: skip
    if name in bundled_names():
        raise AssetError(f"{name!r} is a bundled object; choose another name for {mesh_path}")
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise AssetError(f"mass must be a positive number of kg, got {mass!r}")
    root = data_dir("objects")
    target = root / name
    if (target / "meta.json").exists() and not overwrite:
        raise AssetError(f"object {name!r} is already registered ({target}); pass "
                         "overwrite=True (CLI: --force) to replace it")  # fmt: skip
    config = decomposition or DecompositionConfig()
    source = Path(mesh_path).expanduser().resolve()
    mesh = read_mesh(source)
    check_size(mesh, scale, str(source))
    repairs = list(mesh.metadata.get("repairs", []))
    if scale != 1.0:
        mesh.apply_scale(scale)
    staging = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
    try:
        text = trimesh.exchange.obj.export_obj(
            mesh, include_normals=False, include_color=False, include_texture=False, digits=9,
            header=f"semgrasp-env registered object {name} from {source.name}",
        )  # fmt: skip
        (staging / "mesh.obj").write_text(text)
        stored = read_mesh(staging / "mesh.obj")  # hulls keyed on the mesh as it will load
        hulls = decompose(stored, config, progress=progress, label=name)
        save_hulls(staging / "hulls.npz", hulls)
        meta = {
            "name": name,
            "category": category,
            "mass": float(mass) if mass is not None else DEFAULT_MASS,
            "parts": {},
            "mesh": "mesh.obj",
            "source": str(source),
            "source_sha256": _file_sha256(source),
            "source_scale": scale,
            "source_repairs": repairs,
            "hulls": {"file": "hulls.npz", "count": len(hulls.hulls), **hulls.params},
        }
        (staging / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
        if target.exists():
            shutil.rmtree(target)
        staging.rename(target)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return load_object(name, decomposition=config, progress=progress)


def _file_sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def ensure_registered(
    mesh_path: str | Path,
    name: str,
    *,
    mass: float,
    scale: float = 1.0,
    category: str = "object",
    progress: bool = True,
) -> bool:
    """Register ``mesh_path`` as ``name`` unless it is registered already from that file.

    A registered object whose source file (by content) and scale match is kept; if its
    mass differs, its meta.json is rewritten with the new mass, and stale hulls are
    refreshed (:func:`refresh_object`). Otherwise the mesh is (re-)registered, its hulls
    coming from the cache when known.

    Args:
        mesh_path: The mesh file.
        name: Registry name.
        mass: Mass in kg.
        scale: File units -> metres.
        category: Free-form category label.
        progress: Show progress while CoACD runs.

    Returns:
        True if the registry changed (registered, re-registered or mass updated).

    Raises:
        AssetError: As :func:`register_object`.
    """
    source = Path(mesh_path).expanduser().resolve()
    if not source.is_file():
        raise AssetError(f"{source}: no such mesh file (for object {name!r})")
    if name in registered_names():
        meta = object_info(name)
        same = (
            meta.get("source_sha256") == _file_sha256(source) and meta.get("source_scale") == scale
        )
        if same:
            changed = meta.get("mass") != float(mass)
            if changed:
                _rewrite_meta(meta, mass=float(mass))
            return refresh_object(name, progress=progress) or changed
    register_object(source, name, scale=scale, mass=mass, category=category, overwrite=True,
                    progress=progress)  # fmt: skip
    return True
