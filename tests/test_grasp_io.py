"""Reference grasp files: round trips for every format and form, one test per bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semgrasp_env import mano
from semgrasp_env.errors import GraspFileError, GraspValidationError, NonZeroBetasWarning
from semgrasp_env.grasp import ReferenceGrasp, T_theta_to_mano, mano_to_T_theta
from semgrasp_env.grasp_io import load_grasps, load_grasps_partial, save_grasps

OBJECTS = {"mug", "box"}


def make_grasps(n=4, seed=0):
    rng = np.random.default_rng(seed)
    return [
        ReferenceGrasp(
            id=f"g{i}",
            object="mug" if i % 2 else "box",
            global_orient=rng.normal(size=3),
            transl=rng.normal(scale=0.05, size=3),
            hand_pose=rng.normal(scale=0.3, size=45),
            text=None if i == 0 else f"hold it, take {i}",
        )
        for i in range(n)
    ]


def good_entry(**overrides):
    entry = {
        "id": "a",
        "object": "mug",
        "global_orient": [0.1, 0.2, 0.3],
        "transl": [0.01, -0.02, 0.03],
        "hand_pose": [0.05] * 45,
    }
    entry.update(overrides)
    return {k: v for k, v in entry.items() if v is not None}


def write_json(tmp_path, entries, name="g.json"):
    path = tmp_path / name
    path.write_text(json.dumps(entries))
    return path


@pytest.mark.parametrize("suffix", [".npz", ".json", ".jsonl"])
@pytest.mark.parametrize("form", ["mano", "T"])
def test_round_trip_mano_grasps(tmp_path, suffix, form):
    grasps = make_grasps()
    path = save_grasps(tmp_path / f"set{suffix}", grasps, form=form)
    back = load_grasps(path, objects=OBJECTS)
    assert [g.id for g in back] == [g.id for g in grasps]
    for a, b in zip(grasps, back, strict=True):
        assert (a.object, a.text) == (b.object, b.text)
        np.testing.assert_allclose(b.keypoints(), a.keypoints(), atol=1e-12)
        if form == "mano":
            assert a == b  # bit-exact


@pytest.mark.parametrize("suffix", [".npz", ".json", ".jsonl"])
def test_round_trip_keypoint_grasps(tmp_path, suffix):
    grasps = [
        ReferenceGrasp(id=g.id, object=g.object, joints=g.keypoints(), text=g.text)
        for g in make_grasps()
    ]
    back = load_grasps(save_grasps(tmp_path / f"kp{suffix}", grasps), objects=OBJECTS)
    assert back == grasps
    assert all(g.form == "joints" for g in back)


def test_T_theta_conversion_is_exact_both_ways():
    rng = np.random.default_rng(3)
    for _ in range(20):
        go, transl, hand_pose = rng.normal(size=3), rng.normal(size=3) * 0.1, rng.normal(size=45)
        T, theta = mano_to_T_theta(go, transl, hand_pose)
        go2, transl2, hand_pose2 = T_theta_to_mano(T, theta)
        T2, theta2 = mano_to_T_theta(go2, transl2, hand_pose2)
        np.testing.assert_allclose(T2, T, atol=1e-14)
        np.testing.assert_allclose(
            mano.keypoints(go2, transl2, hand_pose2),
            mano.keypoints(go, transl, hand_pose),
            atol=1e-14,
        )
        np.testing.assert_array_equal(theta2, theta)
        # T's translation is the wrist joint in the object frame.
        np.testing.assert_allclose(T[:3, 3], mano.keypoints(go, transl, hand_pose)[0])


def test_paper_form_loads(tmp_path):
    g = make_grasps(1)[0]
    T, theta = g.T_theta()
    path = write_json(tmp_path, [{"object": "box", "T": T.tolist(), "theta": theta.tolist()}])
    (back,) = load_grasps(path, objects=OBJECTS)
    assert back.id == "0"  # default id: the entry index
    np.testing.assert_allclose(back.keypoints(), g.keypoints(), atol=1e-12)


def test_relative_mesh_path_resolves_against_the_file(tmp_path):
    (tmp_path / "meshes").mkdir()
    mesh = tmp_path / "meshes" / "thing.obj"
    mesh.write_text("v 0 0 0\n")
    path = write_json(tmp_path, [good_entry(object="meshes/thing.obj")])
    (g,) = load_grasps(path, objects=OBJECTS)
    assert g.object == str(mesh.resolve())
    # Saved next to the mesh folder, the path is written relative again.
    out = save_grasps(tmp_path / "again.json", [g])
    assert json.loads(out.read_text())[0]["object"] == "meshes/thing.obj"


def expect_invalid(tmp_path, entry, field, *patterns):
    path = write_json(tmp_path, [entry])
    with pytest.raises(GraspValidationError) as info:
        load_grasps(path, objects=OBJECTS)
    err = info.value
    assert err.field == field
    assert err.index == 0
    message = str(err)
    assert "entry 0" in message
    for pattern in patterns:
        assert pattern in message, message
    return err


def test_bad_wrong_shape(tmp_path):
    expect_invalid(tmp_path, good_entry(transl=[0.0, 0.1]), "transl", "wrong shape (2,)", "(3,)")


def test_bad_nan_and_inf(tmp_path):
    expect_invalid(
        tmp_path, good_entry(hand_pose=[float("nan")] + [0.0] * 44), "hand_pose", "NaN or inf"
    )
    path = tmp_path / "inf.npz"
    np.savez(
        path,
        object=np.array(["mug"]),
        global_orient=np.full((1, 3), np.inf),
        transl=np.zeros((1, 3)),
        hand_pose=np.zeros((1, 45)),
    )
    with pytest.raises(GraspValidationError, match=r"global_orient.*NaN or inf"):
        load_grasps(path, objects=OBJECTS)


def test_bad_rotation_vector_longer_than_2pi(tmp_path):
    pose = [0.0] * 45
    pose[12:15] = [0.0, 0.0, 45.0]  # degrees by mistake, joint 5 = middle2
    err = expect_invalid(tmp_path, good_entry(hand_pose=pose), "hand_pose", "middle2", "deg2rad")
    assert "2 pi" in err.reason
    expect_invalid(tmp_path, good_entry(global_orient=[90.0, 0, 0]), "global_orient", "2 pi")


def test_bad_millimetres(tmp_path):
    expect_invalid(
        tmp_path, good_entry(transl=[12.0, -80.0, 30.0]), "transl", "millimetres", "divide by 1000"
    )
    joints = (mano.keypoints(np.zeros(3), np.zeros(3), np.zeros(45)) * 1000).tolist()
    expect_invalid(tmp_path, {"object": "mug", "joints": joints}, "joints", "millimetres")


def test_bad_missing_fields(tmp_path):
    expect_invalid(tmp_path, good_entry(transl=None), "transl", "missing field 'transl'")
    expect_invalid(tmp_path, good_entry(object=None), "object", "missing field 'object'")
    entry = good_entry(hand_pose=None)
    entry["hand_pos"] = [0.0] * 45
    expect_invalid(tmp_path, entry, "hand_pose", "did you mean 'hand_pose'")
    err = expect_invalid(tmp_path, {"object": "mug", "id": "x"}, None, "no grasp")
    assert "grasp 'x'" in str(err)


def test_bad_two_forms_at_once(tmp_path):
    entry = good_entry(T=np.eye(4).tolist(), theta=np.zeros((15, 3)).tolist())
    expect_invalid(tmp_path, entry, None, "two grasp forms", "MANO", "paper")


def test_bad_unknown_object(tmp_path):
    expect_invalid(
        tmp_path,
        good_entry(object="mugg"),
        "object",
        "unknown object 'mugg'",
        "did you mean 'mug'",
        "objects add",
    )
    expect_invalid(tmp_path, good_entry(object="gone/none.obj"), "object", "not found")


def test_bad_rotation_matrix_in_T(tmp_path):
    T = np.eye(4)
    T[0, 0] = 2.0
    entry = {"object": "mug", "T": T.tolist(), "theta": np.zeros((15, 3)).tolist()}
    expect_invalid(tmp_path, entry, "T", "not a rotation matrix")


def test_bad_duplicate_id(tmp_path):
    path = write_json(tmp_path, [good_entry(), good_entry()])
    loaded = load_grasps_partial(path, objects=OBJECTS)
    assert len(loaded.grasps) == 1
    assert "duplicate id 'a'" in loaded.rejected[0].reason


def test_non_zero_betas_warns_and_keeps(tmp_path):
    path = write_json(tmp_path, [good_entry(betas=[0.5] + [0.0] * 9)])
    with pytest.warns(NonZeroBetasWarning, match="mean-shape"):
        (g,) = load_grasps(path, objects=OBJECTS)
    assert g.betas[0] == 0.5


def test_partial_load_keeps_good_and_names_bad(tmp_path):
    path = tmp_path / "mixed.jsonl"
    bad = good_entry(id="bad", transl=[1e3, 0, 0])
    lines = [
        json.dumps(good_entry(id="ok1")),
        "{not json",
        json.dumps(bad),
        "",
        json.dumps(good_entry(id="ok2")),
    ]
    path.write_text("\n".join(lines) + "\n")
    loaded = load_grasps_partial(path, objects=OBJECTS)
    assert [g.id for g in loaded.grasps] == ["ok1", "ok2"]
    assert [(r.entry, r.id) for r in loaded.rejected] == [(1, None), (2, "bad")]
    assert "line 2 is not valid JSON" in loaded.rejected[0].reason
    assert "millimetres" in loaded.rejected[1].reason
    with pytest.raises(GraspValidationError, match="2 of 4 entries are invalid"):
        load_grasps(path, objects=OBJECTS)


def test_file_level_errors(tmp_path):
    with pytest.raises(GraspFileError, match="no such grasp file"):
        load_grasps(tmp_path / "nope.json")
    with pytest.raises(GraspFileError, match="unknown grasp file type"):
        load_grasps(tmp_path / "grasps.csv")
    bad = tmp_path / "bad.json"
    bad.write_text('[{"object": "mug",}]')
    with pytest.raises(GraspFileError, match="not valid JSON"):
        load_grasps(bad)
    bad.write_text('{"object": "mug"}')
    with pytest.raises(GraspFileError, match="list of grasp objects"):
        load_grasps(bad)
    npz = tmp_path / "bad.npz"
    np.savez(npz, object=np.array(["mug", "box"]), transl=np.zeros((3, 3)))
    with pytest.raises(GraspFileError, match="disagree on the number of grasps"):
        load_grasps(npz)
    np.savez(npz, object=np.array([{"a": 1}], dtype=object))
    with pytest.raises(GraspFileError, match="Python object arrays"):
        load_grasps(npz)


def test_npz_refuses_mixed_forms(tmp_path):
    g = make_grasps(1)[0]
    kp = ReferenceGrasp(id="k", object="mug", joints=g.keypoints())
    with pytest.raises(GraspFileError, match="one form"):
        save_grasps(tmp_path / "mixed.npz", [g, kp])
    back = load_grasps(save_grasps(tmp_path / "mixed.jsonl", [g, kp]), objects=OBJECTS)
    assert back == [g, kp]


def test_reference_grasp_is_frozen_and_validates():
    g = make_grasps(1)[0]
    with pytest.raises(AttributeError):
        g.id = "other"
    with pytest.raises(ValueError, match="read-only"):
        g.transl[0] = 1.0
    with pytest.raises(ValueError, match="exactly one form"):
        ReferenceGrasp(id="x", object="mug")
    assert g.replace(text="new").text == "new"
