"""Which points lie inside a MuJoCo collision geom (pure geometry on a compiled model).

The solids are those MuJoCo collides: spheres, capsules, cylinders, ellipsoids, boxes,
and meshes as their convex hull (MuJoCo's collision of a mesh geom uses the hull of its
vertices). Used for the solid intersection volume of a grasp.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

__all__ = ["GeomSolids", "convex_halfspaces", "inside_convex"]


def convex_halfspaces(vertices: NDArray) -> NDArray[np.float64]:
    """Half-spaces (F, 4) ``[n, c]`` of the convex hull of ``vertices`` (inside: n.x + c <= 0)."""
    eq = np.asarray(ConvexHull(np.asarray(vertices, dtype=float)).equations, dtype=float)
    # A flat facet comes as several coplanar triangles: keep one plane each.
    _, first = np.unique(np.round(eq, 9), axis=0, return_index=True)
    return eq[np.sort(first)]


def inside_convex(points: NDArray, halfspaces: NDArray, tol: float = 0.0) -> NDArray[np.bool_]:
    """Mask (N,) of ``points`` (N, 3) inside the convex solid given by ``halfspaces``."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    keep = np.arange(len(points))
    # Planes in blocks, dropping the points already outside: most candidates leave early.
    for start in range(0, len(halfspaces), 8):
        if not len(keep):
            break
        h = halfspaces[start : start + 8]
        keep = keep[np.all(points[keep] @ h[:, :3].T + h[:, 3] <= tol, axis=1)]
    mask = np.zeros(len(points), dtype=bool)
    mask[keep] = True
    return mask


class GeomSolids:
    """Inside tests for the collision geoms of one compiled model.

    Args:
        model: The compiled model; mesh hulls are computed once per mesh and kept.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self._hulls: dict[int, NDArray[np.float64]] = {}

    def _mesh_halfspaces(self, mesh_id: int) -> NDArray[np.float64]:
        if mesh_id not in self._hulls:
            m = self.model
            start, count = m.mesh_vertadr[mesh_id], m.mesh_vertnum[mesh_id]
            self._hulls[mesh_id] = convex_halfspaces(m.mesh_vert[start : start + count])
        return self._hulls[mesh_id]

    def aabb(self, data: mujoco.MjData, geom: int) -> NDArray[np.float64]:
        """Tight world bounding box ``[[lo], [hi]]`` (2, 3) of geom ``geom``."""
        m = self.model
        c, R = data.geom_xpos[geom], data.geom_xmat[geom].reshape(3, 3)
        size, kind = m.geom_size[geom], m.geom_type[geom]
        T = mujoco.mjtGeom
        if kind == T.mjGEOM_MESH:
            mesh = int(m.geom_dataid[geom])
            start, count = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
            world = m.mesh_vert[start : start + count] @ R.T + c
            return np.stack([world.min(axis=0), world.max(axis=0)])
        if kind == T.mjGEOM_SPHERE:
            half = np.full(3, size[0])
        elif kind == T.mjGEOM_CAPSULE:
            half = np.abs(R[:, 2]) * size[1] + size[0]
        elif kind == T.mjGEOM_CYLINDER:
            half = np.abs(R) @ np.array([size[0], size[0], size[1]])
        elif kind in (T.mjGEOM_BOX, T.mjGEOM_ELLIPSOID):
            half = np.abs(R) @ size[:3]
        else:
            half = np.full(3, m.geom_rbound[geom])
        return np.stack([c - half, c + half])

    def inside(self, data: mujoco.MjData, geom: int, points: NDArray) -> NDArray[np.bool_]:
        """Mask (N,) of world ``points`` (N, 3) inside geom ``geom`` at ``data``'s kinematics.

        Raises:
            ValueError: The geom's type has no solid (plane, height field, SDF).
        """
        m = self.model
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        mask = np.zeros(len(points), dtype=bool)
        centre = data.geom_xpos[geom]
        near = np.sum((points - centre) ** 2, axis=1) <= m.geom_rbound[geom] ** 2 + 1e-12
        if not near.any():
            return mask
        local = (points[near] - centre) @ data.geom_xmat[geom].reshape(3, 3)
        size, kind = m.geom_size[geom], m.geom_type[geom]
        T = mujoco.mjtGeom
        if kind == T.mjGEOM_SPHERE:
            hit = np.sum(local**2, axis=1) <= size[0] ** 2
        elif kind == T.mjGEOM_CAPSULE:
            z = np.clip(local[:, 2], -size[1], size[1])
            d2 = local[:, 0] ** 2 + local[:, 1] ** 2 + (local[:, 2] - z) ** 2
            hit = d2 <= size[0] ** 2
        elif kind == T.mjGEOM_CYLINDER:
            hit = (local[:, 0] ** 2 + local[:, 1] ** 2 <= size[0] ** 2) & (
                np.abs(local[:, 2]) <= size[1]
            )
        elif kind == T.mjGEOM_ELLIPSOID:
            hit = np.sum((local / size) ** 2, axis=1) <= 1.0
        elif kind == T.mjGEOM_BOX:
            hit = np.all(np.abs(local) <= size, axis=1)
        elif kind == T.mjGEOM_MESH:
            hit = inside_convex(local, self._mesh_halfspaces(int(m.geom_dataid[geom])))
        else:
            raise ValueError(
                f"geom {geom} has type {mujoco.mjtGeom(kind).name}, which has no solid"
            )
        mask[np.flatnonzero(near)[hit]] = True
        return mask

    def inside_any(self, data: mujoco.MjData, geoms: NDArray, points: NDArray) -> NDArray[np.bool_]:
        """Mask (N,) of world ``points`` inside at least one of ``geoms``."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        mask = np.zeros(len(points), dtype=bool)
        for g in np.asarray(geoms, dtype=int):
            rest = ~mask
            if not rest.any():
                break
            mask[np.flatnonzero(rest)[self.inside(data, int(g), points[rest])]] = True
        return mask
