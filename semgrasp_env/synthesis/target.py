"""What synthesis and annotation need to know about an object: a :class:`GraspTarget`."""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from semgrasp_env.errors import AssetError
from semgrasp_env.synthesis.sdf import MeshSDF, _check_mesh

__all__ = ["GraspTarget", "PartLabeller", "load_target"]

#: ``part_at(points (N, 3)) -> list of part names (or None)`` in the object frame.
PartLabeller = Callable[[NDArray[np.float64]], Sequence["str | None"]]

#: Object mass and friction when the object does not say (the lift protocol's defaults).
DEFAULT_MASS_KG = 0.3
DEFAULT_FRICTION = 0.5

#: Spacing of the dense surface samples used for exact contact distances, metres.
_SURFACE_SPACING_M = 0.0015


@dataclasses.dataclass(eq=False)
class GraspTarget:
    """An object to grasp, in its canonical frame (metres).

    Build it with :meth:`from_mesh`, :meth:`from_object` or :func:`load_target`.

    Attributes:
        name: The name written into grasps' ``object`` field (a bundled object name or an
            absolute mesh path).
        mesh: The object's triangle mesh (closed, outward normals).
        sdf: Its signed distance field.
        label: A short noun for instructions ("mug", "pen").
        part_at: Optional part labeller (contact points -> part names).
        center_of_mass: Centre of mass (3,), metres (the mesh's volume centroid when
            watertight, else its bounding-box centre).
        surface_points: Dense, roughly even surface samples (N, 3), metres.
        surface_normals: Outward normals of the samples (N, 3).
        hulls: Convex pieces of the object's collision geometry (what MuJoCo collides), or
            None when unknown (then the synthesiser skips its physics hold test).
        mass_kg: Object mass (the lift protocol's default is 0.3 kg).
        friction: Sliding friction coefficient of the object.
        in_registry: Whether ``name`` is something :func:`semgrasp_env.objects.load_object`
            loads (a bundled/registered name or a mesh file), so the lift environment can
            simulate grasps of it.
    """

    name: str
    mesh: trimesh.Trimesh
    sdf: MeshSDF
    label: str
    part_at: PartLabeller | None = None
    center_of_mass: NDArray[np.float64] = dataclasses.field(default_factory=lambda: np.zeros(3))
    surface_points: NDArray[np.float64] = dataclasses.field(
        default_factory=lambda: np.zeros((0, 3))
    )
    surface_normals: NDArray[np.float64] = dataclasses.field(
        default_factory=lambda: np.zeros((0, 3))
    )
    hulls: list[trimesh.Trimesh] | None = None
    mass_kg: float = DEFAULT_MASS_KG
    friction: float = DEFAULT_FRICTION
    in_registry: bool = False

    @classmethod
    def from_mesh(
        cls,
        mesh: trimesh.Trimesh,
        name: str,
        *,
        label: str | None = None,
        part_at: PartLabeller | None = None,
        hulls: list[trimesh.Trimesh] | None = None,
        mass_kg: float = DEFAULT_MASS_KG,
        friction: float = DEFAULT_FRICTION,
        voxel_m: float = 0.002,
        cache: bool = True,
    ) -> GraspTarget:
        """Build a target from a mesh.

        Args:
            mesh: The object's mesh in its canonical frame, metres.
            name: The ``object`` value for grasps (a bundled name or a mesh path).
            label: Noun for instructions; defaults to a cleaned-up ``name``.
            part_at: Optional part labeller.
            hulls: Convex collision pieces; by default the mesh's convex hull when the mesh
                is (nearly) convex, else None.
            mass_kg: Object mass.
            friction: Object sliding friction.
            voxel_m: Signed-distance grid spacing, metres.
            cache: Cache the signed-distance grid on disk.

        Raises:
            AssetError: The mesh is unusable (empty, not finite, not in metres).
        """
        _check_mesh(mesh)
        sdf = MeshSDF(mesh, voxel_m=voxel_m, cache=cache)
        if mesh.is_watertight and mesh.volume > 0:
            com = np.asarray(mesh.center_mass, dtype=float)
        else:
            com = np.asarray(mesh.bounds.mean(axis=0), dtype=float)
        pts, normals = _even_surface_samples(mesh, _SURFACE_SPACING_M)
        if hulls is None and _nearly_convex(mesh):
            hulls = [mesh.convex_hull]
        if not (np.isfinite(mass_kg) and mass_kg > 0):
            raise AssetError(f"object mass must be a positive number of kg, got {mass_kg!r}")
        if not (np.isfinite(friction) and friction > 0):
            raise AssetError(f"object friction must be a positive number, got {friction!r}")
        return cls(
            name=str(name),
            mesh=mesh,
            sdf=sdf,
            label=label or _noun(str(name)),
            part_at=part_at,
            center_of_mass=com,
            surface_points=pts,
            surface_normals=normals,
            hulls=None if hulls is None else list(hulls),
            mass_kg=float(mass_kg),
            friction=float(friction),
        )

    @classmethod
    def from_object(cls, asset: Any, *, name: str | None = None, **kwargs) -> GraspTarget:
        """Build a target from a :class:`semgrasp_env.objects.ObjectAsset`.

        Uses its mesh, convex hulls (the simulator's collision geometry), mass, sliding
        friction, category (the instruction noun) and ``part_at`` (for objects with
        parts). The result is marked ``in_registry`` (grasps of it can be simulated).

        Args:
            asset: The object.
            name: The ``object`` value written into grasps; default ``asset.name``.
            **kwargs: Passed to :meth:`from_mesh` (e.g. ``voxel_m``, ``label``).
        """
        category = str(getattr(asset, "category", "") or "")
        label = kwargs.pop("label", None) or (
            category if category and category != "object" else _noun(str(asset.name))
        )
        part_at = asset.part_at if getattr(asset, "parts", None) else None
        friction = np.atleast_1d(np.asarray(asset.friction, dtype=float))[0]
        target = cls.from_mesh(
            asset.mesh,
            str(name or asset.name),
            label=label,
            part_at=part_at,
            hulls=list(asset.hulls),
            mass_kg=float(asset.mass),
            friction=float(friction),
            **kwargs,
        )
        target.in_registry = True
        return target

    def parts(self, points: ArrayLike) -> list[str | None]:
        """Part names at object-frame points (N, 3); all None without a labeller."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        if self.part_at is None or len(pts) == 0:
            return [None] * len(pts)
        labels = list(self.part_at(pts))
        if len(labels) != len(pts):
            raise AssetError(
                f"the part labeller of {self.name!r} returned {len(labels)} labels for "
                f"{len(pts)} points; it must return one label (or None) per point"
            )
        return [None if lab is None else str(lab) for lab in labels]


def _nearly_convex(mesh: trimesh.Trimesh, tolerance: float = 0.03) -> bool:
    """Whether a closed mesh fills its convex hull to within ``tolerance`` of its volume."""
    if not mesh.is_watertight:
        return False
    hull = float(mesh.convex_hull.volume)
    return hull > 0 and float(mesh.volume) >= (1.0 - tolerance) * hull


def _noun(name: str) -> str:
    stem = Path(name).stem if ("/" in name or "\\" in name or "." in name) else name
    words = re.sub(r"[_\-]+", " ", stem).strip()
    words = re.sub(r"\d+$", "", words).strip()
    return words or "object"


def _even_surface_samples(
    mesh: trimesh.Trimesh, spacing: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Deterministic surface samples about ``spacing`` apart, with face normals."""
    area = float(mesh.area)
    count = int(min(400_000, max(2000, 4.0 * area / spacing**2)))
    pts, face = trimesh.sample.sample_surface(mesh, count, seed=0)
    _, keep = np.unique(np.floor(pts / spacing), axis=0, return_index=True)
    keep = np.sort(keep)
    normals = np.asarray(mesh.face_normals[face[keep]], dtype=float)
    return np.asarray(pts[keep], dtype=float), normals


def load_target(object_or_mesh: str | os.PathLike | trimesh.Trimesh, **kwargs) -> GraspTarget:
    """Return the target for a bundled/registered object name, a mesh path or a mesh.

    Names and mesh files go through :func:`semgrasp_env.objects.load_object` (mesh files
    get CoACD hulls, cached); grasps of mesh files name the file by its absolute path.

    Args:
        object_or_mesh: Object name, mesh file path, or a ``trimesh.Trimesh``.
        **kwargs: ``mass`` (kg) for :func:`~semgrasp_env.objects.load_object`; the rest
            for :meth:`GraspTarget.from_mesh`.

    Raises:
        AssetError: Unknown object, unreadable or unusable mesh.
    """
    if isinstance(object_or_mesh, trimesh.Trimesh):
        return GraspTarget.from_mesh(object_or_mesh, kwargs.pop("name", "object"), **kwargs)
    from semgrasp_env.objects import is_mesh_path, load_object

    value = os.fspath(object_or_mesh)
    load_kw = {"mass": kwargs.pop("mass")} if "mass" in kwargs else {}
    if is_mesh_path(value):
        path = Path(value).expanduser()
        if not path.is_file():
            raise AssetError(f"mesh file {value!r} not found")
        asset = load_object(str(path.resolve()), **load_kw)
        return GraspTarget.from_object(asset, name=str(path.resolve()), **kwargs)
    return GraspTarget.from_object(load_object(value, **load_kw), **kwargs)
