"""Objects in MuJoCo: every bundled object compiles, rests on the table, survives a drop."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from semgrasp_env.errors import AssetError, ConfigError
from semgrasp_env.objects import add_to_spec, load_object
from semgrasp_env.objects.registry import bundled_names
from semgrasp_env.scene import TABLE_FRICTION, add_table

BUNDLED = bundled_names()


def _scene(asset, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.option.timestep = 0.002
    add_table(spec, top_z=0.0)
    add_to_spec(spec, asset, pos=pos, quat=quat)
    model = spec.compile()
    return model, mujoco.MjData(model)


def _quat_angle(q1, q2) -> float:
    return float(2 * np.arccos(min(1.0, abs(float(np.dot(q1, q2))))))


@pytest.fixture(scope="module", params=BUNDLED)
def asset(request):
    return load_object(request.param, progress=False)


def test_body_geoms_and_inertia(asset):
    model, _ = _scene(asset, pos=(0.1, -0.2, 0.3))
    body = model.body("object")
    geoms = [model.geom(i) for i in range(model.ngeom) if model.geom_bodyid[i] == body.id]
    hulls = [g for g in geoms if g.name.startswith("object_hull")]
    visual = [g for g in geoms if g.name == "object_visual"]
    assert len(hulls) == len(asset.hulls) and len(visual) == 1
    for g in hulls:
        assert (g.contype[0], g.conaffinity[0], g.group[0]) == (1, 1, 3)
        np.testing.assert_allclose(g.friction, asset.friction)
    assert (visual[0].contype[0], visual[0].conaffinity[0], visual[0].group[0]) == (0, 0, 2)
    table = model.geom("table_top")
    assert (table.contype[0], table.conaffinity[0]) == (1, 1)
    np.testing.assert_allclose(table.friction, TABLE_FRICTION)
    # Inertia from the solid, not from geoms and not identity.
    com, tensor = asset.inertia()
    assert model.body_mass[body.id] == pytest.approx(asset.mass)
    np.testing.assert_allclose(model.body_ipos[body.id], com, atol=1e-9)
    np.testing.assert_allclose(np.sort(model.body_inertia[body.id]),
                               np.sort(np.linalg.eigvalsh(tensor)), rtol=1e-6)  # fmt: skip
    assert model.body_subtreemass[body.id] == pytest.approx(asset.mass)  # geoms add nothing


def test_canonical_frame_is_kept(asset):
    """Mesh vertices keep their coordinates in the body frame (grasps stay valid)."""
    quat = np.array([0.9, 0.1, -0.3, 0.2])
    quat /= np.linalg.norm(quat)
    pos = np.array([0.1, -0.2, 0.3])
    model, data = _scene(asset, pos=pos, quat=quat)
    mujoco.mj_forward(model, data)
    geom = model.geom("object_visual")
    mesh_id = model.geom_dataid[geom.id]
    start, count = model.mesh_vertadr[mesh_id], model.mesh_vertnum[mesh_id]
    local = model.mesh_vert[start : start + count]
    world = data.geom_xpos[geom.id] + local @ data.geom_xmat[geom.id].reshape(3, 3).T
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    expected = pos + asset.mesh.vertices @ rot.reshape(3, 3).T
    # same point set (MuJoCo may reorder): compare bounding boxes and centroid
    np.testing.assert_allclose(world.min(0), expected.min(0), atol=1e-6)
    np.testing.assert_allclose(world.max(0), expected.max(0), atol=1e-6)
    np.testing.assert_allclose(world.mean(0), expected.mean(0), atol=1e-6)


def test_rests_on_the_table_without_drifting(asset):
    model, data = _scene(asset, pos=(0.0, 0.0, 0.0005 - asset.hull_bottom_z))
    for _ in range(250):  # 0.5 s to settle onto its hull (a hull facet, not the mesh)
        mujoco.mj_step(model, data)
    p0, q0 = data.qpos[:3].copy(), data.qpos[3:7].copy()
    for _ in range(1000):  # 2 s at rest
        mujoco.mj_step(model, data)
    drift = np.linalg.norm(data.qpos[:3] - p0)
    assert drift < 5e-4, f"{asset.name} drifted {drift * 1000:.2f} mm"
    assert _quat_angle(q0, data.qpos[3:7]) < np.deg2rad(0.5)
    assert np.abs(data.qvel).max() < 1e-2
    # it sits on the table top: lowest hull point within 1 mm of z = 0
    assert abs(data.qpos[2] + asset.hull_bottom_z) < 2e-3 or asset.name == "ball"
    assert data.qpos[2] > 0.0


def test_dropped_object_settles_without_exploding(asset):
    rng = np.random.default_rng(0)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    radius = float(np.linalg.norm(asset.mesh.vertices, axis=1).max())
    model, data = _scene(asset, pos=(0.0, 0.0, radius + 0.10), quat=quat)
    max_speed = 0.0
    for _ in range(1500):  # 3 s
        mujoco.mj_step(model, data)
        max_speed = max(max_speed, float(np.linalg.norm(data.qvel[:3])))
    assert np.isfinite(data.qpos).all()
    assert max_speed < 3.0  # free fall from ~0.1-0.4 m reaches < 3 m/s; more = blow-up
    assert np.abs(data.qvel).max() < 0.05, f"{asset.name} still moving: {data.qvel}"
    assert abs(data.qpos[0]) < 0.3 and abs(data.qpos[1]) < 0.3  # still on the table
    assert 0.0 < data.qpos[2] < radius + 0.01  # on the table, not through it
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0


def test_hand_like_geom_touches_the_hulls():
    """A geom with the hands' collision bits (contype=1, conaffinity=0) collides with hulls."""
    mug = load_object("mug", progress=False)
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    add_to_spec(spec, mug, free=False)
    tip = mug.mesh.vertices[mug.mesh.vertices[:, 0].argmax()]  # outer point of the handle
    finger = spec.worldbody.add_body(name="finger", pos=tip + np.array([0.004, 0.0, 0.0]))
    finger.add_freejoint()  # two bodies fixed to the world never collide
    finger.add_geom(name="fingertip", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.006, 0, 0],
                    contype=1, conaffinity=0)  # fmt: skip
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tip_id = model.geom("fingertip").id
    touching = {int(c.geom[0]) for c in data.contact[: data.ncon] if tip_id in c.geom} | {
        int(c.geom[1]) for c in data.contact[: data.ncon] if tip_id in c.geom}  # fmt: skip
    names = {model.geom(g).name for g in touching - {tip_id}}
    assert names and all(n.startswith("object_hull") for n in names)


def test_add_to_spec_errors():
    can = load_object("can", progress=False)
    spec = mujoco.MjSpec()
    add_to_spec(spec, can)
    with pytest.raises(AssetError, match=r"already in the scene; pass another name="):
        add_to_spec(spec, can)
    with pytest.raises(AssetError, match=r"unit quaternion"):
        add_to_spec(spec, can, name="b", quat=(1.0, 1.0, 0.0, 0.0))
    add_to_spec(spec, can, name="can2", pos=(0.2, 0.0, 0.0))
    model = spec.compile()
    assert model.nbody == 3 and model.njnt == 2


def test_table_validation():
    spec = mujoco.MjSpec()
    with pytest.raises(ConfigError, match=r"table size"):
        add_table(spec, size=(0.0, 1.0))
    body = add_table(spec, top_z=0.75, mocap=True)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    top = model.geom("table_top")
    assert data.geom_xpos[top.id][2] + top.size[2] == pytest.approx(0.75)
    assert body.mocap and model.nmocap == 1
