"""Point-inside tests of MuJoCo geoms and the penetration / intersection metrics, on
small synthetic models with known answers."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from semgrasp_env.scoring.inside import GeomSolids, convex_halfspaces, inside_convex
from semgrasp_env.scoring.physical import intersection_volume, penetration_depth

CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)


def _model(geoms):
    """A model with one static body per (name, kwargs) geom."""
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.add_mesh(name="cube", uservert=(0.03 * CUBE).ravel().astype(np.float32))
    for name, kw in geoms:
        body = spec.worldbody.add_body(
            name=name, pos=kw.pop("pos", [0, 0, 0]), quat=kw.pop("quat", [1, 0, 0, 0])
        )
        body.add_geom(name=name, **kw)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def test_inside_each_geom_type_matches_its_formula():
    T = mujoco.mjtGeom
    quat = [math.cos(0.3), math.sin(0.3), 0.0, 0.0]  # turned 0.6 rad about x
    model, data = _model(
        [
            ("sphere", dict(type=T.mjGEOM_SPHERE, size=[0.04, 0, 0])),
            ("capsule", dict(type=T.mjGEOM_CAPSULE, size=[0.02, 0.03, 0], quat=quat)),
            ("box", dict(type=T.mjGEOM_BOX, size=[0.03, 0.02, 0.01], quat=quat)),
            ("cylinder", dict(type=T.mjGEOM_CYLINDER, size=[0.025, 0.02, 0])),
            ("ellipsoid", dict(type=T.mjGEOM_ELLIPSOID, size=[0.04, 0.02, 0.03])),
            ("mesh", dict(type=T.mjGEOM_MESH, meshname="cube", quat=quat)),
        ]
    )
    solids = GeomSolids(model)
    p = np.random.default_rng(0).uniform(-0.06, 0.06, (20000, 3))
    R = np.array([[1, 0, 0], [0, math.cos(0.6), -math.sin(0.6)], [0, math.sin(0.6), math.cos(0.6)]])
    q = p @ R  # coordinates in the turned frame
    expected = {
        "sphere": np.linalg.norm(p, axis=1) <= 0.04,
        "capsule": q[:, 0] ** 2 + q[:, 1] ** 2 + (q[:, 2] - np.clip(q[:, 2], -0.03, 0.03)) ** 2
        <= 0.02**2,
        "box": np.all(np.abs(q) <= [0.03, 0.02, 0.01], axis=1),
        "cylinder": (p[:, 0] ** 2 + p[:, 1] ** 2 <= 0.025**2) & (np.abs(p[:, 2]) <= 0.02),
        "ellipsoid": np.sum((p / [0.04, 0.02, 0.03]) ** 2, axis=1) <= 1,
        "mesh": np.all(np.abs(q) <= 0.03, axis=1),
    }
    for name, want in expected.items():
        got = solids.inside(data, model.geom(name).id, p)
        assert want.sum() > 100, name
        assert np.array_equal(got, want), f"{name}: {np.sum(got != want)} points differ"
        box = solids.aabb(data, model.geom(name).id)
        assert np.all(p[want] >= box[0] - 1e-9) and np.all(p[want] <= box[1] + 1e-9), name


def test_inside_convex_of_a_hull():
    hs = convex_halfspaces(CUBE)
    assert len(hs) == 6  # coplanar triangles merged into one plane per face
    pts = np.array([[0, 0, 0], [0.99, 0.99, -0.99], [1.01, 0, 0], [0, 0, -2]])
    assert inside_convex(pts, hs).tolist() == [True, True, False, False]


@pytest.mark.parametrize("depth", [0.0, 0.004, 0.012])
def test_penetration_and_intersection_of_sphere_into_box(depth):
    """A sphere (r = 2 cm) sunk ``depth`` into a box's top face: the penetration is the
    depth and the intersection the spherical cap's volume pi d^2 (3r - d) / 3."""
    T, r = mujoco.mjtGeom, 0.02
    model, data = _model(
        [
            ("box", dict(type=T.mjGEOM_BOX, size=[0.05, 0.05, 0.05])),
            (
                "ball",
                dict(type=T.mjGEOM_SPHERE, size=[r, 0, 0], pos=[0.01, -0.005, 0.05 + r - depth]),
            ),
        ]
    )
    a, b = [model.geom("ball").id], [model.geom("box").id]
    assert penetration_depth(model, data, a, b) == pytest.approx(depth, abs=2e-4)
    cap = math.pi * depth**2 * (3 * r - depth) / 3
    got = intersection_volume(GeomSolids(model), data, a, b, voxel_m=0.001)
    assert got == pytest.approx(cap, rel=0.1, abs=2e-8)


def test_intersection_counts_a_voxel_once_for_overlapping_geoms():
    """Two identical capsules in the same place count the overlap once, not twice."""
    T = mujoco.mjtGeom
    geom = dict(type=T.mjGEOM_CAPSULE, size=[0.01, 0.02, 0])
    model, data = _model(
        [
            ("box", dict(type=T.mjGEOM_BOX, size=[0.05, 0.05, 0.05])),
            ("c1", dict(geom)),
            ("c2", dict(geom)),
        ]
    )
    solids = GeomSolids(model)
    box = [model.geom("box").id]
    one = intersection_volume(solids, data, [model.geom("c1").id], box, 0.001)
    two = intersection_volume(solids, data, [model.geom("c1").id, model.geom("c2").id], box, 0.001)
    volume = math.pi * 0.01**2 * 0.04 + 4 / 3 * math.pi * 0.01**3
    assert one == two == pytest.approx(volume, rel=0.05)
