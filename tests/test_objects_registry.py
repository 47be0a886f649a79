"""The user registry (register_object, `semgrasp-env objects list|add`) and loading by name/path."""

from __future__ import annotations

import json

import manifold3d as m3d
import numpy as np
import pytest
import trimesh

from semgrasp_env.cli import main
from semgrasp_env.errors import AssetError, MeshError
from semgrasp_env.objects import decomposition as dec
from semgrasp_env.objects import load_object, object_names, register_object
from semgrasp_env.paths import data_dir


def _u_shape_mm(path):
    """A small U-shaped solid in millimetres (concave: CoACD makes several hulls)."""
    base = m3d.Manifold.cube((60.0, 20.0, 10.0))
    left = m3d.Manifold.cube((10.0, 20.0, 40.0))
    right = m3d.Manifold.cube((10.0, 20.0, 40.0)).translate((50.0, 0.0, 0.0))
    out = (base + left + right).to_mesh()
    mesh = trimesh.Trimesh(out.vert_properties[:, :3], out.tri_verts)
    mesh.apply_translation((5.0, 5.0, 0.0))  # off-centre: the frame must be kept
    mesh.export(path)
    return mesh


def test_register_and_load_by_name(tmp_path):
    src = _u_shape_mm(tmp_path / "u.stl")
    asset = register_object(tmp_path / "u.stl", "u_block", scale=0.001, mass=0.2,
                            progress=False)  # fmt: skip
    assert asset.name == "u_block" and asset.mass == 0.2 and asset.category == "object"
    assert len(asset.hulls) >= 3  # base + two uprights
    np.testing.assert_allclose(asset.mesh.bounds, src.bounds * 0.001, atol=1e-8)
    assert "u_block" in object_names()
    folder = data_dir("objects") / "u_block"
    assert {p.name for p in folder.iterdir()} == {"mesh.obj", "meta.json", "hulls.npz"}
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["source_scale"] == 0.001 and meta["mass"] == 0.2
    # loading again uses the stored hulls: CoACD must not run
    again = load_object("u_block", progress=False)
    assert again.metadata["hull_origin"] == "file" and again.metadata["origin"] == "registered"
    assert len(again.hulls) == len(asset.hulls)


def test_register_refusals(tmp_path):
    _u_shape_mm(tmp_path / "u.stl")
    with pytest.raises(AssetError, match=r"name 'Bad Name' is not allowed"):
        register_object(tmp_path / "u.stl", "Bad Name", scale=0.001, progress=False)
    with pytest.raises(AssetError, match=r"'mug' is a bundled object"):
        register_object(tmp_path / "u.stl", "mug", scale=0.001, progress=False)
    with pytest.raises(MeshError, match=r"u\.stl: largest extent .* use scale=0\.001"):
        register_object(tmp_path / "u.stl", "u_mm", progress=False)
    assert "u_mm" not in object_names()  # nothing half-written
    register_object(tmp_path / "u.stl", "u_twice", scale=0.001, progress=False)
    with pytest.raises(AssetError, match=r"already registered .* overwrite=True"):
        register_object(tmp_path / "u.stl", "u_twice", scale=0.001, progress=False)
    register_object(tmp_path / "u.stl", "u_twice", scale=0.002, overwrite=True, progress=False)
    assert load_object("u_twice").mesh.extents.max() == pytest.approx(0.12)


def test_refresh_rewrites_stale_hulls_once(tmp_path, capsys):
    from semgrasp_env.objects.registry import ensure_registered, refresh_object

    _u_shape_mm(tmp_path / "u.stl")
    old = dec.DecompositionConfig(threshold=0.2)  # as if made under older defaults
    register_object(tmp_path / "u.stl", "u_old", scale=0.001, decomposition=old, progress=False)
    folder = data_dir("objects") / "u_old"
    assert load_object("u_old", progress=False).metadata["hull_origin"] != "file"  # stale
    assert main(["objects", "refresh", "u_old", "--no-progress"]) == 0
    assert "refreshed 'u_old'" in capsys.readouterr().out
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["hulls"]["threshold"] == dec.DecompositionConfig().threshold
    assert meta["mass"] == 0.3 and meta["source_scale"] == 0.001  # the rest is kept
    fresh = load_object("u_old", progress=False)
    assert fresh.metadata["hull_origin"] == "file"
    assert meta["hulls"]["count"] == len(fresh.hulls)
    assert refresh_object("u_old") is False
    assert main(["objects", "refresh"]) == 0
    assert "'u_old': hulls current" in capsys.readouterr().out
    # Re-importing the same file refreshes stale hulls too.
    register_object(tmp_path / "u.stl", "u_old", scale=0.001, decomposition=old,
                    overwrite=True, progress=False)  # fmt: skip
    assert ensure_registered(tmp_path / "u.stl", "u_old", mass=0.3, scale=0.001, progress=False)
    assert load_object("u_old", progress=False).metadata["hull_origin"] == "file"
    assert not ensure_registered(tmp_path / "u.stl", "u_old", mass=0.3, scale=0.001)
    for bad, message in (("mug", "bundled object"), ("u_nope", "unknown object")):
        assert main(["objects", "refresh", "u_old", bad]) == 2
        assert message in capsys.readouterr().err


def test_unknown_name_suggests():
    pattern = r"unknown object 'mgu' \(did you mean mug\?\).*objects add"
    with pytest.raises(AssetError, match=pattern):
        load_object("mgu")


def test_load_by_path_caches_hulls(tmp_path, monkeypatch):
    box = trimesh.creation.box((0.04, 0.05, 0.06))
    path = tmp_path / "box.obj"
    box.export(path)
    first = load_object(path, progress=False)
    assert first.name == "box" and first.mass == 0.3 and first.metadata["origin"] == "file"
    monkeypatch.setattr(dec, "_coacd", lambda *a: (_ for _ in ()).throw(AssertionError("ran")))
    second = load_object(str(path), progress=False)
    assert second.metadata["hull_origin"] == "cache"
    scaled = load_object(str(path), scale=2.0, progress=False)  # same cache entry, scaled
    assert scaled.hulls[0].volume == pytest.approx(8 * first.hulls[0].volume, rel=1e-6)


def test_cli_list_and_add(tmp_path, capsys):
    _u_shape_mm(tmp_path / "u.stl")
    assert main(["objects", "add", str(tmp_path / "u.stl"), "--name", "cli_u", "--scale",
                 "0.001", "--mass", "0.25"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "registered 'cli_u'" in out and "60 x 20 x 40 mm" in out and "0.25 kg" in out
    assert main(["objects", "list"]) == 0
    table = capsys.readouterr().out
    assert "mug" in table and "body,handle" in table
    assert any(line.startswith("cli_u") and "registered" in line for line in table.splitlines())
    assert main(["objects", "list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {"mug", "cli_u"} <= {r["name"] for r in rows}


def test_cli_bad_input_exits_2(tmp_path, capsys):
    empty = tmp_path / "empty.obj"
    empty.write_bytes(b"")
    assert main(["objects", "add", str(empty), "--name", "e"]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "empty.obj: the file is empty" in err
