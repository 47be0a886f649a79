"""ObjectAsset: one object ready for simulation (mesh, convex hulls, mass, friction, parts).

Everything is in the object's canonical frame, the frame grasps are expressed in (the mesh
file's own coordinates times ``scale``): metres, nothing recentred.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from semgrasp_env.errors import AssetError

__all__ = ["DEFAULT_FRICTION", "DEFAULT_MASS", "ObjectAsset"]

#: Object mass when neither the caller nor the object's metadata gives one (kg); the
#: SemGrasp lift protocol's value.
DEFAULT_MASS = 0.3

#: MuJoCo friction of object hulls: (sliding, torsional, rolling). Sliding 0.8 is a middle
#: value of measured fingertip-skin friction on plastic, ceramic, glass and cardboard
#: (roughly 0.4-1.2); torsional 0.005 m and rolling 0.0001 m are MuJoCo's defaults.
#: MuJoCo takes the element-wise maximum of the two geoms' friction in a contact (unless
#: geom priorities say otherwise), so a hand or table with higher friction wins. An object's
#: ``meta.json`` may set ``"friction"`` (a number for sliding, or all three).
DEFAULT_FRICTION = (0.8, 0.005, 0.0001)


@dataclass(frozen=True, eq=False)
class ObjectAsset:
    """An object ready to put into a scene (build with :func:`load_object`).

    Attributes:
        name: Object name (bundled/registered name, or the mesh file's stem).
        mesh: The closed surface in the canonical frame (m). Visual geometry, inertia and
            part labels come from it. Do not move it: grasps are expressed in this frame.
        hulls: Convex pieces approximating ``mesh`` (same frame): the collision geometry.
        mass: Mass (kg).
        friction: MuJoCo (sliding, torsional, rolling) friction of the hulls.
        category: Object category ("mug", "bottle", ...; "object" when unknown).
        parts: Part name -> indices of ``mesh`` faces; empty for single-part objects.
        metadata: Everything else known (the object's meta.json, source file, repairs,
            hull parameters, scale).
    """

    name: str
    mesh: trimesh.Trimesh
    hulls: tuple[trimesh.Trimesh, ...]
    mass: float = DEFAULT_MASS
    friction: tuple[float, float, float] = DEFAULT_FRICTION
    category: str = "object"
    parts: Mapping[str, np.ndarray] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise AssetError(f"object {self.name!r}: mass must be a positive number of kg, "
                             f"got {self.mass!r}")  # fmt: skip
        friction = np.asarray(self.friction, dtype=float)
        if friction.shape != (3,) or not np.isfinite(friction).all() or (friction < 0).any():
            raise AssetError(f"object {self.name!r}: friction must be 3 non-negative numbers "
                             f"(sliding, torsional, rolling), got {self.friction!r}")  # fmt: skip
        if not self.hulls:
            raise AssetError(f"object {self.name!r}: has no convex hulls")
        n_faces = len(self.mesh.faces)
        for part, faces in self.parts.items():
            faces = np.asarray(faces)
            if faces.size and (faces.min() < 0 or faces.max() >= n_faces):
                raise AssetError(f"object {self.name!r}: part {part!r} refers to faces beyond "
                                 f"the mesh's {n_faces}; regenerate its meta.json")  # fmt: skip

    @property
    def part_labels(self) -> np.ndarray:
        """Per-face part name (object array of str, None where a face has no part)."""
        labels = np.full(len(self.mesh.faces), None, dtype=object)
        for part, faces in self.parts.items():
            labels[np.asarray(faces, dtype=np.int64)] = part
        return labels

    @property
    def bottom_z(self) -> float:
        """Lowest z of the mesh in the canonical frame (m); upright on a table at height
        ``h`` the frame's origin is at ``h - bottom_z``."""
        return float(self.mesh.bounds[0, 2])

    @property
    def hull_bottom_z(self) -> float:
        """Lowest z of the collision hulls in the canonical frame (m): where the object
        touches a table when upright (hulls may sit a fraction of a mm inside the mesh)."""
        return float(min(h.vertices[:, 2].min() for h in self.hulls))

    def inertia(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre of mass (3,) and inertia tensor about it (3, 3), canonical frame.

        Computed from the closed mesh as a uniform-density solid of mass :attr:`mass`
        (kg m^2).
        """
        density = self.mass / float(self.mesh.volume)
        com = np.asarray(self.mesh.center_mass, dtype=float)
        tensor = np.asarray(self.mesh.moment_inertia, dtype=float) * density
        # trimesh's moment_inertia uses its own density (1 unless set): undo it.
        tensor = tensor / float(self.mesh.density)
        return com, tensor

    def part_at(self, points, max_distance: float = 0.005) -> list[str | None]:
        """The part of the surface nearest each point.

        Args:
            points: (N, 3) or (3,) points in the canonical frame (m), e.g. contact points.
            max_distance: Points farther than this from the surface (m) get None.

        Returns:
            One entry per point: the part name, or None when the object has no parts or
            the point is farther than ``max_distance`` from the surface.
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        if points.ndim != 2 or points.shape[1] != 3:
            raise AssetError(f"part_at expects (N, 3) points, got shape {points.shape}")
        if not self.parts:
            return [None] * len(points)
        face, distance, _ = closest_faces(self.mesh, points)
        labels = self.part_labels
        return [
            labels[f] if d <= max_distance else None
            for f, d in zip(face.tolist(), distance.tolist(), strict=True)
        ]


def closest_faces(
    mesh: trimesh.Trimesh, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest face of ``mesh``, the distance to it (m) and the nearest point, per point.

    Exact (every face is tested, O(N F) in chunks); meant for the few-thousand-face object
    meshes and up to thousands of points.
    """
    triangles = np.asarray(mesh.triangles)
    n_faces = len(triangles)
    chunk = max(1, 2_000_000 // n_faces)
    faces_out = np.empty(len(points), dtype=np.int64)
    dist_out = np.empty(len(points))
    point_out = np.empty((len(points), 3))
    for start in range(0, len(points), chunk):
        block = points[start : start + chunk]
        tri = np.tile(triangles, (len(block), 1, 1))
        pts = np.repeat(block, n_faces, axis=0)
        closest = trimesh.triangles.closest_point(tri, pts)
        dist = np.linalg.norm(closest - pts, axis=1).reshape(len(block), n_faces)
        best = dist.argmin(axis=1)
        rows = np.arange(len(block))
        faces_out[start : start + len(block)] = best
        dist_out[start : start + len(block)] = dist[rows, best]
        point_out[start : start + len(block)] = closest.reshape(len(block), n_faces, 3)[rows, best]
    return faces_out, dist_out, point_out
