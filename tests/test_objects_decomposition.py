"""CoACD decomposition (real runs on small meshes), the hull cache and the hull file format."""

from __future__ import annotations

import time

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
     {"resolution": 0}],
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


def test_progress_is_shown_while_coacd_runs(capsys):
    decompose(trimesh.creation.box((0.03, 0.03, 0.03)), cache=False, progress=True,
              label="cube.obj")  # fmt: skip
    assert "CoACD cube.obj (threshold 0.03)" in capsys.readouterr().err
