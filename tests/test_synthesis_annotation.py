"""Contact annotation, instruction text and perturbation on hand-built grasps."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from semgrasp_env.errors import SemGraspError
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.mano.kinematics import (
    euler_to_rotvec,
    joint_frames,
    palm_normal,
    rotvec_to_euler,
)
from semgrasp_env.synthesis import (
    GraspTarget,
    analyze_contacts,
    annotate,
    instruction_text,
    perturb,
)
from semgrasp_env.synthesis.hand import hand_geometry


def _pinch_pose() -> np.ndarray:
    """Index flexed towards an opposed thumb; middle, ring and pinky curled into the palm."""
    q = np.zeros((15, 3))
    q[0:3, 2] = np.deg2rad([35, 35, 20])  # index
    for j in (3, 6, 9):  # middle, pinky, ring
        q[j : j + 3, 2] = np.deg2rad([90, 100, 80])
    q[12] = np.deg2rad([60, -20, 0])  # thumb CMC
    q[13:15, 2] = np.deg2rad(20)
    return euler_to_rotvec(q).reshape(45)


def _ball_between_thumb_and_index(hand_pose, gap_m=0.001):
    """Centre and radius of a ball whose surface is ``gap_m`` from both distal capsules."""
    geo = hand_geometry()
    rot, pos = joint_frames(np.zeros(3), np.zeros(3), hand_pose)
    caps = {}
    for c, body in enumerate(geo.capsule_body):
        if body in (15, 3):  # thumb3, index3
            a = pos[body] + rot[body] @ geo.capsule_a[c]
            b = pos[body] + rot[body] @ geo.capsule_b[c]
            caps[int(body)] = (a, b, geo.capsule_radius[c])

    def surface_gap(x, body):
        centre, radius = x[:3], x[3]
        a, b, r = caps[body]
        t = np.clip(np.dot(centre - a, b - a) / np.dot(b - a, b - a), 0, 1)
        return np.linalg.norm(centre - (a + t * (b - a))) - r - radius

    def cost(x):
        return sum((surface_gap(x, body) - gap_m) ** 2 for body in caps) + 1e-3 * x[3] ** 2

    start = 0.5 * (caps[15][1] + caps[3][1])
    res = minimize(cost, np.concatenate([start, [0.01]]), method="Nelder-Mead",
                   options={"xatol": 1e-9, "fatol": 1e-14, "maxiter": 4000})  # fmt: skip
    return res.x[:3], res.x[3]


@pytest.fixture(scope="module")
def pinch():
    hand_pose = _pinch_pose()
    centre, radius = _ball_between_thumb_and_index(hand_pose)
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    mesh.apply_translation(centre)
    target = GraspTarget.from_mesh(mesh, "ball", cache=False)
    grasp = ReferenceGrasp(
        id="pinch", object="ball", global_orient=np.zeros(3), transl=np.zeros(3),
        hand_pose=hand_pose,
    )  # fmt: skip
    return grasp, target


def test_analysis_finds_exactly_the_touching_fingers(pinch):
    grasp, target = pinch
    a = analyze_contacts(target, grasp.global_orient, grasp.transl, grasp.hand_pose)
    assert a.in_contact == ("thumb", "index")
    # The ball was placed 1 mm from both distal capsules (icosphere facets: < 0.3 mm off).
    assert a.distance_m[0] == pytest.approx(0.001, abs=3e-4)
    assert a.distance_m[1] == pytest.approx(0.001, abs=3e-4)
    assert np.all(a.distance_m[2:] > 0.003)
    assert a.penetration_m == 0.0


def test_annotation_names_fingers_type_and_text(pinch):
    grasp, target = pinch
    ann = annotate(grasp, target, with_approach=False)
    assert ann.fingers == ("thumb", "index")
    assert not ann.palm
    assert ann.grasp_type == "pinch"
    assert ann.text == "pinch the ball with the thumb and index finger"
    # A tighter threshold than the 1 mm gap finds no contact at all.
    assert annotate(grasp, target, threshold_m=0.0005).fingers == ()


def test_annotation_reports_penetration_and_parts(pinch):
    grasp, target = pinch
    big = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    big.vertices = np.asarray(target.mesh.vertices) + 0.0  # same ball, with part labels
    centre = target.mesh.bounds.mean(axis=0)

    def part_at(points):
        return ["top" if p[2] > centre[2] else "bottom" for p in points]

    labelled = GraspTarget.from_mesh(target.mesh, "ball", part_at=part_at, cache=False)
    ann = annotate(grasp, labelled, with_approach=False)
    assert set(ann.parts) <= {"top", "bottom"} and ann.parts
    assert ann.text.startswith(f"pinch the ball by its {ann.parts[0]} with")
    # Moving the hand 4 mm into the ball along the thumb-index line makes it penetrate.
    kp = grasp.keypoints()
    into = (kp[8] - kp[4]) / np.linalg.norm(kp[8] - kp[4]) * -0.004
    deeper = grasp.replace(transl=grasp.transl + into)
    assert annotate(deeper, target).penetration_m > 0.002


@pytest.mark.parametrize(
    ("fingers", "palm", "parts", "expected"),
    [
        (("thumb", "index", "middle"), False, (), "hold the pen with the thumb, index and "
         "middle fingers"),
        (("thumb", "index", "middle", "ring", "pinky"), False, ("handle",),
         "hold the mug by its handle with the thumb and four fingers"),
        (("thumb", "index", "middle", "ring", "pinky"), True, (), "grasp the can with the "
         "whole hand"),
        (("index", "middle", "ring", "pinky"), False, ("handle",), "hook the mug by its "
         "handle with four fingers"),
    ],
)  # fmt: skip
def test_instruction_text(fingers, palm, parts, expected):
    label = expected.split(" the ")[1].split(" ")[0]
    assert instruction_text(label, fingers, palm, parts) == expected


def test_instruction_text_rejects_unknown_fingers():
    with pytest.raises(SemGraspError, match="unknown finger"):
        instruction_text("mug", ("thumb", "fifth"), False)


def test_annotation_needs_mano_form(pinch):
    _, target = pinch
    joints = ReferenceGrasp(id="j", object="ball", joints=np.zeros((21, 3)))
    with pytest.raises(SemGraspError, match="MANO parameters"):
        annotate(joints, target)


# ----------------------------------------------------------------------------- perturb
def _grasps():
    rng = np.random.default_rng(3)
    return [
        ReferenceGrasp(
            id=f"g{k}", object="mug", global_orient=rng.normal(size=3) * 0.5,
            transl=rng.normal(size=3) * 0.05, hand_pose=_pinch_pose(), text="hold it",
        )
        for k in range(4)
    ]  # fmt: skip


def test_perturb_translation_moves_every_keypoint_by_the_offset():
    grasps = _grasps()
    moved = perturb(grasps, translation_m=0.03, seed=1)
    for g, m in zip(grasps, moved, strict=True):
        shift = m.keypoints() - g.keypoints()
        assert np.allclose(shift, shift[0], atol=1e-12)
        assert np.linalg.norm(shift[0]) == pytest.approx(0.03, abs=1e-12)
        assert m.id == f"{g.id}~t30mm" and m.object == g.object and m.text == g.text
        assert np.array_equal(m.hand_pose, g.hand_pose)
    # Directions differ between grasps, and the same seed gives the same copies.
    d = [m.transl - g.transl for g, m in zip(grasps, moved, strict=True)]
    assert not np.allclose(d[0], d[1])
    assert all(a == b for a, b in zip(moved, perturb(grasps, translation_m=0.03, seed=1),
                                       strict=True))  # fmt: skip


def test_perturb_back_moves_against_the_palm_normal():
    grasps = _grasps()
    for g, b in zip(grasps, perturb(grasps, translation_m=0.03, direction="back"), strict=True):
        shift = b.keypoints()[0] - g.keypoints()[0]
        assert np.allclose(shift, -0.03 * palm_normal(g.keypoints()), atol=1e-12)
    with pytest.raises(SemGraspError, match="direction"):
        perturb(grasps, translation_m=0.03, direction="sideways")


def test_perturb_rotation_turns_about_the_wrist_by_the_angle():
    grasps = _grasps()
    turned = perturb(grasps, rotation_rad=0.35, seed=2)
    for g, t in zip(grasps, turned, strict=True):
        rel = (
            Rotation.from_rotvec(np.array(t.global_orient))
            * Rotation.from_rotvec(np.array(g.global_orient)).inv()
        )
        assert rel.magnitude() == pytest.approx(0.35, abs=1e-9)
        assert np.allclose(t.keypoints()[0], g.keypoints()[0], atol=1e-12)  # wrist stays
        assert np.max(np.linalg.norm(t.keypoints() - g.keypoints(), axis=1)) > 0.02
        assert t.id.endswith("~r20.1deg")


def test_perturb_opens_the_fingers():
    grasps = _grasps()
    half = perturb(grasps, finger_open=0.5)
    flat = perturb(grasps, finger_open=1.0)
    for g, h, f in zip(grasps, half, flat, strict=True):
        euler = rotvec_to_euler(g.hand_pose.reshape(15, 3))
        assert np.allclose(rotvec_to_euler(h.hand_pose.reshape(15, 3)), 0.5 * euler, atol=1e-9)
        assert np.allclose(f.hand_pose, 0.0, atol=1e-12)
        assert np.array_equal(h.transl, g.transl) and h.id.endswith("~open50")


def test_perturb_validates():
    grasps = _grasps()
    with pytest.raises(SemGraspError, match="nothing to do"):
        perturb(grasps)
    with pytest.raises(SemGraspError, match="finger_open"):
        perturb(grasps, finger_open=1.5)
    with pytest.raises(SemGraspError, match="translation_m"):
        perturb(grasps, translation_m=-0.01)
    joints = [ReferenceGrasp(id="j", object="mug", joints=np.ones((21, 3)))]
    moved = perturb(joints, translation_m=0.01, rotation_rad=0.1)
    assert np.allclose(moved[0].joints[0], joints[0].joints[0] + (moved[0].joints[0] - 1.0))
    with pytest.raises(SemGraspError, match="MANO parameters"):
        perturb(joints, finger_open=0.5)
