"""The retargeter's contact stage (MANO contacts, contact task) and sequences."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from semgrasp_env.retarget import (
    CONTACT_PARTS,
    RetargetConfig,
    RetargetConfigError,
    RetargetInputError,
)
from semgrasp_env.retarget.contact_map import mano_contacts, mano_part_gaps
from semgrasp_env.retarget.samples import natural_mano_grasps
from semgrasp_env.retarget.tasks import ContactTask, PenetrationTask

from semgrasp_env import retarget
from semgrasp_env.cli import main
from semgrasp_env.grasp_io import load_grasps
from semgrasp_env.mano.constants import TIP_KEYPOINTS
from semgrasp_env.mano.kinematics import keypoints
from semgrasp_env.mano.model import PHALANX_RADII_M, palm_hull_vertices
from semgrasp_env.paths import grasp_file
from semgrasp_env.shadow import hand_model


def _plane(height: float):
    """Signed distance of the half-space z < height (the object below the plane)."""

    def sdf(points):
        p = np.asarray(points, dtype=float)
        return p[:, 2] - height, np.tile([0.0, 0.0, 1.0], (len(p), 1))

    return sdf


def _box_around(k: np.ndarray) -> np.ndarray:
    """A 6 cm cube between the tips and the knuckles of a grasp (the hand sinks into it)."""
    tips = k[list(TIP_KEYPOINTS)]
    centre = 0.5 * (tips.mean(axis=0) + k[[5, 9, 13, 17]].mean(axis=0))
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    return centre + 0.03 * corners


def test_contact_parts_cover_the_hand_once():
    model = hand_model()
    assert len(CONTACT_PARTS) == 16 and CONTACT_PARTS[0].name == "palm"
    bodies = [b for p in CONTACT_PARTS for b in p.shadow_bodies]
    assert len(bodies) == len(set(bodies)) == 17
    for b in bodies:
        model.body(b)  # exists
    assert {p.mano_segment for p in CONTACT_PARTS[1:]} == {
        (k + i, k + i + 1) for k in (1, 5, 9, 13, 17) for i in range(3)
    }


def test_mano_part_gaps_against_a_plane():
    """Capsule gaps are the lowest axis end minus the radius (the distal capsule ends one
    radius before the tip); the palm's is its hull's lowest vertex, turned with the true
    global rotation (which the keypoints alone must recover)."""
    rng = np.random.default_rng(3)
    orient = Rotation.random(random_state=4).as_rotvec()
    pose = rng.normal(scale=0.2, size=45)
    k = keypoints(orient, np.array([0.01, -0.02, 0.03]), pose)
    gaps = mano_part_gaps(k, _plane(-0.05))
    for part, gap in zip(CONTACT_PARTS[1:], gaps[1:], strict=True):
        a, b = k[part.mano_segment[0]], k[part.mano_segment[1]]
        r = part.mano_radius_m
        if part.mano_segment[1] in TIP_KEYPOINTS:
            b = a + (b - a) * (1 - r / np.linalg.norm(b - a))
        assert gap == pytest.approx(min(a[2], b[2]) + 0.05 - r, abs=1e-9), part.name
    wrist = k[0]
    verts = palm_hull_vertices() @ Rotation.from_rotvec(orient).as_matrix().T + wrist
    assert gaps[0] == pytest.approx(verts[:, 2].min() + 0.05, abs=1e-6)
    assert PHALANX_RADII_M["thumb3"] == CONTACT_PARTS[3].mano_radius_m
    touching = mano_contacts(k, _plane(float(k[:, 2].min()) + 0.002))
    assert touching.any() and not touching.all()


def test_contact_task_drives_a_part_to_its_gap():
    model = hand_model()
    probes = PenetrationTask(model, weight=1.0)
    task = ContactTask(probes, [[model.body("robot0:ffdistal").id]], weight=1.0, target_m=-0.0005)
    with pytest.raises(RetargetConfigError, match="has no probe"):
        ContactTask(probes, [[0]], weight=1.0, target_m=0.0)
    import mink

    cfg = mink.Configuration(model)
    probes.set_sdf(_plane(0.0))
    task.set_active([False])
    assert np.all(task.compute_error(cfg) == 0) and np.all(task.compute_jacobian(cfg) == 0)
    task.set_active([True])
    gap = task.part_gaps(cfg)[0]
    assert task.compute_error(cfg)[0] == pytest.approx(gap + 0.0005)
    # The Jacobian of the gap against the plane is the lowest probe's z Jacobian.
    jac = task.compute_jacobian(cfg)[0]
    dz = np.zeros(model.nv)
    dz[2] = 1.0  # wrist_tz moves every probe up 1 m per unit
    assert jac @ dz == pytest.approx(1.0)


def test_the_contact_stage_puts_contact_links_on_the_surface():
    """A box the keypoint fit sinks ~2 cm into: the contact stage brings the links of the
    MANO parts touching it near its surface and the hand mostly out of it."""
    kp, _, _ = natural_mano_grasps(4, seed=0)
    solver = retarget.retargeter()
    errors = []
    for k in kp[:3]:
        box = _box_around(k)
        sdf = retarget.as_signed_distance(box)
        free = solver.fit(k)
        fit = solver.fit(k, sdf)
        assert free.contacts is None and free.contact_gaps is None
        np.testing.assert_array_equal(fit.contacts, mano_contacts(k, sdf))
        assert fit.contacts.sum() >= 8
        depth_free = solver.penetration_task.depth_of(free.qpos, sdf)
        assert depth_free > 0.015
        assert fit.penetration < 0.5 * depth_free
        error = np.abs(fit.contact_gaps[fit.contacts] - solver.config.contact_target_m)
        assert np.median(error) < 0.003
        errors.extend(error)
        np.testing.assert_allclose(
            fit.penetration, solver.penetration_task.depth_of(fit.qpos, sdf), atol=1e-9
        )
    # Over the three boxes (one box's median alone is above 1 mm).
    assert np.median(errors) < 0.002
    # Without contact iterations the stage only measures.
    k = kp[0]
    sdf = retarget.as_signed_distance(_box_around(k))
    measured = RetargetConfig(contact_iterations=0).build().fit(k, sdf)
    np.testing.assert_allclose(measured.qpos, solver.fit(k).qpos, atol=1e-12)
    assert measured.contacts.any()


def test_given_contacts_replace_the_ones_the_keypoints_find():
    kp, _, _ = natural_mano_grasps(1, seed=0)
    sdf = retarget.as_signed_distance(_box_around(kp[0]))
    solver = retarget.retargeter()
    found = solver.fit(kp[0], sdf).contacts
    only = np.zeros(len(CONTACT_PARTS), dtype=bool)
    only[np.flatnonzero(found)[0]] = True
    fit = solver.fit(kp[0], sdf, contacts=only)
    np.testing.assert_array_equal(fit.contacts, only)
    part = np.flatnonzero(only)[0]
    assert abs(fit.contact_gaps[part]) <= 0.001  # alone, it ends within 1 mm of the surface
    with pytest.raises(RetargetInputError, match="16 bools"):
        solver.fit(kp[0], sdf, contacts=[True] * 3)
    with pytest.raises(RetargetInputError, match="pass sdf"):
        solver.fit(kp[0], contacts=only)


def test_contact_config_is_validated():
    for bad in (
        {"contact_target_m": 0.01},
        # less than the 0.5 mm the contacts press in
        {"contact_target_m": -0.0005, "contact_allowance_m": 0.0001},
        {"contact_iterations": -1},
        {"contact_step": 0.0},
        {"contact_step": 1.5},
        {"contact_penetration_weight": -1.0},
        {"contact_tolerance_m": 0.0},
        {"velocity_weight": -1.0},
    ):
        with pytest.raises(RetargetConfigError):
            RetargetConfig(**bad)


def _motion(frames: int = 30) -> np.ndarray:
    """A grasp closing while the whole hand turns and moves (object frame, metres)."""
    start = np.zeros(45)
    end = np.tile([0.0, 0.0, 0.9], 15)
    out = []
    for t in np.linspace(0.0, 1.0, frames):
        orient = Rotation.from_euler("xyz", [0.3 * t, -0.2 * t, 0.5 * t]).as_rotvec()
        out.append(keypoints(orient, np.array([0.02 * t, 0.0, -0.01 * t]), start + t * end))
    return np.array(out)


def test_sequences_are_warm_started_and_smooth():
    motion = _motion()
    solver = RetargetConfig().build()
    seq = retarget.to_shadow_sequence(motion)
    single = retarget.to_shadow(motion)
    assert [f.id for f in seq] == [str(t) for t in range(len(motion))]
    np.testing.assert_allclose(seq[0].qpos, solver.fit(motion[0]).qpos, atol=1e-12)
    change = lambda fits: np.abs(np.diff([f.qpos[6:] for f in fits], axis=0)).mean()  # noqa: E731
    assert change(seq) <= change(single) + 1e-9
    tips = np.array([f.tip_residuals for f in seq])
    assert np.median(tips) < 0.004
    # A still hand stays put (the warm start is the previous fit moved into the new solve
    # frame; it only goes on converging a little).
    still = solver.fit_sequence(np.repeat(motion[10:11], 4, axis=0))
    for before, after in itertools.pairwise(still):
        np.testing.assert_allclose(after.qpos, before.qpos, atol=5e-3)


def test_velocity_weight_trades_smoothness_for_accuracy():
    motion = _motion(20) + np.random.default_rng(0).normal(scale=0.002, size=(20, 21, 3))
    loose = RetargetConfig(velocity_weight=0.0).build().fit_sequence(motion)
    stiff = RetargetConfig(velocity_weight=0.3).build().fit_sequence(motion)
    change = lambda fits: np.abs(np.diff([f.qpos[6:] for f in fits], axis=0)).mean()  # noqa: E731
    tip = lambda fits: np.median([f.tip_residuals for f in fits])  # noqa: E731
    assert change(stiff) < change(loose)
    assert tip(stiff) > tip(loose)


def test_fits_keep_their_contacts_through_the_file(tmp_path):
    kp, _, _ = natural_mano_grasps(2, seed=0)
    fits = [retarget.to_shadow(kp[0], object=_box_around(kp[0]))[0], retarget.to_shadow(kp[1])[0]]
    back = retarget.load_fits(retarget.save_fits(tmp_path / "f.npz", fits))
    np.testing.assert_array_equal(back[0].contacts, fits[0].contacts)
    np.testing.assert_array_equal(back[0].contact_gaps, fits[0].contact_gaps)
    assert back[1].contacts is None and back[1].contact_gaps is None


def test_retarget_cli_with_the_object_fits_as_the_env_does(tmp_path, capsys):
    """``retarget --object`` and ``ShadowLiftEnv(fit_with_object=True)`` share one path."""
    import gymnasium as gym
    import mujoco

    from semgrasp_env.shadow import qpos_in_world

    grasps = load_grasps(grasp_file("default"))[:2]
    out = tmp_path / "fits.npz"
    assert main(["retarget", "default", "--out", str(out), "--object", "--no-progress"]) == 0
    assert "contact stage:" in capsys.readouterr().out
    fits = retarget.load_fits(out)[:2]
    assert all(f.contacts is not None and f.contacts.any() for f in fits)
    env = gym.make("SemGrasp/ShadowLift-v2", grasps="default", fit_with_object=True)
    try:
        for i, (g, fit) in enumerate(zip(grasps, fits, strict=True)):
            p = env.unwrapped.placement(i)
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, p.R.ravel())
            t = p.reference.qpos[:3] - qpos_in_world(fit.qpos, np.zeros(3), quat)[:3]
            np.testing.assert_allclose(
                p.reference.qpos, qpos_in_world(fit.qpos, t, quat), atol=1e-9
            )
            assert fit.id == g.id
    finally:
        env.close()


def test_hull_distance_skips_far_hulls_with_a_lower_bound():
    """Near a hull the distance is its planes' (exact across faces); far from every hull's
    bounding sphere it is the distance to that sphere, never more than the true one."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * 0.01
    shift = np.array([0.2, 0.0, 0.0])
    sdf = retarget.HullSDF([corners, corners + shift])
    rng = np.random.default_rng(2)
    points = rng.uniform(-0.15, 0.35, size=(2000, 3))
    d, n = sdf(points)

    def box(p, c):
        q = np.abs(p - c) - 0.01
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)

    true = np.minimum(box(points, np.zeros(3)), box(points, shift))
    assert np.all(d <= true + 1e-12)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    face = np.array([[0.015, 0.0, 0.0], [0.0, -0.02, 0.001], [0.2, 0.0, 0.025]])
    np.testing.assert_allclose(sdf(face)[0], [0.005, 0.01, 0.015], atol=1e-12)
    moved = sdf.transformed(np.eye(3), shift)  # x_object = x_F + shift
    np.testing.assert_allclose(moved(face - shift)[0], sdf(face)[0], atol=1e-12)


def test_the_contact_stage_takes_the_configured_fraction_of_each_step():
    """One contact iteration with contact_step=0.5 lands half way along the full step (the
    wrist slides and hinges integrate linearly)."""
    kp, _, _ = natural_mano_grasps(1, seed=0)
    sdf = retarget.as_signed_distance(_box_around(kp[0]))
    fits = {
        (iters, step): RetargetConfig(contact_iterations=iters, contact_step=step)
        .build()
        .fit(kp[0], sdf)
        .qpos
        for iters, step in ((0, 1.0), (1, 1.0), (1, 0.5))
    }
    start, full, half = fits[0, 1.0], fits[1, 1.0], fits[1, 0.5]
    assert np.abs(full - start).max() > 1e-3  # the step moves the hand
    np.testing.assert_allclose(half[6:], 0.5 * (start[6:] + full[6:]), atol=1e-9)


def test_hull_subsets_keep_the_distances_near_their_hulls():
    """HullSDF.near_hulls / subset: for points whose every hull within exact_within_m is
    kept, the subset's distances and normals are the whole union's."""
    rng = np.random.default_rng(0)
    centres = rng.uniform(-0.2, 0.2, size=(12, 3))
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * 0.01
    sdf = retarget.HullSDF([cube * rng.uniform(0.5, 2.0) + c for c in centres])
    points = centres[:3, None, :] + rng.normal(scale=0.02, size=(3, 40, 3))
    points = points.reshape(-1, 3)
    near = sdf.near_hulls(points, 0.05)
    assert 3 <= near.size < len(centres)
    part = sdf.subset(near)
    d, n = sdf(points)
    d_part, n_part = part(points)
    exact = d < sdf.exact_within_m
    assert exact.sum() > 50
    np.testing.assert_array_equal(d_part[exact], d[exact])
    np.testing.assert_array_equal(n_part[exact], n[exact])
    assert np.all(d_part >= d)  # leaving hulls out never brings the surface closer
    with pytest.raises(retarget.RetargetInputError):
        sdf.subset([])


def test_the_wrist_weight_anchors_the_wrist_during_the_contact_stage():
    kp, _, _ = natural_mano_grasps(2, seed=0)
    moved = {}
    for weight in (0.0, 10.0):
        solver = RetargetConfig(contact_wrist_weight=weight).build()
        for k in kp:
            sdf = retarget.as_signed_distance(_box_around(k))
            start = solver.fit(k).qpos[:6]  # the keypoint fit the stage starts from
            moved.setdefault(weight, []).append(np.abs(solver.fit(k, sdf).qpos[:6] - start).max())
    assert max(moved[0.0]) > 5e-3  # the stage moves the wrist to get the hand out of the box
    assert all(a < 0.5 * b for a, b in zip(moved[10.0], moved[0.0], strict=True))


def test_the_contact_stage_stops_once_the_contacts_are_met():
    """A tolerance every fit already meets stops the stage before its first step; the
    default one stops it once the contact links are within 1 mm of the surface."""
    kp, _, _ = natural_mano_grasps(12, seed=0)
    cfg = RetargetConfig()
    stopped = 0
    for k in kp[:6]:
        sdf = retarget.as_signed_distance(_box_around(k))
        measured = RetargetConfig(contact_iterations=0).build().fit(k, sdf)
        met = RetargetConfig(contact_tolerance_m=1.0).build().fit(k, sdf)
        np.testing.assert_array_equal(met.qpos, measured.qpos)
        assert met.iterations == measured.iterations
        fit = cfg.build().fit(k, sdf)
        if fit.iterations < measured.iterations + cfg.contact_iterations:  # stopped early
            stopped += 1
            error = np.abs(fit.contact_gaps[fit.contacts] - cfg.contact_target_m)
            assert error.max() <= cfg.contact_tolerance_m
            assert fit.penetration <= cfg.contact_allowance_m + cfg.contact_tolerance_m
    assert stopped >= 1


def test_the_stage_on_near_hulls_fits_as_on_the_whole_object(monkeypatch):
    """The stage works on the hulls near the hand; its fits and gaps are those on every
    hull, for an object around the hand and for one far from it."""
    kp, _, _ = natural_mano_grasps(2, seed=0)
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * 0.02
    for k in kp:
        box = _box_around(k)
        far = [cube + k[0] + [1.3, 0.0, 0.0], cube + k[0] + [1.0, 0.0, 0.0]]  # nearer second
        extra = [cube * 0.5 + k[0] + [0.0, 0.0, 0.4]]  # a hull no probe comes near
        for hulls in ([box, *extra], far):
            sdf = retarget.as_signed_distance(hulls)
            near = retarget.retargeter().fit(k, sdf)
            with monkeypatch.context() as m:
                m.setattr(retarget.Retargeter, "_near_hulls", lambda self, *args: None)
                whole = retarget.retargeter().fit(k, sdf)
            np.testing.assert_array_equal(near.qpos, whole.qpos)
            np.testing.assert_array_equal(near.contact_gaps, whole.contact_gaps)
            assert near.penetration == whole.penetration
