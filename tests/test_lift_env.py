"""The lift environments: Gymnasium/SB3 API conformance, rewards, determinism, pickling."""

from __future__ import annotations

import pickle

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import REPO
from gymnasium.utils.env_checker import check_env

import semgrasp_env  # noqa: F401  (registers the ids)
from semgrasp_env import load_grasps
from semgrasp_env.controllers import ScriptedGrasp
from semgrasp_env.envs.physics import PhysicsConfig
from semgrasp_env.errors import SemGraspError

GRASPS = REPO / "tests" / "data" / "can_power.json"
IDS = ["SemGrasp/MANOLift-v1", "SemGrasp/ShadowLift-v2"]


@pytest.fixture(scope="module", params=IDS)
def env(request):
    env = gym.make(request.param, grasps=str(GRASPS))
    yield env
    env.close()


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    trajectory = [obs]
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        trajectory.append(np.append(obs, reward))
        if terminated or truncated:
            break
    return np.concatenate(trajectory)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_and_sb3_check_env(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, grasps=str(GRASPS))
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_spaces_model_and_registration(env):
    u = env.unwrapped
    assert env.spec.max_episode_steps >= u.max_steps
    assert u.model.nu == env.action_space.shape[0]
    assert env.observation_space.shape == (u.layout.size,)
    assert u.frame_skip == 10 and u.dt == pytest.approx(0.02)
    obs, info = env.reset(seed=0)
    assert info["object"] == "can" and info["grasp_id"] == "can_power"
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("env_id", IDS)
def test_impulse_reward_is_the_reference_links_normal_force_in_object_weights(env_id):
    """reward_impulse against the force summed contact by contact: the normal force of
    every hand-object contact on a link in contact at the reference, over the object's
    weight times IMPULSE_CAP_WEIGHTS, capped at 1; 0 (and skipped) at weight 0."""
    from semgrasp_env.envs.lift_env import IMPULSE_CAP_WEIGHTS

    env = gym.make(env_id, grasps=str(GRASPS), impulse_weight=2.0)
    lift = env.unwrapped
    controller = ScriptedGrasp(env)
    obs, _ = env.reset(seed=0)
    # Only every other link of the reference's contacts counts, so that links touching
    # the object outside the wanted set are there to be left out.
    wanted = np.flatnonzero(lift._ref_contacts)
    lift._ref_contacts[wanted[1::2]] = 0.0
    lift._n_ref_contacts = float(lift._ref_contacts.sum())
    seen, left_out = [], 0.0
    for _ in range(lift.max_steps):
        obs, _, terminated, truncated, info = env.step(controller(obs))
        scene = lift._scene
        m, d = scene.model, scene.data
        total, force = 0.0, np.zeros(6)
        for i in range(d.ncon):
            g1, g2 = d.contact[i].geom
            mujoco.mj_contactForce(m, d, i, force)
            for hand, other in ((g1, g2), (g2, g1)):
                link = scene.link_of_geom[hand]
                if link < 0:
                    continue
                if scene.is_object_geom[other] and lift._ref_contacts[link]:
                    total += force[0]
                else:  # another link on the object, or a wanted one on something else
                    left_out += force[0]
        weight = m.body_mass[scene.object_body] * 9.81
        want = 2.0 * min(total / (IMPULSE_CAP_WEIGHTS * weight), 1.0)
        assert info["reward_impulse"] == pytest.approx(want, rel=1e-9, abs=1e-12)
        seen.append(want)
        if terminated or truncated:
            break
    env.close()
    assert 0 < max(seen) <= 2.0 and min(seen) == 0.0  # pressing in the close, none before
    assert left_out > 0  # the filter had something to leave out
    env = gym.make(env_id, grasps=str(GRASPS))
    obs, _ = env.reset(seed=0)
    for _ in range(60):
        obs, _, _, _, info = env.step(controller(obs))
        assert info["reward_impulse"] == 0.0
    env.close()


def test_reward_is_the_sum_of_its_terms_and_info_is_complete(env):
    rng = np.random.default_rng(0)
    env.reset(seed=1)
    for _ in range(80):
        action = rng.uniform(-1, 1, env.action_space.shape)
        _, reward, terminated, _, info = env.step(action)
        terms = {k: v for k, v in info.items() if k.startswith("reward_")}
        assert set(terms) >= {
            "reward_keypoints",
            "reward_pose",
            "reward_contact",
            "reward_object_velocity",
            "reward_lift",
            "reward_slide",
            "reward_impulse",
        }
        assert reward == pytest.approx(sum(terms.values()))
        assert isinstance(info["is_success"], bool)
        assert {"max_slide_m", "lift_m", "phase"} <= set(info)
        if terminated:
            assert "failure" in info and "verdict" in info
            break


def test_same_seed_same_trajectory(env):
    actions = np.random.default_rng(3).uniform(-1, 1, (60, env.action_space.shape[0]))
    a = rollout(env, 7, actions)
    b = rollout(env, 7, actions)
    np.testing.assert_array_equal(a, b)


def test_pickle_round_trip_gives_the_same_episode(env):
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    actions = np.zeros((30, env.action_space.shape[0]))
    np.testing.assert_array_equal(rollout(env.unwrapped, 2, actions), rollout(clone, 2, actions))
    clone.close()


def test_episode_ends_by_itself_within_the_protocol(env):
    controller = ScriptedGrasp(env)
    obs, _ = env.reset(seed=0)
    steps = 0
    terminated = truncated = False
    while not (terminated or truncated) and steps < 1000:
        obs, _, terminated, truncated, info = env.step(controller(obs))
        steps += 1
    assert terminated and steps <= env.unwrapped.max_steps
    assert info["failure"] is None or isinstance(info["failure"], str)
    assert info["is_success"] == (info["failure"] is None)


def test_grasp_index_option(env):
    _, info = env.reset(seed=0, options={"grasp_index": 0})
    assert info["grasp_index"] == 0
    with pytest.raises(SemGraspError, match="out of range"):
        env.reset(options={"grasp_index": 5})


def test_instability_ends_the_episode_as_unstable(env):
    env.reset(seed=0)
    u = env.unwrapped
    u.data.qvel[:] = 1e12  # blow the simulation up
    obs, reward, terminated, _, info = env.step(np.zeros(env.action_space.shape))
    assert terminated and info["failure"] == "unstable" and not info["is_success"]
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)


def test_scripted_controller_acts_like_a_policy(env):
    controller = ScriptedGrasp(env)  # follows the env's plan: zero residuals
    squeezing = ScriptedGrasp(env, squeeze=0.3)
    obs, _ = env.reset(seed=0)
    for _ in range(40):  # into the close phase
        obs, *_ = env.step(controller(obs))
    action, state = controller.predict(obs, deterministic=True)
    assert action.shape == env.action_space.shape and state is None
    assert np.abs(action).max() == 0
    assert np.abs(squeezing(obs)).max() > 0  # the optional squeeze goes past the reference
    batch = squeezing(np.stack([obs, obs]))
    assert batch.shape == (2, *env.action_space.shape)


@pytest.mark.needs_gl
def test_rgb_array_rendering():
    env = gym.make(
        "SemGrasp/MANOLift-v1", grasps=str(GRASPS), render_mode="rgb_array", width=160, height=120
    )
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image
    env.close()


def test_bad_arguments_are_named():
    grasps = load_grasps(GRASPS)
    with pytest.raises(SemGraspError, match="protocol"):
        gym.make("SemGrasp/MANOLift-v1", grasps=grasps, protocol="lift")
    with pytest.raises(SemGraspError, match="render_mode"):
        gym.make("SemGrasp/MANOLift-v1", grasps=grasps, render_mode="video")
    with pytest.raises(SemGraspError, match="at least one"):
        gym.make("SemGrasp/MANOLift-v1", grasps=[])
    for bad in ({"cone": "round"}, {"jacobian": "full"}, {"frame_skip": 0}, {"timestep": 0.1}):
        with pytest.raises(SemGraspError, match=next(iter(bad))):
            PhysicsConfig(**bad)


def test_physics_config_reaches_the_compiled_model(env):
    opt = env.unwrapped.model.opt
    assert opt.jacobian == mujoco.mjtJacobian.mjJAC_SPARSE
    assert opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and opt.impratio == 30.0
    assert opt.timestep == 0.002 and opt.iterations == 50
    dense = gym.make(env.spec.id, grasps=str(GRASPS), physics=PhysicsConfig(jacobian="dense"))
    assert dense.unwrapped.model.opt.jacobian == mujoco.mjtJacobian.mjJAC_DENSE
    dense.close()


def test_placement_turns_the_palm_down_with_1_mm_clearance():
    from semgrasp_env.envs.placement import lowest_geom_z
    from semgrasp_env.mano.kinematics import palm_normal

    env = gym.make("SemGrasp/MANOLift-v1", grasps=str(GRASPS)).unwrapped
    env.reset(seed=0)
    scene, m, d = env._scene, env.model, env.data
    d.qpos[scene.hand_qpos] = env._ref.qpos  # the hand at its reference
    mujoco.mj_kinematics(m, d)
    keypoints = d.site_xpos[scene.keypoint_sites]
    np.testing.assert_allclose(palm_normal(keypoints), [0, 0, -1], atol=1e-9)
    lowest = min(lowest_geom_z(m, d, scene.hand_geoms), lowest_geom_z(m, d, scene.object_geoms))
    assert lowest == pytest.approx(0.001, abs=1e-6)  # the table top is at z = 0
    # The goal keypoints, carried by the object, start on the hand-at-reference keypoints.
    np.testing.assert_allclose(d.site_xpos[scene.goal_sites], keypoints, atol=1e-9)
    env.close()


def test_observation_matches_a_direct_computation(env):
    """The sensor-based observation equals the same quantities computed from the state."""
    u = env.unwrapped
    controller = ScriptedGrasp(env)
    obs, _ = env.reset(seed=0)
    for _ in range(70):  # into the lift: the object moves with the hand
        obs, *_ = env.step(controller(obs))
    scene, d, L = u._scene, u.data, u.layout
    w, b = scene.wrist_body, scene.object_body
    p_w, R_w = d.xpos[w], d.xmat[w].reshape(3, 3)
    p_o, R_o = d.xpos[b], d.xmat[b].reshape(3, 3)
    kp_error = (d.site_xpos[scene.goal_sites] - d.site_xpos[scene.keypoint_sites]) @ R_w
    np.testing.assert_allclose(obs[L["keypoint_error"]], kp_error.ravel(), atol=1e-9)
    np.testing.assert_allclose(obs[L["object_pos"]], (p_o - p_w) @ R_w, atol=1e-9)
    np.testing.assert_allclose(obs[L["object_rot"]], (R_w.T @ R_o)[:, :2].T.ravel(), atol=1e-9)
    target = u._wrist_pos_ref + u._target[:3] - u._ref.qpos[:3]
    np.testing.assert_allclose(obs[L["wrist_error"]][:3], (target - p_w) @ R_w, atol=1e-9)
    q = d.qpos[scene.hand_qpos]
    np.testing.assert_allclose(obs[L["finger_error"]], u._ref.qpos[6:] - q[6:])
    assert obs[L["phase"]].tolist() == [0, 0, 1, 0]


def test_contact_flags_match_the_contact_list(env):
    """A link's flag is 1 exactly when one of its geoms touches one of the object's."""
    u = env.unwrapped
    controller = ScriptedGrasp(env, squeeze=1.0)
    obs, _ = env.reset(seed=0)
    most = 0
    for _ in range(60):
        obs, *_ = env.step(controller(obs))
        scene, d = u._scene, u.data
        touching = np.zeros(len(u.hand.link_bodies))
        for i in range(d.ncon):
            g = d.contact[i].geom
            for mine, other in ((g[0], g[1]), (g[1], g[0])):
                if scene.link_of_geom[mine] >= 0 and other in scene.object_geoms:
                    touching[scene.link_of_geom[mine]] = 1.0
        np.testing.assert_array_equal(obs[u.layout["contacts"]], touching)
        most = max(most, int(touching.sum()))
    assert most >= 2  # the closing hand touched the object with several links


def test_dgrasp_protocol_drops_the_table_and_holds_the_wrist():
    env = gym.make("SemGrasp/MANOLift-v1", grasps=str(GRASPS), protocol="dgrasp").unwrapped
    controller = ScriptedGrasp(env)
    obs, _ = env.reset(seed=0)
    wrist_z = []
    phases = set()
    done = False
    while not done:
        obs, _, done, _, info = env.step(controller(obs))
        phases.add(info["phase"])
        wrist_z.append(env.data.qpos[env._scene.hand_qpos[2]])
    assert "drop" in phases or info["failure"] is not None
    if "drop" in phases:
        assert env.data.mocap_pos[env._scene.table_mocap, 2] < 0  # the table went down
        assert info["reward_lift"] == 0.0
    assert np.ptp(wrist_z[30:]) < 0.02  # the wrist does not lift in this protocol
    assert info["failure"] in (None, "dropped", "slid", "touched table", "unstable")
    env.close()


def test_shadow_lift_hand_grip_settings():
    """The lift scenes stiffen the Shadow finger servos (force limits kept) and give its
    collision geoms torsional friction; None keeps the model's own values."""
    from semgrasp_env.envs.hands import ShadowLiftHand
    from semgrasp_env.shadow import constants as C
    from semgrasp_env.shadow import hand_model

    own = hand_model()
    stiff = ShadowLiftHand().spec().compile()
    fingers = [own.actuator(n).id for n in C.FINGER_ACTUATOR_NAMES]
    np.testing.assert_array_equal(stiff.actuator_gainprm[fingers, 0], 15.0)
    np.testing.assert_array_equal(stiff.actuator_biasprm[fingers, 1], -15.0)
    np.testing.assert_array_equal(stiff.actuator_forcerange, own.actuator_forcerange)
    colliding = (own.geom_contype > 0) | (own.geom_conaffinity > 0)
    assert (stiff.geom_condim[colliding] == 4).all()
    np.testing.assert_array_equal(stiff.geom_friction[colliding, 1], 0.01)
    np.testing.assert_array_equal(stiff.geom_friction[:, 0], own.geom_friction[:, 0])

    kept = ShadowLiftHand(finger_kp=None, condim=None, torsional_friction=None).spec().compile()
    np.testing.assert_array_equal(kept.actuator_gainprm, own.actuator_gainprm)
    np.testing.assert_array_equal(kept.geom_condim, own.geom_condim)
    np.testing.assert_array_equal(kept.geom_friction, own.geom_friction)

    env = gym.make("SemGrasp/ShadowLift-v2", grasps=str(GRASPS), finger_kp=2.0)
    assert env.unwrapped.model.actuator_gainprm[6, 0] == 2.0
    env.close()
    for bad in ({"finger_kp": 0.0}, {"condim": 2}, {"torsional_friction": -1.0}):
        with pytest.raises(SemGraspError):
            ShadowLiftHand(**bad)


def test_registering_the_ids_does_not_import_the_retargeter():
    """``import semgrasp_env`` registers every id without mink (the retargeter loads with
    the first Shadow fit)."""
    import subprocess
    import sys

    code = "import sys, semgrasp_env; print('mink' in sys.modules, 'SemGrasp/ShadowLift-v1' in "
    code += "__import__('gymnasium').registry)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]


@pytest.mark.filterwarnings("ignore:.*out of date:DeprecationWarning")
def test_shadow_v1_keeps_its_fingertip_insets_and_v2_ends_the_tips_where_mano_does():
    from semgrasp_env.retarget import TIP_INSET_V1_M, RetargetConfig, RetargetConfigError
    from semgrasp_env.retarget.keypoint_map import targets_from_keypoints

    from semgrasp_env.envs import ENV_KWARGS
    from semgrasp_env.errors import ConfigError
    from semgrasp_env.shadow import PAD_TO_TIP_M

    v1 = gym.make("SemGrasp/ShadowLift-v1", grasps=str(GRASPS)).unwrapped
    v2 = gym.make("SemGrasp/ShadowLift-v2", grasps=str(GRASPS)).unwrapped
    assert v1.hand.retarget_config.tip_inset_m == TIP_INSET_V1_M
    v1_kwargs = ENV_KWARGS["SemGrasp/ShadowLift-v1"]["retarget_kwargs"]
    assert tuple(v1_kwargs["tip_inset_m"]) == TIP_INSET_V1_M
    assert v2.hand.retarget_config is None  # the defaults
    # v2's pad targets lie PAD_TO_TIP_M inside the MANO tips, so the Shadow tips end there.
    grasp = load_grasps(GRASPS)[0]
    kp = grasp.keypoints()
    pads = targets_from_keypoints(kp, RetargetConfig())[[4, 8, 12, 16, 20]]
    np.testing.assert_allclose(np.linalg.norm(kp[[4, 8, 12, 16, 20]] - pads, axis=1),
                               PAD_TO_TIP_M)  # fmt: skip
    q1, q2 = v1.placement(0).reference.qpos, v2.placement(0).reference.qpos
    assert np.abs(q1 - q2).max() > 0.01
    clone = pickle.loads(pickle.dumps(v1))
    assert clone.hand.retarget_config == v1.hand.retarget_config
    np.testing.assert_array_equal(clone.placement(0).reference.qpos, q1)
    for env in (v1, v2, clone):
        env.close()
    with pytest.raises(ConfigError, match="tip_insetm"):
        gym.make("SemGrasp/ShadowLift-v2", grasps=str(GRASPS), retarget_kwargs={"tip_insetm": 0})
    with pytest.raises(RetargetConfigError, match="tip_inset_m"):
        gym.make("SemGrasp/ShadowLift-v2", grasps=str(GRASPS),
                 retarget_kwargs={"tip_inset_m": [0.5] * 5})  # fmt: skip


def test_actions_are_clipped_to_one_then_to_the_control_range(env):
    """ctrl = clip(scripted target + clip(action, -1, 1) * scale, ctrl range)."""
    u = env.unwrapped
    n = env.action_space.shape[0]
    rng = np.random.default_rng(0)
    for action in (np.full(n, 5.0), np.full(n, -5.0), rng.uniform(-3, 3, n)):
        env.reset(seed=0)
        target = u._ctrl_targets[1]
        env.step(action.astype(np.float32))
        lo, hi = u._scene.ctrl_lo, u._scene.ctrl_hi
        scaled = np.clip(action.astype(np.float32), -1.0, 1.0) * u._scale
        np.testing.assert_array_equal(u.data.ctrl, np.clip(target + scaled, lo, hi))


def test_formation_error_tells_a_grasp_taken_from_one_the_object_blocked():
    """A bundled can grasp is taken within a centimetre; its copy 3 cm into the can lifts
    too (the hand stops on the surface and grasps there), but the info says the hand ended
    its close far from the reference it was given."""
    import dataclasses

    from semgrasp_env.mano.kinematics import palm_normal

    base = next(
        g for g in load_grasps(REPO / "assets" / "grasps" / "default.npz") if g.object == "can"
    )
    into = dataclasses.replace(
        base, id="into", transl=base.transl + 0.03 * palm_normal(base.keypoints())
    )
    env = gym.make("SemGrasp/MANOLift-v1", grasps=[base, into])
    controller = ScriptedGrasp(env)
    final = []
    for i in range(2):
        obs, _ = env.reset(seed=0, options={"grasp_index": i})
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(controller(obs))
            done = terminated or truncated
        final.append(info)
    env.close()
    assert final[0]["is_success"] and final[1]["is_success"]
    assert final[0]["formation_error_m"] < 0.01
    assert final[1]["formation_error_m"] > 0.02


def test_the_release_state_is_the_simulation_as_the_close_ends(env):
    """env.unwrapped.release_state: captured once per episode, just before the object is
    let go (weld still active), it restores that exact simulation on a fresh MjData."""
    u = env.unwrapped
    policy = ScriptedGrasp(env)
    obs, _ = env.reset(seed=0, options={"grasp_index": 0})
    assert u.release_state is None
    before = None
    while True:
        if before is None and u._schedules[u._step_count + 1].released:
            d = u._scene.data
            before = (d.qpos.copy(), d.qvel.copy(), d.ctrl.copy())
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            break
    release = u.release_state
    assert before is not None and release is not None and release.grasp_index == 0
    m = u._scene.model
    fresh = mujoco.MjData(m)
    mujoco.mj_setState(m, fresh, release.state, mujoco.mjtState.mjSTATE_INTEGRATION)
    np.testing.assert_array_equal(fresh.qpos, before[0])
    np.testing.assert_array_equal(fresh.qvel, before[1])
    np.testing.assert_array_equal(fresh.ctrl, before[2])
    assert fresh.eq_active[u._scene.weld] == 1  # the object still held
    assert u._scene.data.eq_active[u._scene.weld] == 0  # the episode let it go
    env.reset(seed=0)
    assert u.release_state is None
