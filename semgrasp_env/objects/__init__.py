"""Objects: the names a grasp file may use for its ``object`` field.

An object is either bundled (``assets/objects/<name>/meta.json``) or registered by the
user (``<data_dir>/objects/<name>/meta.json``). Grasp files may also give a mesh path.
"""

from __future__ import annotations

from pathlib import Path

from semgrasp_env.paths import assets_dir, data_dir

__all__ = ["MESH_SUFFIXES", "is_mesh_path", "object_names"]

#: File suffixes read as meshes (through trimesh).
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")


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
