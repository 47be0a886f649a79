"""Objects: meshes in, convex hulls out, MuJoCo bodies, and the bundled household set.

An object is either bundled (``assets/objects/<name>/meta.json``), registered by the user
(``<data_dir>/objects/<name>/meta.json``, see :func:`register_object` and
``semgrasp-env objects add``) or a mesh file path. :func:`load_object` turns any of them into
an :class:`ObjectAsset` (mesh, convex hulls, mass, friction, part labels) and
:func:`add_to_spec` puts one into a ``mujoco.MjSpec`` as a free body.

Modules: ``mesh_io`` (reading and validating meshes), ``decomposition`` (CoACD and
the hull cache), ``asset`` (:class:`ObjectAsset`), ``registry`` (names, loading, registering),
``body`` (MuJoCo body), ``fidelity`` (hull-vs-solid volume metrics).

Importing this package is cheap: the heavy parts (trimesh, CoACD, MuJoCo) load on first use.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING

from semgrasp_env._interrupts import deferred_interrupt
from semgrasp_env.paths import assets_dir, data_dir

__all__ = [
    "DEFAULT_FRICTION",
    "DEFAULT_MASS",
    "MESH_SUFFIXES",
    "DecompositionConfig",
    "HullSet",
    "ObjectAsset",
    "add_to_spec",
    "decompose",
    "is_mesh_path",
    "load_mesh",
    "load_object",
    "object_info",
    "object_names",
    "read_mesh",
    "refresh_object",
    "register_object",
    "save_hulls",
]

#: File suffixes read as meshes (through trimesh).
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")

_LAZY = {
    "DEFAULT_FRICTION": "asset",
    "DEFAULT_MASS": "asset",
    "ObjectAsset": "asset",
    "DecompositionConfig": "decomposition",
    "HullSet": "decomposition",
    "decompose": "decomposition",
    "save_hulls": "decomposition",
    "load_mesh": "mesh_io",
    "read_mesh": "mesh_io",
    "load_object": "registry",
    "object_info": "registry",
    "refresh_object": "registry",
    "register_object": "registry",
    "add_to_spec": "body",
}

if TYPE_CHECKING:  # pragma: no cover
    from semgrasp_env.objects.asset import DEFAULT_FRICTION, DEFAULT_MASS, ObjectAsset
    from semgrasp_env.objects.body import add_to_spec
    from semgrasp_env.objects.decomposition import (
        DecompositionConfig,
        HullSet,
        decompose,
        save_hulls,
    )
    from semgrasp_env.objects.mesh_io import load_mesh, read_mesh
    from semgrasp_env.objects.registry import (
        load_object,
        object_info,
        refresh_object,
        register_object,
    )


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    # The submodules import trimesh, whose optional imports would swallow a Ctrl-C.
    with deferred_interrupt():
        value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def is_mesh_path(value: str) -> bool:
    """Whether an ``object`` value is a mesh path (has a mesh suffix or a path separator)."""
    return "/" in value or "\\" in value or Path(value).suffix.lower() in MESH_SUFFIXES


def object_names() -> list[str]:
    """Return the sorted names of the bundled and user-registered objects."""
    names: set[str] = set()
    for root in (assets_dir() / "objects", data_dir("objects")):
        if root.is_dir():
            names.update(p.parent.name for p in root.glob("*/meta.json"))
    return sorted(names)
