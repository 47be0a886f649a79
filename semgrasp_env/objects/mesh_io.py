"""Reading a mesh file as a usable solid: validation, hole closing, units.

Any OBJ/STL/PLY/GLB/GLTF/OFF file goes through :func:`read_mesh`: scenes are flattened
(node transforms applied, materials ignored), then the result must be a solid a hand can
grasp: triangles present, coordinates finite, a non-zero volume, a closed surface. Holes up
to a quarter of the object's size are closed (a fan from the hole's centroid); anything that
cannot be closed is refused with a message that says how to fix the file.

Units: mesh files carry no units. The caller gives ``scale`` (file units -> metres) and
:func:`check_size` refuses an object whose largest extent after scaling is above
:data:`MAX_EXTENT` or below :data:`MIN_EXTENT`, suggesting the scale that would fix it
(millimetres -> ``scale=0.001`` and so on).

The mesh's own coordinates are the object's canonical frame (the frame grasps are expressed
in): nothing here moves, recentres or rotates it; ``scale`` multiplies about the origin.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from semgrasp_env.errors import MeshError

__all__ = [
    "MAX_EXTENT",
    "MAX_HOLE_FRACTION",
    "MIN_EXTENT",
    "check_size",
    "load_mesh",
    "mesh_from_arrays",
    "read_mesh",
    "suggest_scale",
]

#: Largest allowed extent of an object after scaling (m): bigger is not hand-graspable.
MAX_EXTENT = 0.5
#: Smallest allowed largest extent of an object after scaling (m).
MIN_EXTENT = 0.01
#: Holes whose diameter is at most this fraction of the largest extent are closed.
MAX_HOLE_FRACTION = 0.25

# Suggested scales in order of preference, with the unit they convert from.
_UNITS = (
    (0.001, "millimetres"),
    (0.01, "centimetres"),
    (0.0254, "inches"),
    (1.0, "metres"),
    (0.1, "decimetres"),
    (0.3048, "feet"),
)


def read_mesh(path: str | Path) -> trimesh.Trimesh:
    """Read a mesh file and return it as a validated, closed solid in file units.

    Args:
        path: An OBJ, STL, PLY, GLB, GLTF or OFF file.

    Returns:
        The mesh (vertices merged, degenerate faces removed, normals outward, holes closed),
        in the file's own coordinates and units. ``mesh.metadata["repairs"]`` lists what was
        repaired (empty when nothing was) and ``mesh.metadata["source"]`` the file.

    Raises:
        MeshError: The file is missing, empty, not a mesh, has NaN vertices, too few
            triangles, no volume, or holes that cannot be closed.
    """
    from semgrasp_env.objects import MESH_SUFFIXES

    path = Path(path).expanduser()
    if not path.is_file():
        what = "is a folder" if path.is_dir() else "does not exist"
        raise MeshError(f"{path}: {what}; give the path of a mesh file ({_suffix_list()})")
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(
            f"{path}: {suffix or 'no suffix'!r} is not a mesh format semgrasp-env reads; "
            f"export the object as one of {_suffix_list()}"
        )
    if path.stat().st_size == 0:
        raise MeshError(f"{path}: the file is empty (0 bytes); export the mesh again")
    try:
        loaded = trimesh.load(str(path), process=False)
    except Exception as exc:  # trimesh raises many types for unparsable files
        raise MeshError(
            f"{path}: could not be read as {suffix[1:].upper()} ({type(exc).__name__}: {exc}); "
            "check that the file is a valid mesh (open it in a mesh viewer) or re-export it"
        ) from None
    vertices, faces = _flatten(loaded)
    if len(faces) == 0:
        raise MeshError(
            f"{path}: contains no triangles (a point cloud, lines or an empty scene); "
            "export a triangle mesh of the object's surface"
        )
    return mesh_from_arrays(vertices, faces, source=str(path))


def mesh_from_arrays(vertices, faces, *, source: str = "mesh") -> trimesh.Trimesh:
    """Validate and repair a triangle mesh given as arrays (what :func:`read_mesh` does).

    Args:
        vertices: (V, 3) coordinates.
        faces: (F, 3) vertex indices.
        source: Name used in error messages (a file path).

    Returns:
        The validated closed mesh (see :func:`read_mesh`).

    Raises:
        MeshError: See :func:`read_mesh`.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(
            f"{source}: expected (V, 3) vertices and (F, 3) triangle faces, got "
            f"{vertices.shape} and {faces.shape}; triangulate the mesh before loading it"
        )
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise MeshError(f"{source}: faces refer to vertices that do not exist; re-export it")
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise MeshError(
            f"{source}: {int(bad.sum())} of {len(vertices)} vertices have NaN or infinite "
            "coordinates; fix or remove them in a mesh editor, or re-export the mesh"
        )
    with np.errstate(invalid="ignore", divide="ignore"):  # flat input: 0/0 in trimesh
        mesh = trimesh.Trimesh(vertices, faces, process=True, validate=True)
    if len(mesh.faces) < 4:
        raise MeshError(
            f"{source}: only {len(mesh.faces)} non-degenerate triangle(s); an object must be "
            "a closed surface (at least 4 triangles), not a single face or a flat patch"
        )
    extent = float(mesh.extents.max())
    if not _has_volume(mesh, extent):
        raise MeshError(
            f"{source}: the mesh is flat or degenerate (its points lie on a plane or a line, "
            "so it has no volume); a graspable object must be a solid"
        )
    repairs: list[str] = []
    if not mesh.is_watertight:
        mesh = _close_holes(mesh, source, extent, repairs)
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        repairs.append("made the triangle winding consistent")
    if mesh.volume < 0:
        mesh.invert()
        repairs.append("turned the normals outward")
    if mesh.volume <= 1e-9 * extent**3:
        raise MeshError(
            f"{source}: the closed surface encloses no volume ({mesh.volume:.3g}); the mesh is "
            "degenerate (e.g. two coincident sheets); export the object's solid surface"
        )
    mesh.metadata["repairs"] = repairs
    mesh.metadata["source"] = source
    return mesh


def suggest_scale(extent: float) -> tuple[float, str]:
    """Return the scale (and its unit name) that brings a largest extent into range.

    Args:
        extent: Largest extent of the mesh in file units (before any scale).

    Returns:
        (scale, unit): the first common unit conversion whose result lies within
        [MIN_EXTENT, MAX_EXTENT], else the scale that makes the object 15 cm ("custom").
    """
    for scale, unit in _UNITS:
        if MIN_EXTENT <= extent * scale <= MAX_EXTENT:
            return scale, unit
    return float(f"{0.15 / extent:.3g}"), "custom"


def check_size(mesh: trimesh.Trimesh, scale: float, source: str) -> None:
    """Refuse a mesh whose largest extent after ``scale`` is outside the graspable range.

    Raises:
        MeshError: With the scale that would fix it.
    """
    if not np.isfinite(scale) or scale <= 0:
        raise MeshError(f"{source}: scale must be a positive number, got {scale!r}")
    raw = float(mesh.extents.max())
    extent = raw * scale
    if MIN_EXTENT <= extent <= MAX_EXTENT:
        return
    limit = (
        f"above the {MAX_EXTENT} m limit for a hand-held object"
        if extent > MAX_EXTENT
        else f"below the {MIN_EXTENT * 100:g} cm minimum"
    )
    fix, unit = suggest_scale(raw)
    hint = f"if the file is in {unit} use scale={fix:g}" if unit != "custom" else (
        f"use e.g. scale={fix:g}"
    )  # fmt: skip
    raise MeshError(
        f"{source}: largest extent {extent:.4g} m (file units x scale {scale:g}) is {limit}; "
        f"{hint} (largest extent then {raw * fix:.3g} m)"
    )


def load_mesh(path: str | Path, *, scale: float = 1.0) -> trimesh.Trimesh:
    """Read, validate and scale a mesh file (:func:`read_mesh` then :func:`check_size`).

    Args:
        path: Mesh file.
        scale: File units -> metres (0.001 for millimetres), about the origin.

    Returns:
        The validated mesh in metres, in the file's own frame.

    Raises:
        MeshError: See :func:`read_mesh` and :func:`check_size`.
    """
    mesh = read_mesh(path)
    check_size(mesh, scale, str(path))
    if scale != 1.0:
        mesh.apply_scale(scale)
    return mesh


# ----------------------------------------------------------------------------- internals
def _suffix_list() -> str:
    from semgrasp_env.objects import MESH_SUFFIXES

    return ", ".join(MESH_SUFFIXES)


def _flatten(loaded) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of every triangle geometry in a Trimesh or Scene (world frame)."""
    if isinstance(loaded, trimesh.Scene):
        meshes = []
        for node in loaded.graph.nodes_geometry:
            transform, geom_name = loaded.graph[node]
            geom = loaded.geometry[geom_name]
            if isinstance(geom, trimesh.Trimesh) and len(geom.faces):
                meshes.append(geom.copy().apply_transform(transform))
        loaded = trimesh.util.concatenate(meshes) if meshes else None
    if not isinstance(loaded, trimesh.Trimesh):
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.asarray(loaded.vertices), np.asarray(loaded.faces)


def _has_volume(mesh: trimesh.Trimesh, extent: float) -> bool:
    if extent <= 0:
        return False
    try:
        with np.errstate(invalid="ignore", divide="ignore"):  # 0/0 for a flat hull
            hull = mesh.convex_hull
            return bool(hull.volume > 1e-6 * extent**3)
    except Exception:  # qhull fails on coplanar/colinear input
        return False


def _close_holes(
    mesh: trimesh.Trimesh, source: str, extent: float, repairs: list[str]
) -> trimesh.Trimesh:
    """Close every boundary loop no wider than MAX_HOLE_FRACTION x extent, else refuse."""
    edges = mesh.edges_sorted
    _, inverse, counts = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    per_edge = counts[inverse.ravel()]
    if (counts > 2).any():
        raise MeshError(
            f"{source}: the surface is not a manifold ({int((counts > 2).sum())} edges are "
            "shared by more than two triangles); repair it in a mesh editor (e.g. MeshLab "
            "'Repair non manifold edges', Blender 3D-Print Toolbox 'Make Manifold')"
        )
    directed = mesh.edges[per_edge == 1]
    loops = _boundary_loops(directed)
    if loops is None:
        raise MeshError(
            f"{source}: the surface has open boundaries that touch each other and cannot be "
            "closed automatically; close the holes in a mesh editor (MeshLab 'Close Holes', "
            "Blender 'Fill') and try again"
        )
    vertices = mesh.vertices
    widths = [float(np.ptp(vertices[loop], axis=0).max()) for loop in loops]
    too_big = [w for w in widths if w > MAX_HOLE_FRACTION * extent]
    if too_big:
        raise MeshError(
            f"{source}: the surface is not closed: {len(loops)} hole(s), the largest "
            f"{max(widths):.3g} (file units) across, more than {MAX_HOLE_FRACTION:.0%} of the "
            f"object's size ({extent:.3g}), so it is not closed automatically; close it in a "
            "mesh editor (MeshLab 'Close Holes', Blender 'Fill') or export a watertight mesh"
        )
    new_vertices = [vertices]
    new_faces = [mesh.faces]
    next_index = len(vertices)
    for loop in loops:
        # Existing faces traverse the boundary a->b; the patch must traverse it b->a.
        if len(loop) == 3:
            new_faces.append(np.array([[loop[2], loop[1], loop[0]]]))
            continue
        centre = vertices[loop].mean(axis=0)
        new_vertices.append(centre[None])
        ring = np.asarray(loop)
        new_faces.append(np.column_stack([np.full(len(ring), next_index), np.roll(ring, -1), ring]))
        next_index += 1
    closed = trimesh.Trimesh(np.vstack(new_vertices), np.vstack(new_faces), process=True)
    trimesh.repair.fix_normals(closed)
    if not closed.is_watertight:
        raise MeshError(
            f"{source}: the surface is not closed and closing its {len(loops)} hole(s) did not "
            "make it watertight; repair it in a mesh editor (MeshLab 'Close Holes') first"
        )
    repairs.append(f"closed {len(loops)} hole(s) (largest {max(widths):.3g} file units across)")
    return closed


def _boundary_loops(directed: np.ndarray) -> list[list[int]] | None:
    """Ordered vertex loops of directed boundary edges, or None where loops touch."""
    following: dict[int, int] = {}
    for a, b in directed.tolist():
        if a in following:
            return None
        following[a] = b
    loops: list[list[int]] = []
    seen: set[int] = set()
    for start in following:
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        current = following[start]
        while current != start:
            if current in seen or current not in following:
                return None
            loop.append(current)
            seen.add(current)
            current = following[current]
        loops.append(loop)
    return loops
