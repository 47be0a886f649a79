"""How well a set of convex hulls reproduces a solid: exact volumes with manifold3d.

Used to choose the CoACD threshold (``benchmarks/objects.py``) and by the tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import trimesh

from semgrasp_env.objects.asset import closest_faces

__all__ = ["HullFidelity", "hull_fidelity"]


class HullFidelity(NamedTuple):
    """Volume agreement of a hull set H with a solid S (exact boolean volumes).

    Volumes are exact (manifold3d booleans); surface distances come from ``samples`` points
    drawn uniformly (fixed seed) on each surface and their exact nearest points on the other.

    Attributes:
        iou: vol(S ∩ H) / vol(S ∪ H); 1 is perfect.
        excess: vol(H \\ S) / vol(S): collision volume where the object has none (a filled
            mug cavity, a webbed handle), as a fraction of the object's volume.
        missing: vol(S \\ H) / vol(S): object volume no hull covers.
        surface_mean: Mean distance by which the collision surface (boundary of H) stands
            out of the object (m; samples inside the object count 0): how far from the
            object a finger touching the hulls may be.
        surface_p95: 95th percentile of that distance (m).
        coverage_p95: 95th percentile distance from the object's surface outside H to the
            collision surface (m; covered samples count 0): object surface the hulls miss.
    """

    iou: float
    excess: float
    missing: float
    surface_mean: float
    surface_p95: float
    coverage_p95: float


def _solid(vertices: np.ndarray, faces: np.ndarray):
    import manifold3d as m3d

    mesh = m3d.Mesh(
        vert_properties=np.ascontiguousarray(vertices, dtype=np.float32),
        tri_verts=np.ascontiguousarray(faces, dtype=np.uint32),
    )
    return m3d.Manifold(mesh)


def hull_fidelity(
    mesh: trimesh.Trimesh, hulls: Sequence[trimesh.Trimesh], samples: int = 2000
) -> HullFidelity:
    """Volume IoU, excess and missing fractions and surface distances of ``hulls`` vs ``mesh``.

    Args:
        mesh: A closed solid.
        hulls: Convex pieces in the same frame.
        samples: Surface points per direction for the distance figures.

    Returns:
        The :class:`HullFidelity`.
    """
    import manifold3d as m3d

    solid = _solid(mesh.vertices, mesh.faces)
    pieces = [m3d.Manifold.hull_points(np.asarray(h.vertices, dtype=np.float64)) for h in hulls]
    union = m3d.Manifold.batch_boolean(pieces, m3d.OpType.Add)
    v_solid = solid.volume() if solid.volume() > 0 else float(mesh.volume)
    v_union = union.volume()
    v_inter = (solid ^ union).volume()
    out = union.to_mesh()
    boundary = trimesh.Trimesh(np.asarray(out.vert_properties[:, :3], dtype=float),
                               np.asarray(out.tri_verts), process=False)  # fmt: skip
    rng = np.random.default_rng(0)
    points = _sample(boundary, samples, rng)
    face, to_mesh, nearest = closest_faces(mesh, points)
    outside = np.einsum("ij,ij->i", points - nearest, mesh.face_normals[face]) > 0
    to_mesh = np.where(outside, to_mesh, 0.0)
    points = _sample(mesh, samples, rng)
    to_hulls = closest_faces(boundary, points)[1]
    to_hulls = np.where(_inside_any(points, hulls), 0.0, to_hulls)
    return HullFidelity(
        iou=float(v_inter / (v_solid + v_union - v_inter)),
        excess=float((v_union - v_inter) / v_solid),
        missing=float((v_solid - v_inter) / v_solid),
        surface_mean=float(to_mesh.mean()),
        surface_p95=float(np.percentile(to_mesh, 95)),
        coverage_p95=float(np.percentile(to_hulls, 95)),
    )


def _inside_any(points: np.ndarray, hulls: Sequence[trimesh.Trimesh]) -> np.ndarray:
    """Whether each point lies in at least one convex hull (half-space test, 1e-6 m slack)."""
    inside = np.zeros(len(points), dtype=bool)
    for hull in hulls:
        offsets = np.einsum("ij,ij->i", hull.face_normals, hull.triangles[:, 0])
        inside |= (points @ hull.face_normals.T - offsets <= 1e-6).all(axis=1)
    return inside


def _sample(src: trimesh.Trimesh, n: int, rng) -> np.ndarray:
    """n points drawn uniformly on the surface of ``src``."""
    area = src.area_faces
    face = rng.choice(len(area), size=n, p=area / area.sum())
    uv = rng.random((n, 2))
    flip = uv.sum(axis=1) > 1
    uv[flip] = 1 - uv[flip]
    tri = src.triangles[face]
    return tri[:, 0] + uv[:, :1] * (tri[:, 1] - tri[:, 0]) + uv[:, 1:] * (tri[:, 2] - tri[:, 0])
