"""CoACD decomposition (real runs on small meshes), the hull cache and the hull file format."""

from __future__ import annotations

import time
from pathlib import Path

import manifold3d as m3d
import numpy as np
import pytest
import trimesh

from semgrasp_env.errors import ConfigError, DecompositionError
from semgrasp_env.objects import DecompositionConfig, decompose, mesh_io
from semgrasp_env.objects import decomposition as dec
from semgrasp_env.objects.fidelity import hull_fidelity


def _l_shape() -> trimesh.Trimesh:
    """A small concave solid (an L of two boxes, ~40 faces): CoACD needs 2+ hulls."""
    a = m3d.Manifold.cube((0.08, 0.02, 0.02))
    b = m3d.Manifold.cube((0.02, 0.02, 0.06))
    out = (a + b).to_mesh()
    mesh = mesh_io.mesh_from_arrays(out.vert_properties[:, :3], out.tri_verts, source="L")
    assert len(mesh.faces) < 60
    return mesh


@pytest.fixture(scope="module")
def l_hulls():
    return decompose(_l_shape(), DecompositionConfig(), progress=False)


def test_real_coacd_splits_a_concave_solid(l_hulls):
    assert l_hulls.origin in ("computed", "cache")
    assert 2 <= len(l_hulls.hulls) <= DecompositionConfig().max_hulls
    for hull in l_hulls.hulls:
        assert hull.is_watertight and hull.is_convex and hull.volume > 0
        assert len(hull.vertices) <= DecompositionConfig().max_hull_vertices
    fid = hull_fidelity(_l_shape(), l_hulls.hulls)
    assert fid.iou > 0.95 and fid.excess < 0.05 and fid.surface_p95 < 0.002


def test_one_convex_hull_of_a_concave_solid_is_worse(l_hulls):
    mesh = _l_shape()
    single = hull_fidelity(mesh, [mesh.convex_hull])
    split = hull_fidelity(mesh, l_hulls.hulls)
    assert single.excess > 0.5 > split.excess  # the metric can tell a bad decomposition


def test_cache_hit_does_not_run_coacd(l_hulls, monkeypatch):
    mesh = _l_shape()
    decompose(mesh, DecompositionConfig(), progress=False)  # make sure it is cached

    def boom(*_args, **_kwargs):
        raise AssertionError("CoACD ran on a cache hit")

    monkeypatch.setattr(dec, "_coacd", boom)
    start = time.perf_counter()
    hit = decompose(mesh, DecompositionConfig(), progress=False)
    elapsed = time.perf_counter() - start
    assert hit.origin == "cache"
    assert elapsed < 1.0  # generous: the benchmark measures the real figure
    assert len(hit.hulls) == len(l_hulls.hulls)
    for a, b in zip(hit.hulls, l_hulls.hulls, strict=True):
        np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-6)
    assert hit.mesh_hash == dec.mesh_hash(mesh)


def test_cache_key_depends_on_content_and_parameters():
    mesh = _l_shape()
    digest = dec.mesh_hash(mesh)
    base = dec.hull_cache_path(digest, DecompositionConfig())
    assert base == dec.hull_cache_path(dec.mesh_hash(_l_shape()), DecompositionConfig())
    assert base != dec.hull_cache_path(digest, DecompositionConfig(threshold=0.1))
    assert base != dec.hull_cache_path(digest, DecompositionConfig(max_hulls=3))
    assert base != dec.hull_cache_path(digest, DecompositionConfig(max_faces=1000))
    assert base != dec.hull_cache_path(digest, DecompositionConfig(preprocess_mode="auto"))
    assert base != dec.hull_cache_path(digest, DecompositionConfig(mcts_iterations=150))
    # the time limit never changes the hulls, so it is not part of the key
    assert base == dec.hull_cache_path(digest, DecompositionConfig(time_limit=5.0))
    assert "time_limit" not in DecompositionConfig().params()
    moved = mesh.copy()
    moved.vertices[0] += 1e-6
    assert base != dec.hull_cache_path(dec.mesh_hash(moved), DecompositionConfig())


def test_corrupt_cache_entry_is_recomputed(l_hulls):
    mesh = _l_shape()
    path = dec.hull_cache_path(dec.mesh_hash(mesh), DecompositionConfig())
    decompose(mesh, DecompositionConfig(), progress=False)
    path.write_bytes(b"not an npz")
    again = decompose(mesh, DecompositionConfig(), progress=False)
    assert again.origin == "computed" and len(again.hulls) == len(l_hulls.hulls)
    assert dec.load_hulls(path).mesh_hash == again.mesh_hash  # rewritten


def test_no_cache_always_computes(monkeypatch):
    calls = []
    real = dec._coacd
    monkeypatch.setattr(dec, "_coacd", lambda m, c: calls.append(1) or real(m, c))
    mesh = trimesh.creation.box((0.05, 0.05, 0.05))
    decompose(mesh, cache=False, progress=False)
    decompose(mesh, cache=False, progress=False)
    assert len(calls) == 2


def test_hull_cap_is_respected():
    hulls = decompose(_l_shape(), DecompositionConfig(max_hulls=1), progress=False)
    assert len(hulls.hulls) == 1


def test_save_load_round_trip(tmp_path, l_hulls):
    path = tmp_path / "h.npz"
    dec.save_hulls(path, l_hulls)
    back = dec.load_hulls(path)
    assert back.params == l_hulls.params and back.mesh_hash == l_hulls.mesh_hash
    assert [len(h.faces) for h in back.hulls] == [len(h.faces) for h in l_hulls.hulls]
    assert path.stat().st_size < 20_000


def test_scaled_hulls():
    box = trimesh.creation.box((0.02, 0.02, 0.02))
    hulls = decompose(box, progress=False)
    big = hulls.scaled(2.0)
    assert big.hulls[0].volume == pytest.approx(8 * hulls.hulls[0].volume, rel=1e-9)


def test_bad_hull_file(tmp_path):
    path = tmp_path / "bad.npz"
    path.write_text("x")
    with pytest.raises(DecompositionError, match=r"bad\.npz: not a readable hull file"):
        dec.load_hulls(path)


@pytest.mark.parametrize(
    "kwargs",
    [{"threshold": 0.0}, {"threshold": 1.5}, {"max_hulls": 0}, {"max_hull_vertices": 4},
     {"resolution": 0}, {"max_faces": 10}, {"preprocess_mode": "sometimes"},
     {"time_limit": 0}, {"time_limit": float("inf")}],
)  # fmt: skip
def test_config_validation(kwargs):
    with pytest.raises(ConfigError):
        DecompositionConfig(**kwargs)


def test_coacd_failure_is_reported(monkeypatch):
    def fail(*_args):
        raise RuntimeError("segfault avoided")

    monkeypatch.setattr(dec, "_coacd", fail)
    with pytest.raises(DecompositionError, match=r"CoACD failed \(RuntimeError: segfault"):
        decompose(trimesh.creation.box((0.03, 0.03, 0.03)), cache=False, progress=False)


def test_a_crashing_coacd_child_is_reported(monkeypatch):
    monkeypatch.setattr(dec, "_WORKER", "import os; os.abort()")
    with pytest.raises(DecompositionError, match=r"cube\.obj: CoACD failed .*exited with status"):
        decompose(trimesh.creation.box((0.03, 0.03, 0.03)), cache=False, progress=False,
                  label="cube.obj")  # fmt: skip


def test_progress_is_shown_while_coacd_runs(capsys):
    decompose(trimesh.creation.box((0.03, 0.03, 0.03)), cache=False, progress=True,
              label="cube.obj")  # fmt: skip
    assert "CoACD cube.obj (threshold 0.03)" in capsys.readouterr().err


def test_same_mesh_same_config_same_hulls():
    """CoACD's threads finish pieces in any order; the hull list is sorted, so runs agree."""
    a = decompose(_l_shape(), cache=False, progress=False)
    b = decompose(_l_shape(), cache=False, progress=False)
    assert len(a.hulls) == len(b.hulls)
    for x, y in zip(a.hulls, b.hulls, strict=True):
        np.testing.assert_array_equal(x.vertices, y.vertices)
        np.testing.assert_array_equal(x.faces, y.faces)


def test_time_limit_stops_coacd_with_a_clear_error():
    ring = trimesh.creation.annulus(0.02, 0.04, 0.03, sections=64)  # a slow, concave solid
    config = DecompositionConfig(time_limit=0.3)
    start = time.perf_counter()
    with pytest.raises(DecompositionError) as info:
        decompose(ring, config, cache=False, progress=False, label="ring.stl")
    assert time.perf_counter() - start < 5.0  # stopped, not waited for
    message = str(info.value)
    assert "ring.stl" in message and "0.3 s time limit" in message
    assert "time_limit=" in message and "--threshold" in message and "max_faces" in message


def test_a_large_mesh_is_simplified_to_the_face_budget_first():
    """327,680 triangles (CoACD alone ran for more than 600 s) finish in seconds."""
    sphere = trimesh.creation.icosphere(subdivisions=7, radius=0.04)
    assert len(sphere.faces) == 327_680
    start = time.perf_counter()
    hulls = decompose(sphere, cache=False, progress=False, label="sphere")
    assert time.perf_counter() - start < 30.0  # ~5 s on a loaded 2-core machine
    assert len(hulls.hulls) == 1
    assert hulls.params["max_faces"] == dec.MAX_FACES
    (hull,) = hulls.hulls
    # IoU = the volume ratio; the 128-vertex cap shrinks a sphere by ~7 % (the ball: 0.946)
    assert hull.volume == pytest.approx(sphere.volume, rel=0.1)
    radii = np.linalg.norm(hull.vertices, axis=1)  # CoACD's decimation moves them in
    assert 0.038 < radii.min() and radii.max() < 0.0401


def test_simplify_to_faces():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.04)  # 20,480 triangles
    assert dec.simplify_to_faces(sphere, 30_000) is sphere  # within the budget: untouched
    small = dec.simplify_to_faces(sphere, 2000)
    assert len(small.faces) <= 2000 and small.is_watertight
    assert small.volume == pytest.approx(sphere.volume, rel=0.02)
    # a subset of the original vertices: every one lies on the sphere
    np.testing.assert_allclose(np.linalg.norm(small.vertices, axis=1), 0.04, rtol=1e-6)
    with pytest.raises(
        DecompositionError, match=r"sphere: 20480 triangles .* DecompositionConfig\(max_faces"
    ):
        dec.simplify_to_faces(sphere, 4, label="sphere")


YCB = Path(__file__).resolve().parents[2] / "shared/data/dgrasp-dexycb/meshes"
YCB_CAN = YCB / "002_master_chef_can/textured_meshlab.obj"


@pytest.mark.skipif(not YCB_CAN.is_file(), reason="needs ../shared/data/dgrasp-dexycb")
def test_real_scanned_can_decomposes_fast():
    """A YCB scan with self-intersecting triangles: CoACD's voxel re-meshing made it 136 s."""
    mesh = mesh_io.read_mesh(YCB_CAN)
    start = time.perf_counter()
    hulls = decompose(mesh, cache=False, progress=False)
    assert time.perf_counter() - start < 60.0  # ~5 s; generous for a loaded machine
    assert len(hulls.hulls) <= DecompositionConfig().max_hulls
    assert hull_fidelity(mesh, hulls.hulls).iou >= 0.95
