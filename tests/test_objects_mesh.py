"""Reading user meshes: every kind of bad file gets a clear MeshError; good ones load as solids."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from semgrasp_env.errors import AssetError, MeshError, SemGraspError
from semgrasp_env.objects import is_mesh_path, load_mesh, read_mesh
from semgrasp_env.objects.mesh_io import MAX_EXTENT, MIN_EXTENT, suggest_scale


def _write(path, mesh: trimesh.Trimesh):
    mesh.export(path)
    return path


def test_mesh_error_is_asset_error():
    assert issubclass(MeshError, AssetError) and issubclass(MeshError, SemGraspError)


def test_good_box_loads_unchanged_frame(tmp_path):
    box = trimesh.creation.box((0.06, 0.04, 0.1))
    box.apply_translation((0.3, -0.1, 0.02))  # off-origin: the frame must not move
    mesh = read_mesh(_write(tmp_path / "box.stl", box))
    assert mesh.is_watertight and mesh.volume == pytest.approx(0.06 * 0.04 * 0.1, rel=1e-6)
    np.testing.assert_allclose(mesh.bounds, box.bounds, atol=1e-7)
    assert mesh.metadata["repairs"] == []


def test_missing_file(tmp_path):
    with pytest.raises(MeshError, match=r"does not exist"):
        read_mesh(tmp_path / "nope.obj")


def test_empty_file(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_bytes(b"")
    with pytest.raises(MeshError, match=r"empty\.obj: the file is empty"):
        read_mesh(path)


def test_non_mesh_suffix(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    with pytest.raises(MeshError, match=r"'\.txt' is not a mesh format.*\.obj"):
        read_mesh(path)


@pytest.mark.parametrize("suffix", [".stl", ".ply", ".glb", ".obj"])
def test_garbage_content_with_mesh_suffix(tmp_path, suffix):
    path = tmp_path / f"garbage{suffix}"
    path.write_bytes(b"this is not a mesh at all\n\x00\x01\x02 nope")
    with pytest.raises(MeshError, match=r"garbage\.(stl|ply|glb|obj): "):
        read_mesh(path)


def test_single_triangle(tmp_path):
    path = tmp_path / "tri.obj"
    path.write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"tri\.obj: only 1 non-degenerate triangle"):
        read_mesh(path)


def test_flat_patch(tmp_path):
    plane = trimesh.creation.box((0.1, 0.1, 0.02))
    plane.vertices[:, 2] = 0.0  # squash to a plane: closed topology, zero volume
    path = tmp_path / "flat.obj"
    path.write_text(trimesh.exchange.obj.export_obj(plane))
    with pytest.raises(MeshError, match=r"flat\.obj: the mesh is flat or degenerate"):
        read_mesh(path)


def test_nan_vertices(tmp_path):
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    lines = [f"v {x} {y} {z}" for x, y, z in box.vertices]
    lines[2] = "v nan 0.0 0.0"
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in box.faces]
    path = tmp_path / "nan.obj"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(MeshError, match=r"nan\.obj: 1 of 8 vertices have NaN or infinite"):
        read_mesh(path)


def test_too_large_suggests_millimetres(tmp_path):
    box = trimesh.creation.box((60.0, 40.0, 95.0))  # a mug-sized box in millimetres
    path = _write(tmp_path / "mm.stl", box)
    with pytest.raises(MeshError) as info:
        load_mesh(path)
    message = str(info.value)
    assert "mm.stl" in message and "above the 0.5 m limit" in message
    assert "millimetres use scale=0.001" in message and "0.095 m" in message
    mesh = load_mesh(path, scale=0.001)
    assert mesh.extents.max() == pytest.approx(0.095)


def test_too_small_suggests_scale(tmp_path):
    box = trimesh.creation.box((0.004, 0.003, 0.002))  # 4 mm: metres read as km, say
    path = _write(tmp_path / "tiny.stl", box)
    with pytest.raises(MeshError, match=r"tiny\.stl: largest extent 0\.004 m .* below the 1 cm"):
        load_mesh(path)


def test_too_small_after_scale(tmp_path):
    path = _write(tmp_path / "cube.stl", trimesh.creation.box((0.05, 0.05, 0.05)))
    with pytest.raises(MeshError, match=r"x scale 0\.01\) is below"):
        load_mesh(path, scale=0.01)
    with pytest.raises(MeshError, match=r"scale must be a positive number"):
        load_mesh(path, scale=-1.0)


@pytest.mark.parametrize(
    ("extent", "scale"), [(95.0, 0.001), (9.5, 0.01), (3.0, 0.01), (0.2, 1.0), (1e6, 1.5e-7)]
)
def test_suggest_scale(extent, scale):
    got, _unit = suggest_scale(extent)
    assert got == pytest.approx(scale)
    assert MIN_EXTENT <= extent * got <= MAX_EXTENT


def test_small_hole_is_closed(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    keep = ~(sphere.faces == 0).any(axis=1)  # remove the fan around vertex 0: one hole
    open_mesh = trimesh.Trimesh(sphere.vertices, sphere.faces[keep], process=False)
    assert not open_mesh.is_watertight
    path = _write(tmp_path / "holed.ply", open_mesh)
    mesh = read_mesh(path)
    assert mesh.is_watertight and mesh.volume > 0
    assert mesh.volume == pytest.approx(sphere.volume, rel=0.02)
    assert any("closed 1 hole" in r for r in mesh.metadata["repairs"])


def test_big_hole_is_refused(tmp_path):
    box = trimesh.creation.box((0.08, 0.08, 0.08))
    top = box.face_normals[:, 2] > 0.5
    open_box = trimesh.Trimesh(box.vertices, box.faces[~top], process=False)  # open lid
    path = _write(tmp_path / "open_box.stl", open_box)
    with pytest.raises(MeshError, match=r"open_box\.stl: the surface is not closed.*mesh editor"):
        read_mesh(path)


def test_inverted_normals_are_fixed(tmp_path):
    box = trimesh.creation.box((0.05, 0.06, 0.07))
    box.invert()
    mesh = read_mesh(_write(tmp_path / "inv.obj", box))
    assert mesh.volume == pytest.approx(0.05 * 0.06 * 0.07, rel=1e-6)


def test_scene_is_flattened_with_transforms(tmp_path):
    scene = trimesh.Scene()
    a = trimesh.creation.box((0.03, 0.03, 0.03))
    b = trimesh.creation.box((0.03, 0.03, 0.03))
    scene.add_geometry(a, node_name="a", transform=trimesh.transformations.translation_matrix(
        (0.05, 0, 0)))  # fmt: skip
    scene.add_geometry(b, node_name="b")
    path = tmp_path / "two.glb"
    path.write_bytes(scene.export(file_type="glb"))
    mesh = read_mesh(path)
    assert mesh.volume == pytest.approx(2 * 0.03**3, rel=1e-5)
    np.testing.assert_allclose(mesh.bounds, [[-0.015, -0.015, -0.015], [0.065, 0.015, 0.015]],
                               atol=1e-6)  # fmt: skip


def test_point_cloud_file_is_refused(tmp_path):
    path = tmp_path / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((20, 3)) * 0.1).export(path)
    with pytest.raises(MeshError, match=r"cloud\.ply: contains no triangles"):
        read_mesh(path)


def test_is_mesh_path():
    assert is_mesh_path("mug.obj") and is_mesh_path("dir/mug") and is_mesh_path("A.STL")
    assert not is_mesh_path("mug")
