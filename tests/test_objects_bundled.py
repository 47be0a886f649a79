"""The bundled household objects: metadata, sizes, parts, committed hulls."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semgrasp_env.objects import DecompositionConfig, load_object, object_names
from semgrasp_env.objects import decomposition as dec
from semgrasp_env.objects.fidelity import hull_fidelity
from semgrasp_env.objects.mesh_io import MAX_EXTENT, MIN_EXTENT
from semgrasp_env.objects.registry import bundled_names
from semgrasp_env.paths import assets_dir

BUNDLED = bundled_names()
#: Kinds of object the issue asks for (by category), each grasped differently.
REQUIRED = {"mug", "bottle", "can", "box", "ball", "bowl", "knife", "cup", "pen", "pitcher"}
WITH_PARTS = {"mug": {"body", "handle"}, "bottle": {"body", "cap"}, "knife": {"handle", "blade"},
              "pitcher": {"body", "handle", "spout"}, "spatula": {"handle", "head"},
              "hammer": {"handle", "head"}, "pen": {"body", "tip"}}  # fmt: skip


def test_at_least_ten_distinct_objects():
    assert len(BUNDLED) >= 10
    categories = {json.loads((assets_dir() / "objects" / n / "meta.json").read_text())["category"]
                  for n in BUNDLED}  # fmt: skip
    assert REQUIRED <= categories
    assert set(BUNDLED) <= set(object_names())


def test_bundled_size_is_small():
    total = sum(p.stat().st_size for p in (assets_dir() / "objects").rglob("*") if p.is_file())
    assert total < 3_000_000


@pytest.fixture(scope="module", params=BUNDLED)
def asset(request, monkeypatch_module):
    # Bundled hulls must come from the committed file: CoACD may not run.
    monkeypatch_module.setattr(dec, "_coacd", _no_coacd)
    return load_object(request.param, progress=False)


def _no_coacd(*_args):
    raise AssertionError("a bundled object ran CoACD: regenerate its hulls.npz")


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as mp:
        yield mp


def test_metadata_and_mass(asset):
    meta = asset.metadata
    assert asset.name == meta["name"] and asset.category == meta["category"]
    assert 0.005 <= asset.mass <= 1.0  # realistic hand-held masses (kg)
    assert meta["hull_origin"] == "file"
    assert meta["hull_params"] == DecompositionConfig().params()


def test_realistic_size_and_clean_mesh(asset):
    mesh = asset.mesh
    assert MIN_EXTENT <= mesh.extents.max() <= MAX_EXTENT
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert len(mesh.faces) <= 3000
    # canonical frame: bounding-box centre at the origin, z up
    np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-5)


def test_hulls_respect_caps_and_match_the_solid(asset):
    config = DecompositionConfig()
    assert 1 <= len(asset.hulls) <= config.max_hulls
    assert max(len(h.vertices) for h in asset.hulls) <= config.max_hull_vertices
    fid = hull_fidelity(asset.mesh, asset.hulls, samples=500)
    # Collision surface within a few mm of the object's surface (thin shells such as the
    # bowl are the hardest case; the benchmark prints the real figures).
    assert fid.iou > 0.7, fid
    assert fid.surface_p95 < 0.006 and fid.coverage_p95 < 0.006, fid


def test_parts_cover_the_mesh(asset):
    expected = WITH_PARTS.get(asset.name, set())
    assert set(asset.parts) == expected
    if expected:
        labels = asset.part_labels
        assert all(label in expected for label in labels)
        sizes = {p: len(f) for p, f in asset.parts.items()}
        assert sum(sizes.values()) == len(asset.mesh.faces) and min(sizes.values()) > 0


def test_part_at_mug_handle_and_body():
    mug = load_object("mug", progress=False)
    handle_point = mug.mesh.vertices[mug.mesh.vertices[:, 0].argmax()]  # handle's outer tip
    body_point = [mug.mesh.bounds[0, 0] - 0.001, 0.0, 0.0]  # 1 mm off the far side
    far = [1.0, 1.0, 1.0]
    assert mug.part_at([handle_point, body_point, far]) == ["handle", "body", None]
    faces_handle = mug.parts["handle"]
    centroids = mug.mesh.triangles_center[faces_handle[:20]]
    assert mug.part_at(centroids) == ["handle"] * 20


def test_single_part_objects_have_no_labels():
    can = load_object("can", progress=False)
    assert can.parts == {} and can.part_at([0.0, 0.0, 0.0]) == [None]


def test_scale_and_mass_overrides():
    base = load_object("can", progress=False)
    big = load_object("can", scale=1.5, mass=0.5, progress=False)
    assert big.mass == 0.5
    np.testing.assert_allclose(big.mesh.extents, 1.5 * base.mesh.extents, rtol=1e-9)
    np.testing.assert_allclose(big.hulls[0].vertices, 1.5 * base.hulls[0].vertices, rtol=1e-6)


def test_inertia_is_the_solids(asset):
    com, tensor = asset.inertia()
    np.testing.assert_allclose(com, asset.mesh.center_mass)
    assert np.allclose(tensor, tensor.T) and (np.linalg.eigvalsh(tensor) > 0).all()
    # scale-free check: tensor / mass equals trimesh's unit-density tensor / volume
    unit = asset.mesh.moment_inertia / asset.mesh.density / asset.mesh.volume
    np.testing.assert_allclose(tensor / asset.mass, unit, rtol=1e-9)
    assert not np.allclose(tensor, np.eye(3))  # not MuJoCo's placeholder identity
