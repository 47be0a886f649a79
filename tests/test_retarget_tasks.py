"""The retargeter's building blocks: tasks, coupling limit, hull distances, keypoint map."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest
from semgrasp_env.retarget.coupling import coupling_from_model
from semgrasp_env.retarget.coupling_limit import CouplingLimit
from semgrasp_env.retarget.errors import RetargetConfigError, RetargetInputError
from semgrasp_env.retarget.geometry import HullSDF, transformed
from semgrasp_env.retarget.joint_range_limit import JointRangeLimit
from semgrasp_env.retarget.keypoint_map import KEYPOINT_CLASSES, keypoint_weights
from semgrasp_env.retarget.qp import solve_step
from semgrasp_env.retarget.samples import natural_mano_grasps
from semgrasp_env.retarget.tasks import (
    CouplingTask,
    JointLimitTask,
    KeypointTask,
    PenetrationTask,
    PostureTask,
)

from semgrasp_env import retarget, shadow
from semgrasp_env.shadow.constants import KEYPOINT_SITES, TIP_SITES


@pytest.fixture(scope="module")
def model():
    return shadow.hand_model()


def _config(model, seed=0):
    rng = np.random.default_rng(seed)
    q = np.zeros(model.nq)
    lim = model.jnt_limited.astype(bool)
    lo, hi = model.jnt_range[lim].T
    q[model.jnt_qposadr[lim]] = rng.uniform(lo, hi)
    q[:6] = rng.uniform(-0.5, 0.5, 6)
    return mink.Configuration(model, q)


def test_keypoint_task_error_and_jacobian_match_finite_differences(model):
    cfg = _config(model)
    task = KeypointTask(model, KEYPOINT_SITES, np.linspace(0.5, 1.5, 21))
    targets = np.random.default_rng(1).normal(scale=0.05, size=(21, 3))
    task.set_targets(targets)
    e0 = task.compute_error(cfg)
    np.testing.assert_allclose(e0.reshape(21, 3), task.site_positions(cfg) - targets)
    jac = task.compute_jacobian(cfg).copy()
    q0, eps = cfg.q, 1e-7
    for dof in (0, 4, 9, 27):
        q = q0.copy()
        q[dof] += eps
        cfg.update(q)
        np.testing.assert_allclose((task.compute_error(cfg) - e0) / eps, jac[:, dof], atol=1e-5)
    cfg.update(q0)
    with pytest.raises(RetargetInputError, match=r"\(21, 3\)"):
        task.set_targets(np.zeros((20, 3)))
    with pytest.raises(RetargetConfigError, match="no site"):
        KeypointTask(model, ["nope"], 1.0)


def test_keypoint_task_steps_like_position_frame_tasks(model):
    """One mink step with the KeypointTask equals one with 21 position-only FrameTasks whose
    target orientation is the site's own (so their SE(3) error is the pure position error)."""
    cfg = _config(model, seed=2)
    targets = np.array([cfg.data.site(s).xpos for s in KEYPOINT_SITES])
    targets += np.random.default_rng(3).normal(scale=0.005, size=targets.shape)
    task = KeypointTask(model, KEYPOINT_SITES, 1.0)
    task.set_targets(targets)
    frames = []
    for s, t in zip(KEYPOINT_SITES, targets, strict=True):
        f = mink.FrameTask(s, "site", position_cost=1.0, orientation_cost=0.0)
        rot = mink.SO3.from_matrix(cfg.data.site(s).xmat.reshape(3, 3))
        f.set_target(mink.SE3.from_rotation_and_translation(rot, t))
        frames.append(f)
    post = mink.PostureTask(model, cost=1e-3)
    post.set_target(cfg.q)
    v1 = mink.solve_ik(cfg, [task, post], 1.0, "daqp", damping=1e-9, limits=[])
    v2 = mink.solve_ik(cfg, [*frames, post], 1.0, "daqp", damping=1e-9, limits=[])
    np.testing.assert_allclose(v1, v2, atol=1e-8)


def test_joint_limit_task_is_zero_inside_and_grows_past_the_margin(model):
    cfg = _config(model)
    task = JointLimitTask(model, weight=1.0, margin=0.1)
    q = cfg.q
    q[task.qpos_adr] = 0.5 * (task.lower + task.upper)
    cfg.update(q)
    assert np.all(task.compute_error(cfg) == 0) and np.all(task.compute_jacobian(cfg) == 0)
    q[task.qpos_adr[0]] = task.upper[0] + 0.05  # into the margin
    q[task.qpos_adr[1]] = task.lower[1] - 0.3  # past the range
    cfg.update(q)
    err, jac = task.compute_error(cfg), task.compute_jacobian(cfg)
    np.testing.assert_allclose(err[:2], [0.05, -0.3])
    assert jac[0, task.dof_adr[0]] == 1 and jac[1, task.dof_adr[1]] == 1
    assert np.count_nonzero(jac) == 2
    with pytest.raises(RetargetConfigError, match="margin"):
        JointLimitTask(model, weight=1.0, margin=0.3)  # THJ2 spans only 0.42 rad


def test_coupling_task_and_limit(model):
    coupling = coupling_from_model(model)
    assert coupling.qpos_matrix.shape == (4, 28)
    assert np.count_nonzero(coupling.qpos_matrix) == 8
    cfg = _config(model, seed=4)
    q = cfg.q
    j0, j1 = model.joint("robot0:RFJ0").qposadr[0], model.joint("robot0:RFJ1").qposadr[0]
    q[j1], q[j0] = 0.8, 0.0  # far off the coupling: L = -0.00644 m
    cfg.update(q)
    task = CouplingTask(coupling, weight=1.0)
    assert task.compute_error(cfg)[2] == pytest.approx(-0.00805 * 0.8)
    # The hard limit brings it into range in one step (linear, exact), whatever pulls.
    limit = CouplingLimit(coupling)
    pull = mink.PostureTask(model, cost=1.0)
    pull.set_target(q)
    v = mink.solve_ik(
        cfg, [pull], 1.0, "daqp", damping=1e-9, limits=[mink.ConfigurationLimit(model), limit]
    )
    cfg.integrate_inplace(v, 1.0)
    assert np.all(coupling.violation(cfg.q) <= 1e-9)
    assert coupling.violation(q)[2] > 0.005


def test_cheap_residuals_equal_minks_generic_ones(model):
    """The tasks that form their weighted residual directly (the fit's per-iteration cost)
    give exactly what mink's generic path (error, Jacobian, weighting) gives."""
    generic = mink.Task.compute_qp_residual
    coupling = coupling_from_model(model)
    limit_task = JointLimitTask(model, weight=3.0, margin=0.1)
    cost = np.linspace(0.0, 2.0, model.nv)
    ours, theirs = PostureTask(model, cost=cost), mink.PostureTask(model, cost=cost)
    for seed in range(3):
        cfg = _config(model, seed)
        target = _config(model, seed + 10).q
        ours.set_target(target)
        theirs.set_target(target)
        pairs = [
            (ours.compute_qp_residual(cfg), theirs.compute_qp_residual(cfg)),
            (limit_task.compute_qp_residual(cfg), generic(limit_task, cfg)),
        ]
        for task in (CouplingTask(coupling, 2.0), CouplingTask(coupling, 2.0)):
            task.lm_damping = 0.5 * seed  # the LM term too
            pairs.append((task.compute_qp_residual(cfg), generic(task, cfg)))
        for (w1, e1, mu1), (w2, e2, mu2) in pairs:
            assert np.array_equal(w1, w2) and np.array_equal(e1, e2) and mu1 == mu2
    assert np.count_nonzero(limit_task.compute_qp_residual(cfg)[0]) > 0  # some joints near
    ours.set_cost(2 * cost)  # a new cost reaches the kept weighted Jacobian
    theirs.set_cost(2 * cost)
    assert np.array_equal(ours.compute_qp_residual(cfg)[0], theirs.compute_qp_residual(cfg)[0])
    ball = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint type="ball"/><geom size=".1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(RetargetConfigError, match="hinge and slide"):
        PostureTask(ball, cost=1.0)


def test_penetration_residual_is_minks_without_its_zero_rows(model):
    """The penetration loss hands the QP only its penetrating probes' rows: exactly the
    non-zero rows of mink's generic residual, so the same QP."""
    task = PenetrationTask(model, weight=2.0, clearance=0.001)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    task.set_weights(np.linspace(1.0, 3.0, task.k))
    for seed in range(3):
        cfg = _config(model, seed)
        centre = task.probe_positions(cfg)[task.k // 2]  # a box around part of the hand
        task.set_sdf(HullSDF([corners * 0.03 + centre]))
        w, e, mu = task.compute_qp_residual(cfg)
        w_all, e_all, mu_all = mink.Task.compute_qp_residual(task, cfg)
        deep = np.flatnonzero(e_all)
        assert 0 < deep.size < task.k  # some probes inside the box, most not
        assert np.array_equal(w, w_all[deep]) and np.array_equal(e, e_all[deep])
        assert not w_all[np.setdiff1d(np.arange(task.k), deep)].any() and mu == mu_all
    task.set_sdf(None)
    assert task.compute_qp_residual(cfg)[0].shape == (0, model.nv)


def test_joint_range_limit_equals_minks_configuration_limit(model):
    ours, theirs = JointRangeLimit(model), mink.ConfigurationLimit(model)
    for seed in range(3):
        cfg = _config(model, seed)
        a, b = ours.compute_qp_inequalities(cfg, 1.0), theirs.compute_qp_inequalities(cfg, 1.0)
        assert np.array_equal(a.G, b.G) and np.array_equal(a.h, b.h)
    ball = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint type="ball" range="0 1"/><geom size=".1"/></body>'
        "</worldbody></mujoco>"
    )
    with pytest.raises(RetargetConfigError, match="ball or free"):
        JointRangeLimit(ball)
    with pytest.raises(RetargetConfigError, match="gain"):
        JointRangeLimit(model, gain=0.0)


def test_solve_step_equals_mink_solve_ik(model, monkeypatch):
    """One iteration of the fit, the contact stage's tasks included, takes exactly the
    step mink.solve_ik takes; other qpsolvers backends get the same QP."""
    solver = retarget.RetargetConfig().build()
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    solver.penetration_task.set_sdf(HullSDF([corners * 0.03]))
    solver.contact_task.set_active(np.arange(solver.contact_task.k) % 3 == 0)
    tasks = [*solver.tasks, solver.penetration_task, solver.contact_task]
    solver.keypoint_task.lm_damping = 1e-3  # a task's LM term (mu) in the QP too
    for seed in range(3):
        cfg = _config(model, seed)
        solver.set_targets(_config(model, seed + 5).data.site_xpos[solver.keypoint_task.site_ids])
        cfg.update(np.clip(cfg.q, *model.jnt_range.T))
        step = solve_step(cfg, tasks, solver.limits, 1e-6)
        want = mink.solve_ik(cfg, tasks, 1.0, "daqp", damping=1e-6, limits=solver.limits)
        assert np.array_equal(step, want)
        minks_limits = [mink.ConfigurationLimit(model), *solver.limits[1:]]
        want = mink.solve_ik(cfg, tasks, 1.0, "daqp", damping=1e-6, limits=minks_limits)
        assert np.array_equal(step, want)
    assert np.abs(solver.penetration_task.compute_error(cfg)).max() > 0  # the hand is in it
    import qpsolvers

    direct = qpsolvers.solve_qp
    monkeypatch.setattr(qpsolvers, "solve_qp", lambda *args, solver: direct(*args, solver="daqp"))
    other = solve_step(cfg, tasks, solver.limits, 1e-6, solver="another backend")
    np.testing.assert_allclose(other, step, atol=1e-12)

    class Contradiction(mink.Limit):  # dq_0 <= -1 and dq_0 >= 1
        def compute_qp_inequalities(self, configuration, dt):
            g = np.zeros((2, model.nv))
            g[:, 0] = [1.0, -1.0]
            return mink.Constraint(G=g, h=np.array([-1.0, -1.0]))

    with pytest.raises(mink.NoSolutionFound):
        solve_step(cfg, tasks, [*solver.limits, Contradiction()], 1e-6)


def test_hull_sdf_of_a_box():
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    sdf = HullSDF([corners * [0.1, 0.2, 0.3]])
    pts = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.0, -0.35]])
    d, n = sdf(pts)
    np.testing.assert_allclose(d, [-0.1, -0.05, 0.2, 0.05], atol=1e-12)
    np.testing.assert_allclose(n[2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(n[3], [0, 0, -1], atol=1e-12)
    # Union of two boxes is the minimum; frames transform consistently.
    two = HullSDF([corners * 0.1, corners * 0.1 + [1.0, 0, 0]])
    assert two(np.array([[1.0, 0, 0]]))[0][0] == pytest.approx(-0.1)
    rot = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    t = np.array([0.5, 0.0, 0.0])
    local = np.array([[0.1, 0.2, 0.05]])
    for s in (sdf, lambda p: sdf(p)):
        dl, nl = transformed(s, rot, t)(local)
        dw, nw = sdf(local @ rot.T + t)
        np.testing.assert_allclose(dl, dw, atol=1e-12)
        np.testing.assert_allclose(nl @ rot.T, nw, atol=1e-12)
    with pytest.raises(RetargetInputError, match="flat or degenerate"):
        HullSDF([np.c_[corners[:, :2], np.zeros(8)]])
    with pytest.raises(RetargetInputError, match="geometry must be"):
        retarget.as_signed_distance(42)


def _reference_distances(hulls: HullSDF, points):
    """HullSDF's contract in plain numpy, hull by hull: near hulls (bounding sphere within
    exact_within_m) give their facets' maximum, the rest their sphere distance."""
    d_out, n_out = [], []
    for x in points:
        best = (np.inf, None)
        for (cx, cy, cz, r), eq in zip(hulls.spheres, hulls.equations, strict=True):
            offset = x - [cx, cy, cz]
            bound = np.linalg.norm(offset) - r
            if bound >= hulls.exact_within_m:
                cand = (bound, offset / np.linalg.norm(offset))
            else:
                vals = eq[:, :3] @ x + eq[:, 3]
                cand = (vals.max(), eq[np.argmax(vals), :3])
            if cand[0] < best[0]:
                best = cand
        d_out.append(best[0])
        n_out.append(best[1])
    return np.array(d_out), np.array(n_out)


def test_hull_distances_match_a_plain_reference():
    """The compiled kernel (retarget.kernels) against the contract written out in
    numpy: random convex pieces, points inside, near and far (beyond exact_within_m)."""
    rng = np.random.default_rng(3)
    pieces = [rng.normal(scale=0.02, size=(12, 3)) + rng.uniform(-0.1, 0.1, 3) for _ in range(9)]
    sdf = HullSDF(pieces)
    inside = np.concatenate(
        [v.mean(axis=0) + rng.normal(scale=0.005, size=(10, 3)) for v in pieces]
    )
    points = np.concatenate(
        [inside, rng.uniform(-0.15, 0.15, size=(300, 3)), rng.uniform(-0.6, 0.6, size=(50, 3))]
    )
    d, n = sdf(points)
    d_ref, n_ref = _reference_distances(sdf, points)
    assert (d < 0).sum() > 10 and (d > sdf.exact_within_m).sum() > 10  # all three cases
    np.testing.assert_allclose(d, d_ref, atol=1e-12)
    np.testing.assert_allclose(n, n_ref, atol=1e-12)
    # near_hulls: the hulls whose sphere comes within the distance of some point.
    gaps = np.linalg.norm(points[:, None] - sdf.spheres[None, :, :3], axis=2) - sdf.spheres[:, 3]
    for within in (0.0, 0.01, 0.05):
        np.testing.assert_array_equal(
            sdf.near_hulls(points[:20], within), np.flatnonzero((gaps[:20] < within).any(0))
        )
    # The same hulls seen from another frame, and a subset, keep the distances.
    rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    t = rng.normal(scale=0.1, size=3)
    d_f, n_f = sdf.transformed(rot, t)((points - t) @ rot)
    np.testing.assert_allclose(d_f, d, atol=1e-12)
    np.testing.assert_allclose(n_f @ rot.T, n, atol=1e-12)
    with pytest.raises(RetargetInputError, match="bounding sphere"):
        HullSDF(equations=sdf.equations, spheres=sdf.spheres[:-1])


def test_the_kernels_work_where_numba_cannot_cache():
    """Where numba finds no writable cache location (a read-only install run without a
    home), the kernels compile in the process instead of failing at import."""
    import subprocess
    import sys

    code = (
        "from numba.core.caching import CacheImpl\n"
        "CacheImpl._locator_classes = []  # numba finds no writable cache location\n"
        "import numpy as np\n"
        "from semgrasp_env.retarget import HullSDF\n"
        "box = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])\n"
        "print(HullSDF([0.1 * box])(np.zeros((1, 3)))[0][0])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert float(out.stdout) == pytest.approx(-0.1)


def test_probe_centres_and_jacobians_match_mujoco(model):
    """The compiled probe centres and ``n^T J_p`` rows (retarget.kernels) against the
    geoms' frames and ``mj_jac`` at each probe, over random hand poses."""
    task = PenetrationTask(model, weight=1.0)
    rng = np.random.default_rng(5)
    jacp = np.zeros((3, model.nv))
    for seed in range(4):
        cfg = _config(model, seed)
        d = cfg.data
        rot = d.geom_xmat[task.geom_ids].reshape(-1, 3, 3)
        centres = d.geom_xpos[task.geom_ids] + np.einsum("pij,pj->pi", rot, task.local_points)
        pos = task.probe_positions(cfg)
        np.testing.assert_allclose(pos, centres, atol=1e-15)
        normal = rng.normal(size=pos.shape)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        probes = rng.choice(task.k, size=40, replace=False)
        rows = task.probe_jacobians(cfg, probes, pos, normal)
        for row, i in zip(rows, probes, strict=True):
            mujoco.mj_jac(model, d, jacp, None, pos[i], int(task.probe_bodies[i]))
            np.testing.assert_allclose(row, normal[i] @ jacp, atol=1e-12)
        assert np.abs(rows[:, 6:]).max() > 1e-3  # the fingers' joints move their probes


def test_penetration_probes_cover_the_hand(model):
    task = PenetrationTask(model, weight=1.0)
    assert task.k >= 40  # 3 per capsule (16) plus the palm and metacarpal boxes
    assert np.all(task.radii >= 0.007)
    cfg = _config(model)
    assert np.all(task.compute_error(cfg) == 0)  # no object: inert


def test_keypoint_map_and_tip_offsets():
    cfg = retarget.RetargetConfig()
    assert [p.site for p in retarget.KEYPOINT_MAP] == list(KEYPOINT_SITES)
    assert [retarget.KEYPOINT_MAP[i].site for i in (4, 8, 12, 16, 20)] == list(TIP_SITES)
    w = keypoint_weights(cfg)
    assert w[4] == cfg.tip_weight and w[0] == cfg.wrist_weight
    assert KEYPOINT_CLASSES.count("tip") == 5
    rng = np.random.default_rng(0)
    kp = rng.normal(scale=0.05, size=(7, 21, 3))
    t = retarget.targets_from_keypoints(kp, cfg)
    # Tips move back along the distal bone by the inset; nothing else moves.
    moved = np.linalg.norm(t - kp, axis=-1)
    np.testing.assert_allclose(moved[:, [4, 8, 12, 16, 20]], np.tile(cfg.tip_inset_m, (7, 1)))
    assert np.all(np.delete(moved, [4, 8, 12, 16, 20], axis=1) == 0)
    np.testing.assert_allclose(retarget.keypoints_from_targets(t, cfg), kp, atol=1e-12)


def test_wrist_init_puts_the_palm_frames_together(model):
    solver = retarget.retargeter()
    kp, _, _ = natural_mano_grasps(2, seed=9)
    r_w, p_w = solver.initial_wrist(kp[1])
    q = solver.neutral.copy()
    q[:6] = shadow.wrist_qpos(r_w, p_w)
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    r_palm, o_palm = shadow.palm_frame(kp[1])
    np.testing.assert_allclose(data.site("palm_frame").xmat.reshape(3, 3), r_palm, atol=1e-9)
    np.testing.assert_allclose(data.site("palm_frame").xpos, o_palm, atol=1e-12)
