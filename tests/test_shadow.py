"""The Shadow hand on its floating wrist: model layout, sites, attachment, wrist frames."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from semgrasp_env import shadow
from semgrasp_env.errors import AssetError
from semgrasp_env.shadow import constants as C
from semgrasp_env.shadow.frames import (
    euler_xyz_to_matrix,
    matrix_to_euler_xyz,
    palm_frame,
    qpos_in_world,
    wrist_pose,
    wrist_qpos,
)


@pytest.fixture(scope="module")
def model():
    return shadow.hand_model()


def _names(m, obj, n):
    return tuple(mujoco.mj_id2name(m, obj, i) for i in range(n))


def test_layout_matches_the_constants(model):
    assert (model.nq, model.nv, model.nu) == (C.NQ, C.NV, C.NU) == (28, 28, 24)
    assert _names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt) == C.JOINT_NAMES
    assert _names(model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu) == C.ACTUATOR_NAMES
    # qpos addresses follow the joint order: one coordinate each.
    assert list(model.jnt_qposadr) == list(range(28))
    for name in (*C.TIP_SITES, *C.KEYPOINT_SITES, C.PALM_FRAME_SITE):
        assert model.site(name).id >= 0
    for name in C.COUPLING_TENDONS:
        assert model.tendon(name).id >= 0
    # The forearm and the Shadow's own wrist joints are gone; nothing refers to them.
    for gone in ("robot0:WRJ1", "robot0:WRJ0"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, gone) == -1
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot0:forearm") == -1
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "robot0:C_forearm") == -1
    assert model.body(C.WRIST_BODY).mass[0] == pytest.approx(0.1)


def test_collision_convention(model):
    """Hand geoms: contype 1, conaffinity 0 (collision shapes) or 0/0 (visuals)."""
    colliding = [g for g in range(model.ngeom) if model.geom_contype[g]]
    assert len(colliding) == 19
    assert all(model.geom_conaffinity[g] == 0 for g in range(model.ngeom))
    assert all(model.geom(g).name.startswith("robot0:C_") for g in colliding)
    assert model.npair == 19  # the model's explicit thumb/finger pairs are kept


def test_finger_actuators_keep_the_models_gains_and_ranges(model):
    i = model.actuator("robot0:A_FFJ1").id
    assert model.actuator_gainprm[i, 0] == 1.0
    assert model.actuator_biasprm[i, 1] == -1.0
    np.testing.assert_allclose(model.actuator_ctrlrange[i], [0.0, 1.571])
    np.testing.assert_allclose(model.actuator_forcerange[i], [-0.7245, 0.7245])
    assert model.actuator_trnid[i, 0] == model.joint("robot0:FFJ1").id
    for j, name in enumerate(C.WRIST_ACTUATOR_NAMES):
        assert model.actuator_trnid[j, 0] == model.joint(C.WRIST_JOINT_NAMES[j]).id
        assert model.actuator_gainprm[j, 0] > 0 and model.actuator_biasprm[j, 2] < 0, name


def test_hand_holds_still_under_gravity_and_the_coupling_is_the_models(model):
    data = mujoco.MjData(model)
    assert np.all(model.body_gravcomp[1:] == 1.0)
    for _ in range(250):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.qpos[:6], 0.0, atol=1e-4)
    t = model.tendon("robot0:T_MFJ1c").id
    adr = model.tendon_adr[t]
    coefs = dict(zip(model.wrap_objid[adr : adr + 2], model.wrap_prm[adr : adr + 2], strict=True))
    assert coefs == {
        model.joint("robot0:MFJ0").id: 0.00705,
        model.joint("robot0:MFJ1").id: -0.00805,
    }
    np.testing.assert_allclose(model.tendon_range[t], C.COUPLING_RANGE_M)


def test_wrist_frame_is_the_palm_frame_and_qpos_encodes_its_pose(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    q = np.zeros(model.nq)
    q[:3] = rng.uniform(-0.3, 0.3, 3)
    q[3:6] = rng.uniform(-1.2, 1.2, 3)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    rot, pos = wrist_pose(q)
    np.testing.assert_allclose(data.body(C.WRIST_BODY).xpos, pos, atol=1e-12)
    np.testing.assert_allclose(data.body(C.WRIST_BODY).xmat.reshape(3, 3), rot, atol=1e-12)
    np.testing.assert_allclose(data.body(C.PALM_BODY).xpos, pos, atol=1e-12)
    np.testing.assert_allclose(data.site("kp_wrist").xpos, pos, atol=1e-12)
    # At qpos = 0 the fingers point up (+z), index on +x, palm facing -y.
    data.qpos[:] = 0
    mujoco.mj_kinematics(model, data)
    mid = data.site("kp_middle1").xpos
    assert mid[2] > 0.09 and abs(mid[1]) < 1e-9
    assert data.site("kp_index1").xpos[0] > data.site("kp_ring1").xpos[0]
    assert data.site("kp_thumb1").xpos[1] < 0  # the thumb sits on the palm side


def test_palm_frame_site_matches_palm_frame_of_the_keypoint_sites(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    data.qpos[:] = rng.uniform(-0.4, 0.4, model.nq)
    mujoco.mj_kinematics(model, data)
    kp = np.array([data.site(s).xpos for s in C.KEYPOINT_SITES])
    rot, origin = palm_frame(kp)
    np.testing.assert_allclose(data.site(C.PALM_FRAME_SITE).xmat.reshape(3, 3), rot, atol=1e-9)
    np.testing.assert_allclose(data.site(C.PALM_FRAME_SITE).xpos, origin, atol=1e-12)


def test_tip_pad_sites_sit_inside_the_distal_capsules(model):
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for finger, site in zip(C.FINGERS, C.TIP_SITES, strict=True):
        body = model.site(site).bodyid[0]
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
        caps = [g for g in geoms if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE]
        assert len(caps) == 1
        radius = model.geom_size[caps[0], 0]
        assert radius == pytest.approx(C.FINGERTIP_RADIUS_M[finger])
        local = model.site_pos[model.site(site).id] - model.geom_pos[caps[0]]
        assert abs(local[2]) <= model.geom_size[caps[0], 1] + radius
        # The capsule's far end (axis along the body's z, unrotated) is PAD_TO_TIP_M out.
        np.testing.assert_allclose(model.geom_quat[caps[0]], [1, 0, 0, 0])
        end = model.geom_size[caps[0], 1] + radius - local[2]
        assert end == pytest.approx(C.PAD_TO_TIP_M[C.FINGERS.index(finger)], abs=1e-6)


def test_euler_helpers_match_scipy_and_invert():
    e = Rotation.random(200, random_state=3).as_euler("XYZ")
    np.testing.assert_allclose(
        euler_xyz_to_matrix(e), Rotation.from_euler("XYZ", e).as_matrix(), atol=1e-12
    )
    np.testing.assert_allclose(matrix_to_euler_xyz(euler_xyz_to_matrix(e)), e, atol=1e-9)
    locked = euler_xyz_to_matrix([0.4, np.pi / 2, -0.3])
    np.testing.assert_allclose(euler_xyz_to_matrix(matrix_to_euler_xyz(locked)), locked, atol=1e-9)
    r, p = wrist_pose(np.r_[0.1, 0.2, 0.3, e[0], np.zeros(22)])
    np.testing.assert_allclose(wrist_qpos(r, p), np.r_[0.1, 0.2, 0.3, e[0]], atol=1e-9)
    with pytest.raises(ValueError, match=r"\(\.\.\., 28\)"):
        wrist_pose(np.zeros(27))


def test_qpos_in_world_places_the_grasp_around_a_moved_object(model):
    """A hand pose in the object frame, mapped with qpos_in_world, keeps every site where
    the object's motion takes it."""
    rng = np.random.default_rng(2)
    q_obj = np.zeros(model.nq)
    q_obj[:3] = [0.05, -0.02, 0.1]
    q_obj[3:6] = [0.3, -0.7, 1.1]
    q_obj[6:] = rng.uniform(0.0, 0.3, 22)
    obj_pos = np.array([0.4, -0.1, 0.75])
    obj_quat = Rotation.from_rotvec([0.2, 1.0, -0.5]).as_quat()[[3, 0, 1, 2]]
    q_world = qpos_in_world(q_obj, obj_pos, obj_quat)
    np.testing.assert_array_equal(q_world[6:], q_obj[6:])
    data = mujoco.MjData(model)
    ids = [model.site(s).id for s in C.KEYPOINT_SITES]
    data.qpos[:] = q_obj
    mujoco.mj_kinematics(model, data)
    in_obj = data.site_xpos[ids].copy()
    data.qpos[:] = q_world
    mujoco.mj_kinematics(model, data)
    r_wo = Rotation.from_quat(obj_quat[[1, 2, 3, 0]]).as_matrix()
    np.testing.assert_allclose(data.site_xpos[ids], in_obj @ r_wo.T + obj_pos, atol=1e-9)
    # Batched and validated.
    assert qpos_in_world(np.stack([q_obj] * 3), obj_pos, obj_quat).shape == (3, 28)
    with pytest.raises(ValueError, match="zero norm"):
        qpos_in_world(q_obj, obj_pos, np.zeros(4))


def test_spec_attaches_into_a_scene_with_prefix_and_frame(model):
    scene = mujoco.MjSpec()
    scene.compiler.degree = False
    frame = scene.worldbody.add_frame(pos=[0.0, 0.0, 0.3])
    scene.attach(shadow.hand_spec(), prefix="shadow/", frame=frame)
    scene.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.05, 0.05])
    m = scene.compile()
    assert m.nq == 28 and m.nu == 24
    assert m.joint("shadow/wrist_tx").id == 0
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.site("shadow/kp_wrist").xpos, [0.0, 0.0, 0.3], atol=1e-12)


def test_hand_spec_returns_independent_copies():
    a, b = shadow.hand_spec(), shadow.hand_spec()
    a.body(C.WRIST_BODY).pos = [1.0, 2.0, 3.0]
    a.delete(a.site(C.TIP_SITES[0]))
    m = b.compile()
    np.testing.assert_array_equal(m.body(C.WRIST_BODY).pos, [0.0, 0.0, 0.0])
    assert m.site(C.TIP_SITES[0]).id >= 0


def test_missing_package_or_layout_gives_asset_error(monkeypatch, tmp_path):
    real = importlib.util.find_spec

    def no_package(name, *args):
        return None if name == "gymnasium_robotics" else real(name, *args)

    monkeypatch.setattr(importlib.util, "find_spec", no_package)
    with pytest.raises(AssetError, match="pip install gymnasium-robotics"):
        shadow.hand_model()

    fake = tmp_path / "gymnasium_robotics"
    (fake / "envs" / "assets" / "hand").mkdir(parents=True)
    (fake / "__init__.py").write_text("")

    def elsewhere(name, *args):
        if name == "gymnasium_robotics":
            return importlib.util.spec_from_file_location(
                name, fake / "__init__.py", submodule_search_locations=[str(fake)]
            )
        return real(name, *args)

    monkeypatch.setattr(importlib.util, "find_spec", elsewhere)
    with pytest.raises(AssetError, match=r"missing reach\.xml"):
        shadow.hand_spec()


def test_building_the_hand_does_not_import_gymnasium_robotics():
    code = (
        "import sys; from semgrasp_env import shadow; shadow.hand_model(); "
        "print('gymnasium_robotics' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    assert "notice" not in out.stderr.lower()


@pytest.mark.parametrize("with_object", [False, True])
def test_the_lift_retargets_with_the_object_only_when_asked(monkeypatch, with_object):
    """fit_with_object=False (default) fits the keypoints alone, as the retarget CLI does;
    True passes the object's hulls (by object name) to the fit's contact stage."""
    import gymnasium as gym

    from semgrasp_env import retarget

    seen = []
    real = retarget.to_shadow

    def spy(grasps, object=None, **kwargs):
        seen.append(object)
        return real(grasps, object=object, **kwargs)

    monkeypatch.setattr(retarget, "to_shadow", spy)
    env = gym.make("SemGrasp/ShadowLift-v2", fit_with_object=with_object)
    grasps = env.unwrapped.grasps
    same = [i for i, g in enumerate(grasps) if g.object == grasps[0].object][:2]
    assert len(same) == 2
    for i in same:
        env.unwrapped.placement(i)
    asset = env.unwrapped._asset(grasps[0].object)
    env.close()
    assert len(seen) == 2
    if with_object:
        ((name, sdf),) = seen[0].items()
        assert name == grasps[0].object
        assert isinstance(sdf, retarget.HullSDF) and len(sdf.counts) == len(asset.hulls)
        assert seen[1][name] is sdf  # built once per object, not once per grasp
    else:
        assert seen == [None, None]


def test_retarget_grasps_reuses_an_objects_signed_distance_only_for_that_object():
    from semgrasp_env.envs.hands import retarget_grasps
    from semgrasp_env.grasp_io import load_grasps
    from semgrasp_env.objects import load_object
    from semgrasp_env.paths import grasp_file

    everything = list(load_grasps(grasp_file("heldout")))
    name = everything[0].object
    grasps = [g for g in everything if g.object == name][:2]
    asset = load_object(name)
    cache: dict = {}
    first = retarget_grasps(grasps[:1], with_object=True, assets={name: asset}, sdf_cache=cache)
    sdf = cache[name][1]
    again = retarget_grasps(grasps, with_object=True, assets={name: asset}, sdf_cache=cache)
    assert cache[name][1] is sdf
    plain = retarget_grasps(grasps, with_object=True, assets={name: asset})
    for a, b in zip(again, plain, strict=True):
        np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(first[0].qpos, plain[0].qpos)
    other = load_object(name)  # another asset under the same name: built anew
    retarget_grasps(grasps[:1], with_object=True, assets={name: other}, sdf_cache=cache)
    assert cache[name][0] is other and cache[name][1] is not sdf
