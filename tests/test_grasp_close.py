"""The scripted close's geometry (envs/grasp_close.py): contacts, press, thumb pre-shape.

Exact cases on a small scene (a box and a "digit" of two slide joints in series, the second
following the first), then the real hands: their digit tables against the compiled models,
and the press on a bundled MANO grasp moving each pressing digit ``press_m`` into the object.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import semgrasp_env  # noqa: F401
from semgrasp_env.envs.grasp_close import (
    CloseConfig,
    HandChains,
    digit_contacts,
    preshape_qpos,
    press_offsets,
)
from semgrasp_env.envs.protocol import Protocol
from semgrasp_env.errors import ConfigError

# A 4 cm box at the origin; a wrist at x = 0.1 m with 6 joints (as the hands' qpos start);
# the digit's sphere (r 5 mm) at x = 0.028: 3 mm off the box's face, driven by slide "a"
# along x, which slide "b" follows (in series: the tip moves a + b).
SCENE = """
<mujoco>
  <option gravity="0 0 0"/>
  <worldbody>
    <geom name="object" type="box" size="0.02 0.02 0.02"/>
    <body name="wrist" pos="0.1 0 0">
      <joint name="tx" type="slide" axis="1 0 0"/><joint name="ty" type="slide" axis="0 1 0"/>
      <joint name="tz" type="slide" axis="0 0 1"/><joint name="rx" axis="1 0 0"/>
      <joint name="ry" axis="0 1 0"/><joint name="rz" axis="0 0 1"/>
      <geom name="palm" type="sphere" size="0.005" pos="0 0 0.05"/>
      <body name="proximal" pos="-0.036 0 0">
        <joint name="a" type="slide" axis="1 0 0"/>
        <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
        <body name="tip" pos="-0.036 0 0">
          <joint name="b" type="slide" axis="1 0 0"/>
          <geom name="tip" type="sphere" size="0.005"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _scene(digit="index", coupled=None):
    model = mujoco.MjModel.from_xml_string(SCENE)
    data = mujoco.MjData(model)
    link_of_geom = np.full(model.ngeom, -1)
    link_of_geom[model.geom("palm").id] = 0
    link_of_geom[model.geom("tip").id] = 1
    chains = HandChains(
        digits={digit: ((1,), (6,))},
        link_of_geom=link_of_geom,
        hand_qpos=np.arange(8),
        hand_qvel=np.arange(8),
        coupled=coupled or {},
    )
    return model, data, chains, np.array([model.geom("object").id])


def _pose(model, data, qpos):
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)


def test_a_digit_off_the_object_reads_its_gap_and_the_direction_into_the_object():
    model, data, chains, obj = _scene()
    _pose(model, data, np.zeros(8))
    (contact,) = digit_contacts(model, data, chains, obj).values()
    assert contact.distance == pytest.approx(0.003, abs=1e-6)
    np.testing.assert_allclose(contact.normal, [-1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(contact.point, [0.023, 0, 0], atol=1e-6)
    assert model.body(contact.body).name == "tip"


def test_a_digit_inside_the_object_reads_a_negative_distance_and_the_same_direction():
    model, data, chains, obj = _scene()
    _pose(model, data, np.r_[np.zeros(6), -0.008, 0.0])  # 5 mm into the box
    (contact,) = digit_contacts(model, data, chains, obj).values()
    assert contact.distance == pytest.approx(-0.005, abs=1e-6)
    np.testing.assert_allclose(contact.normal, [-1, 0, 0], atol=1e-6)


def test_digits_beyond_the_search_distance_are_left_out():
    model, data, chains, obj = _scene()
    _pose(model, data, np.r_[0.1, np.zeros(7)])  # 10.3 cm off
    assert digit_contacts(model, data, chains, obj) == {}


def test_the_press_moves_a_touching_digit_press_m_into_the_object():
    model, data, chains, obj = _scene()
    _pose(model, data, np.zeros(8))
    config = CloseConfig(press_m=0.012, damping=1e-4)
    press = press_offsets(model, data, chains, obj, config)
    assert press[6] == pytest.approx(-0.012 / (1 + 1e-4))  # damped least squares, J = 1
    assert not np.any(press[np.arange(8) != 6])


def test_the_press_moves_a_coupled_follower_by_its_ratio():
    model, data, chains, obj = _scene(coupled={6: (7, 2.0)})
    _pose(model, data, np.zeros(8))
    press = press_offsets(model, data, chains, obj, CloseConfig(press_m=0.012))
    assert press[7] == pytest.approx(2.0 * press[6])
    assert press[6] + press[7] == pytest.approx(-0.012, rel=1e-4)  # the tip: a + b


def test_a_digit_beyond_the_press_reach_is_not_pressed():
    model, data, chains, obj = _scene()
    _pose(model, data, np.r_[0.004, np.zeros(7)])  # 7 mm off, reach 5 mm
    assert not np.any(press_offsets(model, data, chains, obj, CloseConfig()))
    wide = CloseConfig(press_reach_m=0.008)
    assert press_offsets(model, data, chains, obj, wide)[6] < 0


def test_a_digit_touching_with_its_base_only_is_not_pressed():
    """The press needs the fingertip (the digit's last link) within reach: a finger whose
    base touches and whose tip points away is left as the grasp has it."""
    _model, _data, chains, obj = _scene()
    # The same digit, its proximal link (a sphere 3 mm off the box) listed before the tip.
    spec = mujoco.MjSpec.from_string(SCENE)
    spec.body("proximal").add_geom(name="base", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                                   size=[0.005, 0, 0], pos=[-0.036, 0, 0])  # fmt: skip
    spec.body("tip").pos = [-0.036, 0, 0.06]  # the tip 6 cm above the box's top
    model = spec.compile()
    data = mujoco.MjData(model)
    link_of_geom = np.full(model.ngeom, -1)
    link_of_geom[model.geom("palm").id] = 0
    link_of_geom[model.geom("base").id] = 1
    link_of_geom[model.geom("tip").id] = 2
    chains = chains._replace(digits={"index": ((1, 2), (6,))}, link_of_geom=link_of_geom)
    _pose(model, data, np.zeros(8))
    (contact,) = digit_contacts(model, data, chains, obj).values()
    assert contact.distance == pytest.approx(0.003, abs=1e-6)  # the base is within reach
    assert not np.any(press_offsets(model, data, chains, obj, CloseConfig()))
    # Were the touching link the digit's last, it would press.
    touching = chains._replace(digits={"index": ((2, 1), (6,))})
    assert press_offsets(model, data, touching, obj, CloseConfig())[6] < 0


def test_the_thumb_opens_preshape_m_away_from_the_object():
    model, data, chains, obj = _scene(digit="thumb", coupled={6: (7, 2.0)})
    reference = np.zeros(8)
    open_qpos = np.r_[np.zeros(6), 0.5, 0.5]  # "flat": the digit's open pose
    ranges = np.tile([-1.0, 1.0], (8, 1))
    config = CloseConfig(preshape_m=0.03)
    q = preshape_qpos(model, data, chains, obj, reference, open_qpos, ("thumb",), ranges, config)
    # Back along the contact normal until 3 cm off: a + b = 0.027 m with b = 2 a.
    assert q[6] == pytest.approx(0.009, abs=1e-5) and q[7] == pytest.approx(0.018, abs=1e-5)
    (contact,) = digit_contacts(model, data, chains, obj).values()  # data left posed at q
    assert contact.distance == pytest.approx(0.03, abs=1e-5)
    # Joint ranges bound it; a digit that is not opposing keeps its open pose.
    ranges[7] = [-0.01, 0.01]
    q = preshape_qpos(model, data, chains, obj, reference, open_qpos, ("thumb",), ranges, config)
    assert q[7] <= 0.01 + 1e-12
    q = preshape_qpos(model, data, chains, obj, reference, open_qpos, (), ranges, config)
    np.testing.assert_array_equal(q, open_qpos)


def test_a_thumb_already_far_from_the_object_keeps_its_open_pose():
    model, data, chains, obj = _scene(digit="thumb")
    reference = np.r_[0.04, np.zeros(7)]  # 4.3 cm off > preshape_m
    open_qpos = np.r_[0.04, np.zeros(5), 0.5, 0.0]
    ranges = np.tile([-1.0, 1.0], (8, 1))
    q = preshape_qpos(model, data, chains, obj, reference, open_qpos, ("thumb",), ranges,
                      CloseConfig())  # fmt: skip
    np.testing.assert_array_equal(q, open_qpos)


@pytest.mark.parametrize(
    "kwargs",
    [{"press_m": -0.01}, {"damping": 0.0}, {"preshape_m": True}, {"press_reach_m": 0.2},
     {"press_m": float("nan")}, {"preshape_m": "3 cm"}],
)  # fmt: skip
def test_close_config_refuses_what_is_not_a_distance(kwargs):
    with pytest.raises(ConfigError, match=r"CloseConfig|must be"):
        CloseConfig(**kwargs)


def test_the_press_ramps_in_over_the_last_30_percent_of_the_close():
    protocol = Protocol()
    times = np.arange(0.0, protocol.duration, 0.02)
    schedules = [protocol.schedule(t) for t in times]
    press = np.array([s.press for s in schedules])
    phase = np.array([s.phase for s in schedules])
    close = np.array([s.close for s in schedules])
    progress = np.array([s.progress for s in schedules])
    assert np.all(press[phase == 0] == 0)
    assert np.all(press[(phase == 1) & (progress <= 0.7)] == 0)
    assert np.all(press[phase >= 2] == 1)
    assert np.all(np.diff(press) >= 0) and 0 < press[(phase == 1) & (progress > 0.85)].min() < 1
    assert np.all(close[phase >= 2] == 1)
    assert schedules[-1]._fields[-1] == "press"  # v0's positional fields keep their places


@pytest.mark.parametrize("env_id", ["SemGrasp/MANOLift-v1", "SemGrasp/ShadowLift-v2"])
def test_digit_tables_name_the_joints_and_links_of_each_digit(env_id):
    env = gym.make(env_id)
    hand, scene = env.unwrapped.hand, env.unwrapped._scene
    m = scene.model
    joint_of_qpos = {int(m.jnt_qposadr[j]): j for j in range(m.njnt)}
    prefix = {
        "mano": {d: d for d in ("thumb", "index", "middle", "ring", "pinky")},
        "shadow": {"thumb": "TH", "index": "FF", "middle": "MF", "ring": "RF", "pinky": "LF"},
    }[hand.name]
    driven = set()
    for digit, (links, cols) in hand.digits.items():
        for link in links:
            assert prefix[digit].lower() in hand.link_bodies[link].lower(), (digit, link)
        for col in cols:
            name = m.joint(joint_of_qpos[int(scene.hand_qpos[col])]).name
            assert prefix[digit] in name, (digit, name)
        driven |= set(cols)
    followers = {f for f, _ in hand.coupled.values()}
    # Every finger joint is driven by one digit or follows a driven joint.
    assert driven.isdisjoint(followers)
    assert driven | followers == set(range(6, len(scene.hand_qpos)))
    for j1, (j0, ratio) in hand.coupled.items():
        n1 = m.joint(joint_of_qpos[int(scene.hand_qpos[j1])]).name
        n0 = m.joint(joint_of_qpos[int(scene.hand_qpos[j0])]).name
        assert n1.endswith("J1") and n0 == n1[:-1] + "0" and ratio == pytest.approx(1.142, 1e-3)
    env.close()


def test_the_press_moves_each_touching_mano_digit_press_m_along_its_normal():
    env = gym.make("SemGrasp/MANOLift-v1")
    u = env.unwrapped
    placed = u.placement(0)
    scene, m = placed.scene, placed.scene.model
    d = mujoco.MjData(m)
    d.qpos[scene.hand_qpos] = placed.reference.qpos
    d.qpos[scene.object_qpos : scene.object_qpos + 3] = placed.t
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, placed.R.ravel())
    d.qpos[scene.object_qpos + 3 : scene.object_qpos + 7] = quat
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    chains = HandChains(u.hand.digits, scene.link_of_geom, scene.hand_qpos, scene.hand_qvel,
                        u.hand.coupled)  # fmt: skip
    config = u.close_config
    contacts = digit_contacts(m, d, chains, scene.object_geoms)
    pressed = [n for n, c in contacts.items() if c.distance < config.press_reach_m]
    assert len(pressed) >= 3  # the bundled grasps touch with three digits or more
    np.testing.assert_allclose(press_offsets(m, d, chains, scene.object_geoms, config),
                               placed.press)  # fmt: skip
    for name in pressed:
        c = contacts[name]
        local = d.xmat[c.body].reshape(3, 3).T @ (c.point - d.xpos[c.body])
        cols = list(u.hand.digits[name][1])
        e = mujoco.MjData(m)
        e.qpos[:] = d.qpos
        e.qpos[scene.hand_qpos[cols]] += placed.press[cols]
        mujoco.mj_kinematics(m, e)
        moved = e.xpos[c.body] + e.xmat[c.body].reshape(3, 3) @ local - c.point
        along = float(moved @ c.normal)
        # The linearised step: press_m along the normal to a few per cent, little sideways.
        assert along == pytest.approx(config.press_m, rel=0.15), name
        assert np.linalg.norm(moved - along * c.normal) < 0.3 * config.press_m, name
    env.close()
