"""Procedurally varied objects: a deterministic family of graspable solids for training data.

``procedural_objects(n, seed)`` draws ``n`` object specifications, cycling through
:data:`FAMILIES` (object ``i`` is of family ``FAMILIES[i % 6]``) with each object's
dimensions and mass drawn from its own generator (``numpy.random.default_rng([seed, i])``),
so the first ``n`` objects of a seed do not change when more are asked for.
:func:`build_mesh` makes a closed 2-manifold mesh of one (manifold3d solids, exact booleans),
in the canonical object frame (metres, z up in its resting pose, origin at the centre of the
bounding box; tools lie flat with their length along x, as the bundled ones do).
:func:`register_procedural` registers them as user objects (convex hulls by CoACD, cached by
content) and skips those already registered from the same mesh.

Families and their ranges (metres; masses uniform in 0.05-0.6 kg):

- ``box``: rounded box, sides 0.04-0.10 x 0.03-0.08 x 0.04-0.14;
- ``cylinder``: radius 0.020-0.045, height 0.06-0.18;
- ``ellipsoid``: semi-axes 0.025-0.055, 0.025-0.050, 0.020-0.050;
- ``frustum``: bottom and top radius 0.015-0.050 (differing by >= 8 mm), height 0.06-0.16;
- ``bowl``: rim radius 0.050-0.075, height 0.040-0.065, wall 6-9 mm;
- ``tool``: a cylindrical handle (radius 0.011-0.017, length 0.10-0.18) with a head at one
  end, a box (hammer) or a cylinder across the handle (mallet).
"""

from __future__ import annotations

import hashlib
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from semgrasp_env.errors import AssetError

__all__ = [
    "FAMILIES",
    "MASS_RANGE_KG",
    "ProceduralObject",
    "build_mesh",
    "procedural_objects",
    "register_procedural",
]

#: The shape families, in the order objects cycle through them.
FAMILIES = ("box", "cylinder", "ellipsoid", "frustum", "bowl", "tool")
#: Range of the drawn masses (kg).
MASS_RANGE_KG = (0.05, 0.6)
_SEGMENTS = 40  # circular segments (meshes of ~0.5-3k triangles)


class ProceduralObject(NamedTuple):
    """One drawn object.

    Attributes:
        name: Registry name, ``<prefix>_<index:03d>_<family>``.
        family: One of :data:`FAMILIES`.
        index: Position in the seed's sequence.
        params: The family's dimensions (m) by name.
        mass: Mass (kg).
    """

    name: str
    family: str
    index: int
    params: dict[str, float]
    mass: float


def _draw(family: str, rng: np.random.Generator) -> dict[str, float]:
    u = rng.uniform
    if family == "box":
        return {"x": u(0.04, 0.10), "y": u(0.03, 0.08), "z": u(0.04, 0.14)}
    if family == "cylinder":
        return {"radius": u(0.020, 0.045), "height": u(0.06, 0.18)}
    if family == "ellipsoid":
        return {"a": u(0.025, 0.055), "b": u(0.025, 0.050), "c": u(0.020, 0.050)}
    if family == "frustum":
        while True:
            bottom, top = u(0.015, 0.050), u(0.015, 0.050)
            if abs(bottom - top) >= 0.008:
                return {"bottom": bottom, "top": top, "height": u(0.06, 0.16)}
    if family == "bowl":
        return {"rim": u(0.050, 0.075), "height": u(0.040, 0.065), "wall": u(0.006, 0.009)}
    if family == "tool":
        return {
            "handle_radius": u(0.011, 0.017),
            "handle_length": u(0.10, 0.18),
            "head_length": u(0.06, 0.11),  # across the handle (y)
            "head_size": u(0.025, 0.040),  # along the handle (x) and its height (z)
            "mallet": float(rng.integers(2)),  # 1: a cylindrical head, 0: a box
        }
    raise AssetError(f"unknown procedural family {family!r}; choose one of {FAMILIES}")


def procedural_objects(n: int, seed: int = 0, *, prefix: str = "proc") -> list[ProceduralObject]:
    """The first ``n`` objects of ``seed`` (see the module docstring).

    Args:
        n: Number of objects (>= 1).
        seed: Seed of the sequence.
        prefix: Name prefix (lower-case letters, digits, '_' or '-').

    Returns:
        The objects, in index order.

    Raises:
        AssetError: ``n`` below 1 or a negative seed.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise AssetError(f"the number of procedural objects must be an integer >= 1, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise AssetError(f"the procedural seed must be an integer >= 0, got {seed!r}")
    out = []
    for i in range(n):
        family = FAMILIES[i % len(FAMILIES)]
        rng = np.random.default_rng([seed, i])
        params = {k: round(float(v), 5) for k, v in _draw(family, rng).items()}
        mass = round(float(rng.uniform(*MASS_RANGE_KG)), 4)
        out.append(ProceduralObject(f"{prefix}_{i:03d}_{family}", family, i, params, mass))
    return out


def _solid(obj: ProceduralObject):
    import manifold3d as m3d

    M, CS = m3d.Manifold, m3d.CrossSection
    p = obj.params

    def revolve(profile):
        pts = np.asarray(profile, dtype=float)
        return M.revolve(CS([pts]), _SEGMENTS)

    def rounded_box(size, radius):
        half = np.asarray(size) / 2 - radius
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3)
        return M.batch_hull([M.sphere(radius, 12).translate(tuple(half * s)) for s in signs])

    builders: dict[str, Callable[[], Any]] = {
        "box": lambda: rounded_box((p["x"], p["y"], p["z"]), 0.003),
        "cylinder": lambda: M.cylinder(p["height"], p["radius"], p["radius"], _SEGMENTS),
        "ellipsoid": lambda: M.sphere(1.0, _SEGMENTS).scale((p["a"], p["b"], p["c"])),
        "frustum": lambda: M.cylinder(p["height"], p["bottom"], p["top"], _SEGMENTS),
        "bowl": lambda: _bowl(revolve, p),
        "tool": lambda: _tool(M, p),
    }
    return builders[obj.family]()


def _bowl(revolve, p: dict[str, float]):
    rim, h, wall = p["rim"], p["height"], p["wall"]
    base = 0.55 * rim  # radius of the flat foot
    outer = revolve([(0, 0), (base, 0), (rim, h), (0, h)])
    floor = wall
    inner = revolve([(0, floor), (base - wall, floor), (rim - wall, h), (rim - wall, h + 0.01),
                     (0, h + 0.01)])  # fmt: skip
    return outer - inner


def _tool(M, p: dict[str, float]):
    r, length = p["handle_radius"], p["handle_length"]
    head_len, head = p["head_length"], p["head_size"]
    handle = M.cylinder(length, r, r, _SEGMENTS).rotate((0, 90, 0))  # along +x from 0
    if p["mallet"] >= 0.5:
        cap = M.cylinder(head_len, head / 2, head / 2, _SEGMENTS).rotate((90, 0, 0))
        cap = cap.translate((length + head / 2 - 0.5 * r, head_len / 2, 0))
    else:
        cap = M.cube((head, head_len, head), True).translate((length + head / 2 - 0.5 * r, 0, 0))
    return handle + cap


def build_mesh(obj: ProceduralObject):
    """The closed mesh (``trimesh.Trimesh``, metres) of ``obj`` in the canonical frame."""
    import trimesh

    mesh_gl = _solid(obj).to_mesh()
    verts = np.asarray(mesh_gl.vert_properties[:, :3], dtype=float)
    faces = np.asarray(mesh_gl.tri_verts, dtype=np.int64)
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    mesh = trimesh.Trimesh(verts - (lo + hi) / 2, faces, process=True, validate=True)
    if not mesh.is_watertight or mesh.volume <= 0:  # a bug in a builder, not bad input
        raise AssetError(f"procedural object {obj.name}: the built mesh is not a closed solid")
    return mesh


def _stable_obj(mesh) -> str:
    """OBJ text with rounded coordinates: the same object gives the same bytes."""
    lines = [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in mesh.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    return "\n".join(lines) + "\n"


def register_procedural(objects: list[ProceduralObject], *, progress: bool = True) -> list[str]:
    """Register ``objects`` as user objects (see :func:`semgrasp_env.objects.register_object`).

    An object already registered from the same mesh (by content) is kept as it is; one whose
    mass differs only gets its mass rewritten. The meshes are written to a temporary folder
    first; the registry category is ``procedural/<family>``.

    Args:
        objects: From :func:`procedural_objects`.
        progress: Show progress (tqdm over the objects, and CoACD's).

    Returns:
        The names of the objects whose registration changed.
    """
    from tqdm.auto import tqdm

    from semgrasp_env.objects.registry import ensure_registered

    changed = []
    with tempfile.TemporaryDirectory(prefix="semgrasp-procedural-") as tmp:
        for obj in tqdm(objects, desc="procedural objects", unit="object", disable=not progress):
            text = _stable_obj(build_mesh(obj))
            digest = hashlib.sha256(text.encode()).hexdigest()[:12]
            path = Path(tmp) / f"{obj.name}-{digest}.obj"
            path.write_text(text)
            category = f"procedural/{obj.family}"
            if ensure_registered(path, obj.name, mass=obj.mass, category=category,
                                 progress=False):  # fmt: skip
                changed.append(obj.name)
    return changed
