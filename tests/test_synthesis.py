"""Grasp synthesis: hand geometry, torch FK, signed distance, optimiser, hold test, CLI."""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np
import pytest
import torch
import trimesh

from semgrasp_env.cli import main
from semgrasp_env.errors import AssetError, SemGraspError
from semgrasp_env.grasp_io import load_grasps
from semgrasp_env.mano.constants import JOINT_NAMES, JOINT_RANGES, REST_JOINTS
from semgrasp_env.mano.kinematics import euler_to_rotvec, keypoints
from semgrasp_env.mano.model import PHALANX_RADII_M, hand_model, palm_hull_vertices
from semgrasp_env.mano.pose import qpos
from semgrasp_env.synthesis import (
    GraspSynthesizer,
    GraspTarget,
    SynthesisConfig,
    SynthesisConfigError,
    SynthesisError,
    analyze_contacts,
    synthesize,
)
from semgrasp_env.synthesis.hand import fk_torch, hand_geometry, keypoints_torch, rotvec_matrix
from semgrasp_env.synthesis.physics import HoldTest
from semgrasp_env.synthesis.sdf import MeshSDF

#: A fast configuration for tests: small batches, short optimisation.
FAST = SynthesisConfig(batch=8, iterations=120, max_rounds=3, physics_check="none")


def _random_poses(rng, n):
    q = rng.uniform(JOINT_RANGES[..., 0], JOINT_RANGES[..., 1], size=(n, 15, 3))
    return rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 0.1, q


def test_torch_fk_matches_mano_keypoints():
    go, tr, q = _random_poses(np.random.default_rng(0), 16)
    rot, pos = fk_torch(
        rotvec_matrix(torch.tensor(go)), torch.tensor(tr + REST_JOINTS[0]), torch.tensor(q)
    )
    ours = keypoints_torch(rot, pos).numpy()
    ref = keypoints(go, tr, euler_to_rotvec(q).reshape(16, 45))
    assert np.max(np.abs(ours - ref)) < 1e-6


def test_hand_geometry_is_the_mujoco_hand():
    geo = hand_geometry()
    for c, body in enumerate(geo.capsule_body):
        assert geo.capsule_radius[c] == pytest.approx(PHALANX_RADII_M[JOINT_NAMES[body]])
    assert np.allclose(
        np.sort(geo.palm_vertices, axis=0), np.sort(palm_hull_vertices(), axis=0), atol=1e-6
    )  # fmt: skip (MuJoCo stores mesh vertices in float32)
    # Capsule ends placed by our FK coincide with MuJoCo's geoms at the same pose.
    go, tr, q = _random_poses(np.random.default_rng(1), 1)
    model = hand_model()
    data = mujoco.MjData(model)
    data.qpos[:] = qpos(go[0], tr[0], euler_to_rotvec(q[0]).reshape(45))
    mujoco.mj_forward(model, data)
    rot, pos = fk_torch(rotvec_matrix(torch.tensor(go)), torch.tensor(tr + REST_JOINTS[0]),
                        torch.tensor(q))  # fmt: skip
    rot, pos = rot[0].numpy(), pos[0].numpy()
    for c, body in enumerate(geo.capsule_body):
        g = model.geom(geo.capsule_name[c]).id
        centre = pos[body] + rot[body] @ (0.5 * (geo.capsule_a[c] + geo.capsule_b[c]))
        axis = rot[body] @ (geo.capsule_b[c] - geo.capsule_a[c])
        assert np.allclose(centre, data.geom_xpos[g], atol=1e-9)
        z = data.geom_xmat[g].reshape(3, 3)[:, 2]
        assert abs(abs(np.dot(axis / np.linalg.norm(axis), z)) - 1) < 1e-9
        assert np.linalg.norm(axis) == pytest.approx(2 * model.geom_size[g, 1], abs=1e-9)


def test_signed_distance_of_primitives():
    rng = np.random.default_rng(2)
    ball = MeshSDF(trimesh.creation.icosphere(4, radius=0.04), cache=False)
    p = rng.uniform(-0.06, 0.06, size=(2000, 3))
    exact = np.linalg.norm(p, axis=1) - 0.04
    near = np.abs(exact) < 0.01
    assert np.max(np.abs(ball(p)[near] - exact[near])) < 6e-4  # grid, near the surface
    assert np.max(np.abs(ball.closest(p).distance - exact)) < 1e-4  # facets of the icosphere
    box = MeshSDF(trimesh.creation.box((0.06, 0.08, 0.2)), voxel_m=0.003, cache=False)
    q = np.abs(p) - [0.03, 0.04, 0.1]
    box_exact = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    assert np.max(np.abs(box.closest(p).distance - box_exact)) < 1e-6
    assert box(np.zeros(3)) < -0.02  # inside is negative (coarse far from the surface)
    t = torch.tensor(p[:50], requires_grad=True)
    box.torch(t).sum().backward()
    assert torch.isfinite(t.grad).all() and t.grad.abs().sum() > 0


def test_signed_distance_rejects_bad_meshes():
    with pytest.raises(AssetError, match="millimetres"):
        MeshSDF(trimesh.creation.box((60.0, 80.0, 200.0)), cache=False)
    with pytest.raises(AssetError, match="no faces"):
        MeshSDF(trimesh.Trimesh(np.zeros((3, 3)), np.zeros((0, 3), dtype=int)), cache=False)


@pytest.fixture(scope="module")
def can():
    return GraspTarget.from_mesh(trimesh.creation.cylinder(0.033, 0.12, sections=48), "can")


@pytest.fixture(scope="module")
def can_grasps(can):
    return GraspSynthesizer(FAST).synthesize(can, 2, seed=0)


def test_synthesised_grasps_touch_without_penetrating(can, can_grasps):
    assert len(can_grasps.grasps) == 2
    for grasp, report in zip(can_grasps.grasps, can_grasps.reports, strict=True):
        assert grasp.form == "mano" and grasp.object == "can"
        a = analyze_contacts(can, grasp.global_orient, grasp.transl, grasp.hand_pose)
        assert a.penetration_m <= 0.005
        assert len(a.fingers_in_contact) >= 3 and "thumb" in a.fingers_in_contact
        assert report.penetration_m == pytest.approx(a.penetration_m)
        # Inside the MuJoCo joint ranges: qpos() needs no clipping.
        fit = qpos(grasp.global_orient, grasp.transl, grasp.hand_pose, return_residual=True)
        assert not fit.clipped
    ids = [g.id for g in can_grasps.grasps]
    assert ids == ["can-000", "can-001"]


def test_synthesis_is_deterministic(can):
    tiny = dataclasses.replace(FAST, batch=3, iterations=20, min_fingers=1, max_rounds=1,
                               max_gravity_residual=1.0, require_thumb=False)  # fmt: skip
    runs = [GraspSynthesizer(tiny).synthesize(can, 1, seed=5).grasps[0] for _ in range(2)]
    assert np.array_equal(runs[0].hand_pose, runs[1].hand_pose)
    assert np.array_equal(runs[0].transl, runs[1].transl)
    other = GraspSynthesizer(tiny).synthesize(can, 1, seed=6).grasps[0]
    assert not np.array_equal(runs[0].transl, other.transl)


def test_hold_test_phases(can, can_grasps):
    hold = HoldTest(can.hulls, mass_kg=0.1)
    g = can_grasps.grasps[0]
    far = g.replace(transl=g.transl + 0.2)  # the hand 20 cm from the object
    # Without gravity (settling only) an untouched object stays where it is ...
    still = hold(far.global_orient, far.transl, far.hand_pose, seconds=0.0)
    assert still.held and still.max_slide_m < 1e-6
    # ... with gravity along the palm normal it falls away from the hand.
    fallen = hold(far.global_orient, far.transl, far.hand_pose, seconds=0.3)
    assert not fallen.held and fallen.max_slide_m > 0.02


def test_synthesis_gives_up_with_a_clear_error(can):
    cfg = dataclasses.replace(FAST, max_rounds=1, iterations=5, batch=2, min_fingers=5)
    with pytest.raises(SynthesisError, match="passed the checks"):
        GraspSynthesizer(cfg).synthesize(can, 3, seed=0)


def test_config_validation():
    with pytest.raises(SynthesisConfigError, match="batch"):
        SynthesisConfig(batch=0)
    with pytest.raises(SynthesisConfigError, match="physics_check"):
        SynthesisConfig(physics_check="maybe")
    with pytest.raises(SynthesisConfigError, match="target_depth_m"):
        SynthesisConfig(target_depth_m=0.006)
    with pytest.raises(SemGraspError, match="n must be"):
        GraspSynthesizer(FAST).synthesize(None, 0)  # type: ignore[arg-type]


def test_synthesize_annotates_texts(can):
    tiny = dataclasses.replace(FAST, batch=3, iterations=20, min_fingers=1, max_rounds=1,
                               max_gravity_residual=1.0, require_thumb=False)  # fmt: skip
    result = synthesize(can, 1, seed=1, config=tiny)
    assert result.grasps[0].text.split()[0] in ("pinch", "hold", "grasp", "hook", "touch")
    assert " the can " in f" {result.grasps[0].text} "


def test_cli_synthesize_and_annotate(tmp_path, capsys):
    mesh = tmp_path / "tin.obj"
    trimesh.creation.cylinder(0.03, 0.1, sections=32).export(mesh)
    out = tmp_path / "tin.json"
    code = main(["synthesize", str(mesh), "--n", "1", "--out", str(out), "--physics", "none",
                 "--batch", "8", "--iterations", "120", "--quiet"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    grasps = load_grasps(out)
    assert len(grasps) == 1 and grasps[0].text
    notes = tmp_path / "notes.jsonl"
    relabelled = tmp_path / "relabelled.json"
    code = main(["annotate", str(out), "--out", str(notes), "--grasps-out", str(relabelled)])
    assert code == 0
    row = json.loads(notes.read_text().splitlines()[0])
    assert "thumb" in row["fingers"] and row["text"] == grasps[0].text
    assert load_grasps(relabelled)[0].text == grasps[0].text
    assert "thumb" in capsys.readouterr().out


def test_cli_reports_bad_input(tmp_path, capsys):
    assert main(["synthesize", str(tmp_path / "missing.obj"), "--out", "x.json"]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["synthesize", "can", "--out", "grasps.txt"]) == 2
