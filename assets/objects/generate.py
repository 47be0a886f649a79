"""Generate the bundled household objects: meshes, part labels, metadata and convex hulls.

Run from the repository root (deterministic: same manifold3d/CoACD versions, same files)::

    .venv/bin/python assets/objects/generate.py            # meshes + meta + hulls
    .venv/bin/python assets/objects/generate.py --no-hulls # meshes + meta only
    .venv/bin/python assets/objects/generate.py mug bowl   # a subset

Every object is built from manifold3d solids (revolved profiles, extrusions, boxes, tori)
combined with exact booleans, so each mesh is a closed 2-manifold. Each input solid carries
a part name; manifold3d keeps track of which input every output triangle came from, which
gives exact per-triangle part labels (``meta.json`` ``"parts"``: part -> [start, stop) face
ranges of ``mesh.obj``).

Canonical frame of every object (the frame grasps are expressed in): metres, z up in the
object's natural resting pose on a table, origin at the centre of the axis-aligned bounding
box (as in OakInk). Long tools (knife, spatula, hammer, pen) rest lying flat, their length
along x.

Sizes and masses are those of common real objects (noted per object); ``mass`` is what the
lift test uses (the project default is 0.3 kg when an object gives none).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import manifold3d as m3d
import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
GENERATOR_VERSION = 1

M = m3d.Manifold
CS = m3d.CrossSection
SEG = 48  # circular segments of revolved bodies (keeps meshes at ~1-3k triangles)


# ----------------------------------------------------------------------------- helpers
@dataclass
class Parts:
    """Solids tagged with part names; booleans keep the tags through manifold original ids."""

    names: dict[int, str] = field(default_factory=dict)

    def tag(self, solid: m3d.Manifold, part: str) -> m3d.Manifold:
        solid = solid.as_original()
        self.names[solid.original_id()] = part
        return solid


def poly(points) -> m3d.CrossSection:
    """A cross-section from a simple polygon, oriented counter-clockwise (filled)."""
    pts = np.asarray(points, dtype=float)
    x, y = pts[:, 0], pts[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) < 0:
        pts = pts[::-1]
    return CS([pts])


def revolve(profile: list[tuple[float, float]], segments: int = SEG) -> m3d.Manifold:
    """Solid of revolution about z of a closed (r, z) profile (counter-clockwise)."""
    return M.revolve(poly(profile), segments)


def torus_arc(
    major: float, minor_r: float, minor_z: float, degrees: float, segments: int = 24
) -> m3d.Manifold:
    """Part of a torus with an elliptical tube, about z, starting at +x (counter-clockwise)."""
    circle = CS.circle(1.0, 16).scale((minor_r, minor_z)).translate((major, 0.0))
    return M.revolve(circle, segments, degrees)


def rounded_box(size: tuple[float, float, float], radius: float) -> m3d.Manifold:
    """Box centred at the origin with edges rounded by ``radius`` (hull of 8 spheres)."""
    half = np.asarray(size) / 2 - radius
    corners = [
        M.sphere(radius, 12).translate(tuple(half * np.array(s)))
        for s in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3)
    ]
    return M.batch_hull(corners)


def finish(solid: m3d.Manifold, parts: Parts) -> tuple[trimesh.Trimesh, dict[str, list[int]]]:
    """Centre on the bounding box, label faces by part, sort faces by part.

    Returns:
        The mesh (faces grouped by part) and part -> [start, stop) face range.
    """
    mesh_gl = solid.to_mesh()
    verts = np.asarray(mesh_gl.vert_properties[:, :3], dtype=float)
    faces = np.asarray(mesh_gl.tri_verts, dtype=np.int64)
    labels = np.empty(len(faces), dtype=object)
    run_index = np.asarray(mesh_gl.run_index) // 3
    for k, oid in enumerate(mesh_gl.run_original_id):
        labels[run_index[k] : run_index[k + 1]] = parts.names[int(oid)]
    order = sorted(set(parts.names.values()), key=list(parts.names.values()).index)
    rank = np.array([order.index(p) for p in labels], dtype=np.int64)
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    verts = verts - (lo + hi) / 2
    # Let trimesh drop what its loader would drop (slivers from booleans), labels follow.
    mesh = trimesh.Trimesh(verts, faces, face_attributes={"part": rank}, process=True,
                           validate=True)  # fmt: skip
    rank = np.asarray(mesh.face_attributes["part"])
    sort = np.argsort(rank, kind="stable")
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[sort], process=False)
    labels = np.array(order, dtype=object)[rank[sort]]
    ranges: dict[str, list[int]] = {}
    for p in order:
        idx = np.flatnonzero(labels == p)
        if len(idx):
            ranges[p] = [int(idx[0]), int(idx[-1]) + 1]
    return mesh, ranges


# ----------------------------------------------------------------------------- objects
@dataclass(frozen=True)
class Spec:
    name: str
    category: str
    mass: float
    note: str
    build: Callable[[Parts], m3d.Manifold]


def mug(p: Parts) -> m3d.Manifold:
    # Coffee mug: 82 mm diameter, 96 mm tall, 4 mm wall, D handle. Ceramic, ~350 g.
    r, h, wall, floor = 0.041, 0.096, 0.004, 0.007
    body = p.tag(revolve([(0, 0), (r - 0.003, 0), (r, 0.003), (r, h), (0, h)]), "body")
    cavity = p.tag(revolve([(0, floor), (r - wall, floor), (r - wall, h + 0.01), (0, h + 0.01)]),
                   "body")  # fmt: skip
    handle = torus_arc(0.030, 0.0055, 0.008, 200).rotate((0, 0, -100))  # arc centred on +x
    handle = p.tag(handle.rotate((90, 0, 0)).translate((r - 0.004, 0, h * 0.52)), "handle")
    return (body + handle) - cavity


def bottle(p: Parts) -> m3d.Manifold:
    # 0.5 l water bottle: 66 mm diameter, 205 mm with cap; partly full, ~300 g.
    r = 0.033
    body = p.tag(revolve([(0, 0), (r - 0.004, 0), (r, 0.004), (r, 0.140), (0.026, 0.160),
                          (0.016, 0.172), (0.0135, 0.176), (0.0135, 0.186), (0, 0.186)]),
                 "body")  # fmt: skip
    cap = p.tag(revolve([(0, 0.183), (0.0155, 0.183), (0.0155, 0.203), (0.014, 0.205),
                         (0, 0.205)], 32), "cap")  # fmt: skip
    return body + cap


def can(p: Parts) -> m3d.Manifold:
    # 330 ml soda can: 66 mm diameter, 122 mm tall, full, ~350 g.
    r, h = 0.033, 0.122
    return p.tag(revolve([(0, 0.001), (0.025, 0), (0.028, 0.004), (r, 0.012), (r, h - 0.010),
                          (0.027, h - 0.001), (0.027, h), (0, h)]), "body")  # fmt: skip


def box(p: Parts) -> m3d.Manifold:
    # Cracker box (YCB 003): 158 x 60 x 210 mm, ~410 g.
    return p.tag(rounded_box((0.060, 0.158, 0.210), 0.002), "body")


def ball(p: Parts) -> m3d.Manifold:
    # Softball-sized ball: 96 mm diameter, ~190 g.
    return p.tag(M.sphere(0.048, 40), "body")


def bowl(p: Parts) -> m3d.Manifold:
    # Cereal bowl: 150 mm diameter, 62 mm tall, 5 mm wall, foot ring. Ceramic, ~300 g.
    ang = np.linspace(0.0, np.pi / 2, 13)[1:]
    outer = [(0.0, 0.012)] + [(0.074 * np.sin(a), 0.012 + 0.050 * (1 - np.cos(a))) for a in ang]
    inner = [(0.0, 0.017)] + [(0.069 * np.sin(a), 0.017 + 0.045 * (1 - np.cos(a))) for a in ang]
    shell = p.tag(revolve([*outer, (0.0, 0.062)]), "body")
    cavity = p.tag(revolve([*inner, (0.069, 0.072), (0.0, 0.072)]), "body")
    foot = p.tag(revolve([(0.030, 0.0), (0.037, 0.0), (0.037, 0.020), (0.030, 0.020)]), "body")
    return (shell + foot) - cavity


def knife(p: Parts) -> m3d.Manifold:
    # Kitchen knife: 230 mm long; 105 mm handle (22 x 16 mm), 125 mm blade 2.5 mm thick, ~90 g.
    handle = p.tag(rounded_box((0.105, 0.022, 0.016), 0.006).translate((-0.0525, 0, 0)),
                   "handle")  # fmt: skip
    outline = np.array([[0.0, -0.011], [0.125, -0.001], [0.125, 0.001], [0.06, 0.014],
                        [0.0, 0.016]])  # fmt: skip
    blade = M.extrude(poly(outline), 0.0025).translate((0, 0, -0.00125))
    blade = p.tag(blade.translate((-0.002, 0, 0)), "blade")
    return handle + blade


def cup(p: Parts) -> m3d.Manifold:
    # Tumbler glass: 60 -> 76 mm diameter, 100 mm tall, 3.5 mm wall, 10 mm base, ~220 g.
    outer = revolve([(0, 0), (0.030, 0), (0.038, 0.100), (0, 0.100)])
    inner = revolve([(0, 0.010), (0.0268, 0.010), (0.0345, 0.0995), (0.0345, 0.11), (0, 0.11)])
    return p.tag(outer, "body") - p.tag(inner, "body")


def pen(p: Parts) -> m3d.Manifold:
    # Hexagonal pen/pencil: 8 mm across corners, 145 mm long with a 15 mm cone tip, ~10 g.
    hexagon = CS.circle(0.004, 6).rotate(30)  # a flat face down when lying along x
    body = p.tag(M.extrude(hexagon, 0.130), "body")
    tip = p.tag(M.cylinder(0.015, 0.0034, 0.0006, 24).translate((0, 0, 0.1299)), "tip")
    return (body + tip).rotate((0, 90, 0))


def pitcher(p: Parts) -> m3d.Manifold:
    # Water jug: 110 mm diameter, 190 mm tall, 4 mm wall, handle and pouring spout, ~450 g.
    r, h, wall = 0.055, 0.190, 0.004
    body = p.tag(revolve([(0, 0), (r - 0.004, 0), (r, 0.004), (r, h), (0, h)]), "body")
    cavity = p.tag(revolve([(0, 0.008), (r - wall, 0.008), (r - wall, h + 0.01),
                            (0, h + 0.01)]), "body")  # fmt: skip
    handle = torus_arc(0.050, 0.007, 0.011, 200).rotate((0, 0, -100)).scale((0.8, 1.0, 1.0))
    handle = p.tag(handle.rotate((90, 0, 0)).translate((r - 0.006, 0, h * 0.55)), "handle")
    lip = np.array([[-r + 0.010, -0.026], [-r - 0.024, -0.006], [-r - 0.024, 0.006],
                    [-r + 0.010, 0.026]])  # fmt: skip
    channel = np.array([[-r + 0.010, -0.022], [-r - 0.020, -0.003], [-r - 0.020, 0.003],
                        [-r + 0.010, 0.022]])  # fmt: skip
    spout = p.tag(M.extrude(poly(lip), 0.035).translate((0, 0, h - 0.035)), "spout")
    groove = p.tag(M.extrude(poly(channel), 0.040).translate((0, 0, h - 0.031)), "spout")
    return (body + handle + spout) - cavity - groove


def spatula(p: Parts) -> m3d.Manifold:
    # Kitchen turner: 300 mm; 190 mm handle (26 x 16 mm), 110 x 75 mm head 3 mm thick, ~80 g.
    handle = p.tag(rounded_box((0.190, 0.026, 0.016), 0.007).translate((-0.095, 0, 0.008)),
                   "handle")  # fmt: skip
    head_outline = np.array([[0.0, -0.012], [0.020, -0.032], [0.110, -0.0375], [0.110, 0.0375],
                             [0.020, 0.032], [0.0, 0.012]])  # fmt: skip
    head = p.tag(M.extrude(poly(head_outline), 0.003).translate((-0.004, 0, 0)), "head")
    return handle + head


def hammer(p: Parts) -> m3d.Manifold:
    # Claw-less hammer: 280 mm handle (32 x 24 mm oval), 110 x 26 x 26 mm head, ~450 g.
    grip = M.extrude(CS.circle(1.0, 24).scale((0.012, 0.016)), 0.280).rotate((0, 90, 0))
    handle = p.tag(grip.translate((-0.140, 0, 0)), "handle")
    head = p.tag(rounded_box((0.026, 0.110, 0.026), 0.003).translate((0.125, 0, 0)), "head")
    return handle + head.translate((0, 0, 0.001))


OBJECTS: tuple[Spec, ...] = (
    Spec("mug", "mug", 0.35, "coffee mug, 82 mm x 96 mm, D handle", mug),
    Spec("bottle", "bottle", 0.30, "0.5 l water bottle with screw cap, 66 x 205 mm", bottle),
    Spec("can", "can", 0.35, "330 ml soda can, 66 x 122 mm", can),
    Spec("box", "box", 0.41, "cracker box, 158 x 60 x 210 mm", box),
    Spec("ball", "ball", 0.19, "softball-sized ball, 96 mm diameter", ball),
    Spec("bowl", "bowl", 0.30, "cereal bowl, 150 x 62 mm", bowl),
    Spec("knife", "knife", 0.09, "kitchen knife, 230 mm, handle + 2.5 mm blade", knife),
    Spec("cup", "cup", 0.22, "tumbler glass, 76 x 100 mm", cup),
    Spec("pen", "pen", 0.012, "hexagonal pen, 8 x 145 mm", pen),
    Spec("pitcher", "pitcher", 0.45, "water jug with handle and spout, 110 x 190 mm", pitcher),
    Spec("spatula", "spatula", 0.08, "kitchen turner, 300 mm, handle + flat head", spatula),
    Spec("hammer", "hammer", 0.45, "hammer, 280 mm handle + 110 mm head", hammer),
)


def build(spec: Spec) -> tuple[trimesh.Trimesh, dict[str, list[int]]]:
    """Build one object's mesh and part ranges."""
    parts = Parts()
    solid = spec.build(parts).simplify(1e-5)  # drop boolean slivers (< 10 um)
    if solid.status() != m3d.Error.NoError or solid.is_empty():
        raise RuntimeError(f"{spec.name}: manifold3d failed ({solid.status()})")
    return finish(solid, parts)


def write(spec: Spec, hulls: bool) -> None:
    """Write ``<name>/mesh.obj``, ``meta.json`` and (optionally) ``hulls.npz``."""
    mesh, ranges = build(spec)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, spec.name
    out = HERE / spec.name
    out.mkdir(exist_ok=True)
    obj = trimesh.exchange.obj.export_obj(
        mesh, include_normals=False, include_color=False, include_texture=False, digits=6,
        header=f"semgrasp-env bundled object {spec.name} (assets/objects/generate.py)",
    )  # fmt: skip
    (out / "mesh.obj").write_text(obj)
    from semgrasp_env.objects import load_mesh

    loaded = load_mesh(out / "mesh.obj")  # what load_object will see: labels must still fit
    if len(loaded.faces) != len(mesh.faces) or loaded.metadata["repairs"]:
        raise RuntimeError(f"{spec.name}: mesh.obj does not load back unchanged")
    meta = {
        "name": spec.name,
        "category": spec.category,
        "mass": spec.mass,
        "description": spec.note,
        "parts": ranges if len(ranges) > 1 else {},
        "mesh": "mesh.obj",
        "source": f"procedural (assets/objects/generate.py v{GENERATOR_VERSION})",
    }
    if hulls:
        from semgrasp_env.objects import DecompositionConfig, decompose, save_hulls

        result = decompose(loaded, DecompositionConfig(), cache=False)
        save_hulls(out / "hulls.npz", result)
        meta["hulls"] = {"file": "hulls.npz", "count": len(result.hulls), **result.params}
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    print(f"{spec.name:8s} {len(mesh.faces):5d} faces  extents(mm) "
          f"{np.round(mesh.extents * 1000).astype(int).tolist()}  parts {list(ranges)}"
          + (f"  hulls {meta['hulls']['count']}" if hulls else ""))  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="objects to (re)generate (default: all)")
    parser.add_argument("--no-hulls", action="store_true", help="skip the CoACD decomposition")
    args = parser.parse_args(argv)
    known = {s.name: s for s in OBJECTS}
    unknown = sorted(set(args.names) - set(known))
    if unknown:
        parser.error(f"unknown objects {unknown}; choose from {sorted(known)}")
    for spec in OBJECTS:
        if not args.names or spec.name in args.names:
            write(spec, hulls=not args.no_hulls)
    return 0


if __name__ == "__main__":
    sys.exit(main())
