"""D-Grasp label import: exact conversion, the restricted reader, registration, the CLI.

Unit tests write small files in D-Grasp's format (joblib pickles of per-object dicts) from
known MANO grasps; one test reads the real training labels and skips without them.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import joblib
import numpy as np
import pytest
import trimesh
from conftest import REPO
from scipy.spatial.transform import Rotation

from semgrasp_env import mano
from semgrasp_env.cli import main
from semgrasp_env.errors import GraspFileError, SemGraspError
from semgrasp_env.grasp_io import load_grasps
from semgrasp_env.importers import (
    DGRASP_OBJECTS,
    convert_dgrasp_labels,
    import_dgrasp,
    object_name,
    read_dgrasp_labels,
)
from semgrasp_env.mano.constants import REST_JOINTS
from semgrasp_env.objects import object_info

SHARED = REPO.parent / "shared" / "data" / "dgrasp-dexycb"
BRICK = DGRASP_OBJECTS.index("061_foam_brick")


def _labels_of(grasps, obj_pose, obj_idx, mass):
    """D-Grasp's fields for MANO grasps (object frame) with the object at ``obj_pose``."""
    p, quat = np.asarray(obj_pose[:3]), np.asarray(obj_pose[3:])
    R = Rotation.from_quat(quat[[1, 2, 3, 0]]).as_matrix()
    qpos = []
    for go, transl, hand_pose in grasps:
        wrist = R @ Rotation.from_rotvec(go).as_matrix()
        j0 = R @ (REST_JOINTS[0] + transl) + p
        euler = mano.kinematics.rotvec_to_euler(np.reshape(hand_pose, (15, 3)))
        blocks = euler.reshape(5, 3, 3)[[0, 1, 3, 2, 4]]  # MANO -> index, middle, ring, little
        qpos.append(np.concatenate([j0, Rotation.from_matrix(wrist).as_euler("XYZ"),
                                    blocks.ravel()]))  # fmt: skip
    n = len(grasps)
    return {
        "final_qpos": np.array(qpos),
        "final_obj_pos": np.tile(np.asarray(obj_pose, dtype=float), (n, 1)),
        "obj_idx_stacked": np.full(n, obj_idx, dtype=np.int32),
        "obj_w_stacked": np.full(n, mass),
        "final_contacts": np.zeros((n, 16)),
    }


def _random_grasps(n, seed=0):
    rng = np.random.default_rng(seed)
    euler = rng.uniform(-0.3, 0.6, size=(n, 15, 3))
    hand_pose = mano.kinematics.euler_to_rotvec(euler).reshape(n, 45)
    go = Rotation.random(n, random_state=seed).as_rotvec()
    transl = rng.uniform(-0.1, 0.1, size=(n, 3))
    return list(zip(go, transl, hand_pose, strict=True))


def _write(path, blocks):
    joblib.dump(blocks, path)
    return path


def test_conversion_is_exact(tmp_path):
    grasps = _random_grasps(5)
    pose = [0.3, -0.2, 0.6, *Rotation.from_euler("xyz", [0.4, -1.0, 2.0]).as_quat()[[3, 0, 1, 2]]]
    path = _write(tmp_path / "labels.pkl", {7: _labels_of(grasps, pose, BRICK, 0.028)})
    labels = read_dgrasp_labels(path)
    out = convert_dgrasp_labels(labels)
    assert [g.object for g in out] == ["ycb_foam_brick"] * 5
    assert out[0].id == "dexycb-foam_brick-07-00" and len({g.id for g in out}) == 5
    for g, (go, transl, hand_pose) in zip(out, grasps, strict=True):
        np.testing.assert_allclose(g.keypoints(), mano.keypoints(go, transl, hand_pose),
                                   atol=1e-9)  # fmt: skip


def test_blocks_are_read_in_key_order_and_flattened(tmp_path):
    a, b = _random_grasps(2, seed=1), _random_grasps(3, seed=2)
    pose = [0, 0, 0, 1, 0, 0, 0]
    path = _write(tmp_path / "l.pkl", {np.int64(3): _labels_of(b, pose, 2, 0.5),
                                       np.int64(1): _labels_of(a, pose, 0, 0.4)})  # fmt: skip
    labels = read_dgrasp_labels(path)
    assert labels["key"].tolist() == [1, 1, 3, 3, 3]
    assert labels["index"].tolist() == [0, 1, 0, 1, 2]
    assert labels["obj_idx_stacked"].tolist() == [0, 0, 2, 2, 2]


def test_object_names():
    assert object_name("025_mug") == "ycb_mug"
    assert object_name("052_extra_large_clamp") == "ycb_extra_large_clamp"


class Payload:  # a class no label file holds: the reader must refuse to build it
    def __reduce__(self):
        return (print, ("this must never run",))


@pytest.mark.parametrize(
    ("blocks", "match"),
    [
        ({1: {"final_qpos": np.zeros((2, 51))}}, "lacks final_obj_pos"),
        (
            {
                1: {
                    **_labels_of(_random_grasps(2), [0, 0, 0, 1, 0, 0, 0], 0, 0.3),
                    "final_qpos": np.zeros((2, 50)),
                }
            },
            "final_qpos.*shape",
        ),
        ([1, 2, 3], "not a D-Grasp label file"),
        ({1: "text"}, "not a dict"),
        ({1: {"x": Payload()}}, "builtins.print is not something"),
    ],
)
def test_bad_label_files_are_named(tmp_path, blocks, match):
    path = _write(tmp_path / "bad.pkl", blocks)
    with pytest.raises(GraspFileError, match=match):
        read_dgrasp_labels(path)


def test_unreadable_files_are_named(tmp_path):
    with pytest.raises(GraspFileError, match="no such file"):
        read_dgrasp_labels(tmp_path / "none.pkl")
    (tmp_path / "junk.pkl").write_bytes(b"\x80\x04not a pickle at all" * 3)
    with pytest.raises(GraspFileError, match="not a readable D-Grasp label file"):
        read_dgrasp_labels(tmp_path / "junk.pkl")
    path = _write(tmp_path / "cut.pkl", {1: _labels_of(_random_grasps(2), [0, 0, 0, 1, 0, 0, 0],
                                                       0, 0.3)})  # fmt: skip
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(GraspFileError, match=str(path.name)):
        read_dgrasp_labels(path)
    # Plain pickles (no joblib wrapper) of the same dict are read too.
    with open(tmp_path / "plain.pkl", "wb") as handle:
        pickle.dump({1: _labels_of(_random_grasps(1), [0, 0, 0, 1, 0, 0, 0], 0, 0.3)}, handle)
    assert len(read_dgrasp_labels(tmp_path / "plain.pkl")["final_qpos"]) == 1


def test_bad_values_are_named(tmp_path):
    labels = _labels_of(_random_grasps(2), [0, 0, 0, 1, 0, 0, 0], 0, 0.3)
    labels["final_qpos"][1, 4] = np.nan
    with pytest.raises(SemGraspError, match=r"labels \[1\] hold NaN"):
        convert_dgrasp_labels(read_dgrasp_labels(_write(tmp_path / "n.pkl", {1: labels})))
    labels = _labels_of(_random_grasps(2), [0, 0, 0, 1, 0, 0, 0], 99, 0.3)
    with pytest.raises(SemGraspError, match="obj_idx_stacked"):
        convert_dgrasp_labels(read_dgrasp_labels(_write(tmp_path / "i.pkl", {1: labels})))


def _brick_meshes(root: Path) -> Path:
    folder = root / "meshes" / "061_foam_brick"
    folder.mkdir(parents=True)
    trimesh.creation.box(extents=(0.05, 0.075, 0.05)).export(folder / "textured_meshlab.obj")
    return root / "meshes"


def test_import_writes_grasps_and_registers_objects_once(tmp_path):
    grasps = _random_grasps(3)
    pose = [0.1, 0.0, 0.5, 1, 0, 0, 0]
    labels = _write(tmp_path / "labels.pkl", {21: _labels_of(grasps, pose, BRICK, 0.028)})
    meshes = _brick_meshes(tmp_path)
    out = tmp_path / "grasps.npz"
    first = import_dgrasp(labels, meshes, out, progress=False)
    assert first.registered == ["ycb_foam_brick"] and first.objects == {"ycb_foam_brick": 0.028}
    assert object_info("ycb_foam_brick")["mass"] == pytest.approx(0.028)
    loaded = load_grasps(out)
    assert [g.id for g in loaded] == [g.id for g in first.grasps]
    np.testing.assert_allclose(loaded[2].keypoints(), mano.keypoints(*grasps[2]), atol=1e-9)
    with pytest.raises(GraspFileError, match="exists"):
        import_dgrasp(labels, meshes, out, progress=False)
    again = import_dgrasp(labels, meshes, out, progress=False, overwrite=True)
    assert again.registered == []  # same mesh, same mass: kept
    heavier = import_dgrasp(labels, meshes, out, mass=0.3, progress=False, overwrite=True)
    assert heavier.registered == ["ycb_foam_brick"]
    assert object_info("ycb_foam_brick")["mass"] == pytest.approx(0.3)
    with pytest.raises(SemGraspError, match="mass"):
        import_dgrasp(labels, meshes, out, mass="heavy", overwrite=True, progress=False)
    with pytest.raises(SemGraspError, match="no such mesh"):
        import_dgrasp(labels, tmp_path / "nowhere", out, overwrite=True, progress=False)


def test_cli_import(tmp_path, capsys):
    blocks = {21: _labels_of(_random_grasps(2), [0, 0, 0.3, 1, 0, 0, 0], BRICK, 0.028)}
    labels = _write(tmp_path / "labels.pkl", blocks)
    meshes = _brick_meshes(tmp_path)
    out = tmp_path / "g.json"
    args = ["import", "dgrasp", str(labels), "--meshes", str(meshes), "--out", str(out)]
    assert main([*args, "--mass", "0.3", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "imported 2 grasp(s) of 1 object(s)" in text and "ycb_foam_brick 0.3 kg" in text
    assert len(json.loads(out.read_text())) == 2
    assert main([*args, "--no-progress"]) == 2  # exists
    assert "--force" in capsys.readouterr().err
    assert main(["import", "dgrasp", str(tmp_path / "x.pkl"), "--meshes", str(meshes),
                 "--out", str(tmp_path / "y.npz")]) == 2  # fmt: skip


@pytest.mark.skipif(not SHARED.is_dir(), reason="the DexYCB labels (../shared/data) are absent")
def test_real_labels_convert_exactly():
    labels = read_dgrasp_labels(SHARED / "dexycb_train_labels.pkl")
    grasps = convert_dgrasp_labels(labels)
    assert len(grasps) == 376 and len({g.object for g in grasps}) == 20
    # D-Grasp's own joint positions (world): wrist, then 4 per finger in its order (index,
    # middle, ring, little, thumb), the last of each its own tip convention.
    ee = labels["final_ee"].reshape(-1, 21, 3)
    pose = labels["final_obj_pos"]
    theirs = {"index": (1, 2, 3), "middle": (5, 6, 7), "ring": (9, 10, 11),
              "pinky": (13, 14, 15), "thumb": (17, 18, 19)}  # fmt: skip
    ours = {"thumb": (1, 2, 3), "index": (5, 6, 7), "middle": (9, 10, 11),
            "ring": (13, 14, 15), "pinky": (17, 18, 19)}  # fmt: skip
    worst = 0.0
    for g, e, p in zip(grasps, ee, pose, strict=True):
        R = Rotation.from_quat(p[[4, 5, 6, 3]]).as_matrix()
        local = (e - p[:3]) @ R
        kp = g.keypoints()
        worst = max(worst, np.linalg.norm(kp[0] - local[0]))
        for finger in ours:
            worst = max(worst, np.abs(kp[list(ours[finger])] - local[list(theirs[finger])]).max())
    assert worst < 1e-6


def test_object_arrays_are_refused_before_their_payload_runs(tmp_path, capsys):
    arr = np.empty(1, dtype=object)
    arr[0] = Payload()
    path = _write(tmp_path / "evil.pkl", {1: {"final_qpos": arr}})
    with pytest.raises(GraspFileError, match="array of Python objects"):
        read_dgrasp_labels(path)
    assert "this must never run" not in capsys.readouterr().out


@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
def test_plain_pickles_of_every_protocol_are_read(tmp_path, protocol):
    blocks = {np.int64(1): _labels_of(_random_grasps(2), [0, 0, 0, 1, 0, 0, 0], BRICK, 0.03)}
    with open(tmp_path / "p.pkl", "wb") as handle:
        pickle.dump(blocks, handle, protocol=protocol)
    labels = read_dgrasp_labels(tmp_path / "p.pkl")
    np.testing.assert_array_equal(labels["final_qpos"], blocks[np.int64(1)]["final_qpos"])
