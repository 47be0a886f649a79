"""Signed distance of an object mesh: an exact grid, trilinear queries in numpy and torch.

The grid holds exact distances to the mesh (closest point over candidate triangles of a
finely subdivided copy), signed with angle-weighted pseudonormals (Bærentzen & Aanæs 2005:
the sign of ``(p - c) · n`` where ``n`` is the pseudonormal of the face, edge or vertex that
holds the closest point ``c``). That sign is exact for closed, consistently oriented meshes
and degrades locally (near a hole) otherwise. Negative inside, metres.

Queries interpolate trilinearly; outside the grid the distance grows by the distance to
the grid box, so far points are pulled back towards the object. Grids are cached on disk
(``cache_dir("sdf")``) keyed by the mesh and the voxel size.
"""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from semgrasp_env.errors import AssetError
from semgrasp_env.paths import cache_dir

__all__ = ["ClosestPoints", "MeshSDF", "closest_points_on_mesh"]

#: Bump when the grid computation changes (invalidates cached grids).
_CACHE_VERSION = 1
#: Candidate triangles examined per query point (nearest centroids of the subdivided mesh).
_CANDIDATES = 8
#: Coarse grid step (in voxels) and the band around the surface (metres) computed exactly.
_COARSE_STEP = 4
_EXACT_BAND_M = 0.008


class ClosestPoints(NamedTuple):
    """Closest points on a mesh.

    Attributes:
        points: Closest surface points (N, 3), metres.
        distance: Signed distance of each query point (N,), metres, negative inside.
        normal: Outward unit pseudonormal at each closest point (N, 3).
    """

    points: NDArray[np.float64]
    distance: NDArray[np.float64]
    normal: NDArray[np.float64]


class _Surface:
    """A subdivided mesh with pseudonormals and a centroid KD-tree."""

    def __init__(self, mesh: trimesh.Trimesh, max_edge: float) -> None:
        v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge)
        fine = trimesh.Trimesh(v, f, process=True)
        self.vertices = np.asarray(fine.vertices, dtype=float)
        self.faces = np.asarray(fine.faces)
        tri = self.vertices[self.faces]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area2 = np.linalg.norm(cross, axis=1)
        keep = area2 > 1e-14
        self.faces, tri, cross, area2 = self.faces[keep], tri[keep], cross[keep], area2[keep]
        self.tri = tri
        self.face_normal = cross / area2[:, None]
        fine = trimesh.Trimesh(self.vertices, self.faces, process=False)
        angles = fine.face_angles
        vn = np.zeros_like(self.vertices)
        for k in range(3):
            np.add.at(vn, self.faces[:, k], self.face_normal * angles[:, k : k + 1])
        self.vertex_normal = _unit(vn)
        en = np.zeros((len(fine.edges_unique), 3))
        fue = fine.faces_unique_edges
        for k in range(3):
            np.add.at(en, fue[:, k], self.face_normal)
        self.edge_normal = _unit(en)
        self.face_edges = fue
        self.tree = cKDTree(tri.mean(axis=1))
        self.max_edge = max_edge

    def closest(self, points: NDArray[np.float64], chunk: int = 65536) -> ClosestPoints:
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        k = min(_CANDIDATES, len(self.faces))
        out_p = np.empty_like(points)
        out_d = np.empty(len(points))
        out_n = np.empty_like(points)
        for s in range(0, len(points), chunk):
            p = points[s : s + chunk]
            _, cand = self.tree.query(p, k=k)
            cand = cand.reshape(len(p), k)
            tri = self.tri[cand]  # (n, k, 3, 3)
            cp, feat = _closest_on_triangles(p[:, None, :], tri[..., 0, :], tri[..., 1, :],
                                             tri[..., 2, :])  # fmt: skip
            dist2 = np.sum((p[:, None, :] - cp) ** 2, axis=-1)
            best = np.argmin(dist2, axis=1)
            rows = np.arange(len(p))
            face = cand[rows, best]
            c = cp[rows, best]
            ft = feat[rows, best]
            normal = self.face_normal[face].copy()
            is_edge = (ft >= 1) & (ft <= 3)
            normal[is_edge] = self.edge_normal[self.face_edges[face[is_edge], ft[is_edge] - 1]]
            is_vert = ft >= 4
            normal[is_vert] = self.vertex_normal[self.faces[face[is_vert], ft[is_vert] - 4]]
            diff = p - c
            dist = np.sqrt(dist2[rows, best])
            sign = np.where(np.einsum("ij,ij->i", diff, normal) < 0.0, -1.0, 1.0)
            out_p[s : s + chunk] = c
            out_d[s : s + chunk] = sign * dist
            out_n[s : s + chunk] = normal
        return ClosestPoints(out_p, out_d, out_n)


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-300)


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def _closest_on_triangles(p, a, b, c):
    """Closest points of p on triangles abc (Ericson, Real-Time Collision Detection 5.1.5).

    Returns ``(points, feature)`` with feature 0 = face interior, 1-3 = edge (v0v1, v1v2,
    v2v0), 4-6 = vertex v0, v1, v2.
    """
    shape = np.broadcast_shapes(p.shape, a.shape)
    p = np.broadcast_to(p, shape)
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        v_face, w_face = vb * denom, vc * denom
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    out = a + ab * v_face[..., None] + ac * w_face[..., None]
    feat = np.zeros(shape[:-1], dtype=np.int64)
    # Apply regions in reverse precedence so the first matching test (Ericson's order) wins.
    regions = [
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), 2, lambda: b + (c - b) * t_bc[..., None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), 3, lambda: a + ac * t_ac[..., None]),
        ((d6 >= 0) & (d5 <= d6), 6, lambda: c),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), 1, lambda: a + ab * t_ab[..., None]),
        ((d3 >= 0) & (d4 <= d3), 5, lambda: b),
        ((d1 <= 0) & (d2 <= 0), 4, lambda: a),
    ]
    for mask, code, point in regions:
        if mask.any():
            out = np.where(mask[..., None], point(), out)
            feat = np.where(mask, code, feat)
    return out, feat


def _mesh_key(mesh: trimesh.Trimesh, voxel: float, padding: float) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    h.update(np.array([voxel, padding, _CACHE_VERSION], dtype=np.float64).tobytes())
    return h.hexdigest()[:24]


def _check_mesh(mesh: trimesh.Trimesh) -> None:
    if not isinstance(mesh, trimesh.Trimesh):
        raise AssetError(
            f"expected a trimesh.Trimesh, got {type(mesh).__name__}; load meshes with "
            "trimesh.load(path, force='mesh')"
        )
    if len(mesh.faces) == 0:
        raise AssetError("the mesh has no faces; give a triangle mesh of the object")
    if not np.all(np.isfinite(mesh.vertices)):
        raise AssetError("the mesh has NaN or inf vertices; repair or re-export it")
    extent = float(np.max(mesh.extents))
    if extent > 1.0:
        raise AssetError(
            f"the mesh is {extent:.1f} units across, too large for a hand-held object in "
            "metres; was it exported in millimetres? scale it by 0.001"
        )
    if extent < 0.005:
        raise AssetError(
            f"the mesh is {1000 * extent:.2f} mm across, too small to grasp; check its units"
        )


class MeshSDF:
    """Signed distance field of a mesh on a regular grid (metres, negative inside).

    Args:
        mesh: The object's triangle mesh in its canonical frame (closed, outward normals).
        voxel_m: Grid spacing, metres; raised when the grid would exceed ``max_cells``.
        padding_m: Margin of the grid around the mesh's bounds, metres.
        max_cells: Largest number of grid points.
        cache: Whether to read/write the grid from/to ``cache_dir("sdf")``.

    Raises:
        AssetError: The mesh is empty, not finite or not in metres.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        *,
        voxel_m: float = 0.002,
        padding_m: float = 0.03,
        max_cells: int = 1_500_000,
        cache: bool = True,
    ) -> None:
        _check_mesh(mesh)
        if not mesh.is_watertight:
            warnings.warn(
                "the object mesh is not watertight: the inside/outside sign of its distance "
                "field may be wrong near holes (repair it, e.g. trimesh.repair.fill_holes)",
                stacklevel=2,
            )
        self.mesh = mesh
        lo = mesh.bounds[0] - padding_m
        hi = mesh.bounds[1] + padding_m
        voxel = float(voxel_m)
        while np.prod(np.ceil((hi - lo) / voxel) + 1) > max_cells:
            voxel *= 1.1
        shape = np.ceil((hi - lo) / voxel).astype(int) + 1
        self.origin = lo
        self.voxel = voxel
        self.shape = tuple(int(s) for s in shape)
        self._surface: _Surface | None = None
        key = _mesh_key(mesh, voxel, padding_m)
        path = cache_dir("sdf") / f"{key}.npy" if cache else None
        grid = _read_grid(path, self.shape)
        if grid is None:
            grid = self._compute_grid().astype(np.float32)
            if path is not None:
                _write_grid(path, grid)
        self.grid = grid
        self._torch_grid = None

    def _compute_grid(self) -> NDArray[np.float64]:
        """Exact distances near the surface, coarse-grid interpolation far from it."""
        shape = np.array(self.shape)
        axes = [self.origin[i] + self.voxel * np.arange(shape[i]) for i in range(3)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        step = _COARSE_STEP
        coarse_shape = (shape - 1) // step + 2
        coarse_axes = [self.origin[i] + self.voxel * step * np.arange(coarse_shape[i])
                       for i in range(3)]  # fmt: skip
        coarse_pts = np.stack(np.meshgrid(*coarse_axes, indexing="ij"), axis=-1).reshape(-1, 3)
        coarse = self.surface.closest(coarse_pts).distance.reshape(coarse_shape)
        # Trilinear upsampling of the coarse grid to every fine point.
        u = (pts - self.origin) / (self.voxel * step)
        i0 = np.minimum(np.floor(u).astype(int), coarse_shape - 2)
        dist = _trilinear(coarse, i0, u - i0)
        # Exact values within the band, widened by the interpolation error of the coarse
        # grid (at most half a coarse cell diagonal for a 1-Lipschitz distance).
        band = _EXACT_BAND_M + 0.5 * np.sqrt(3.0) * self.voxel * step
        near = np.abs(dist) < band
        dist[near] = self.surface.closest(pts[near]).distance
        return dist.reshape(self.shape)

    @property
    def surface(self) -> _Surface:
        """The subdivided mesh used for exact closest-point queries."""
        if self._surface is None:
            self._surface = _surface_of(self.mesh)
        return self._surface

    def closest(self, points: ArrayLike) -> ClosestPoints:
        """Exact closest points, signed distances and pseudonormals (no grid) of (N, 3)."""
        return self.surface.closest(np.asarray(points, dtype=float))

    def __call__(self, points: ArrayLike) -> NDArray[np.float64]:
        """Interpolated signed distance of points (..., 3) -> (...), metres."""
        p = np.asarray(points, dtype=float)
        return self._interp_np(p.reshape(-1, 3)).reshape(p.shape[:-1])

    def _interp_np(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        hi = self.origin + self.voxel * (np.array(self.shape) - 1)
        clamped = np.clip(p, self.origin, hi)
        outside = np.linalg.norm(p - clamped, axis=-1)
        u = (clamped - self.origin) / self.voxel
        i0 = np.clip(np.floor(u).astype(int), 0, np.array(self.shape) - 2)
        return _trilinear(self.grid, i0, u - i0) + outside

    def torch(self, points):
        """Interpolated signed distance of a torch tensor of points (..., 3) (differentiable).

        Returns a tensor of shape (...) in the points' dtype.
        """
        import torch

        if self._torch_grid is None:
            self._torch_grid = torch.from_numpy(self.grid.astype(np.float64)).reshape(-1)
        dtype = points.dtype
        g = self._torch_grid.to(dtype)
        shape = points.shape[:-1]
        p = points.reshape(-1, 3)
        origin = torch.as_tensor(self.origin, dtype=dtype)
        n = torch.as_tensor(self.shape, dtype=dtype)
        hi = origin + self.voxel * (n - 1)
        clamped = torch.minimum(torch.maximum(p, origin), hi)
        outside = torch.sqrt(torch.sum((p - clamped) ** 2, dim=-1) + 1e-18) - 1e-9
        u = (clamped - origin) / self.voxel
        i0 = torch.clamp(torch.floor(u.detach()), min=torch.zeros(3, dtype=dtype), max=n - 2)
        t = u - i0
        i0 = i0.long()
        sy, sz = self.shape[1] * self.shape[2], self.shape[2]
        base = i0[:, 0] * sy + i0[:, 1] * sz + i0[:, 2]
        # Flat indexing into the flattened grid keeps the lookup differentiable in t.
        val = _weighted_corners(t, lambda dx, dy, dz: g[base + dx * sy + dy * sz + dz])
        return (val + outside).reshape(shape)


def closest_points_on_mesh(mesh: trimesh.Trimesh, points: ArrayLike) -> ClosestPoints:
    """Exact closest points of (N, 3) points on a mesh, with signed distances (no grid)."""
    _check_mesh(mesh)
    return _surface_of(mesh).closest(np.asarray(points, dtype=float))


def _surface_of(mesh: trimesh.Trimesh) -> _Surface:
    """The mesh subdivided for exact closest-point queries (edges <= max(4 mm, extent / 40))."""
    return _Surface(mesh, max(0.004, float(np.max(mesh.extents)) / 40.0))


def _trilinear(grid: NDArray, i0: NDArray, t: NDArray) -> NDArray[np.float64]:
    """Trilinear interpolation in ``grid`` at cells ``i0`` (N, 3) with fractions ``t`` (N, 3)."""
    return _weighted_corners(
        t, lambda dx, dy, dz: grid[i0[:, 0] + dx, i0[:, 1] + dy, i0[:, 2] + dz]
    )


def _weighted_corners(t, corner):
    """Sum of the 8 cell corners' values ``corner(dx, dy, dz)`` (N,) with trilinear weights
    from the fractions ``t`` (N, 3); numpy arrays or torch tensors alike."""
    val = 0.0
    for dx in (0, 1):
        wx = t[:, 0] if dx else 1 - t[:, 0]
        for dy in (0, 1):
            wy = t[:, 1] if dy else 1 - t[:, 1]
            for dz in (0, 1):
                wz = t[:, 2] if dz else 1 - t[:, 2]
                val = val + wx * wy * wz * corner(dx, dy, dz)
    return val


def _read_grid(path: Path | None, shape) -> NDArray[np.float32] | None:
    if path is None or not path.is_file():
        return None
    try:
        grid = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None
    return grid if grid.shape == tuple(shape) else None


def _write_grid(path: Path, grid: NDArray[np.float32]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as fh:
        np.save(fh, grid)
    tmp.replace(path)
