"""The grasp-lift environment: take a reference grasp on an object and lift it.

One episode (protocol "semgrasp", see :mod:`semgrasp_env.envs.protocol`): the grasp pair is
turned palm-down onto a table; the hand starts backed off with open fingers and the thumb
opened away from the object, reaches the reference, closes and presses the digits that touch
it (:mod:`semgrasp_env.envs.grasp_close`) while the object is held in place; the object is
released and the wrist rises 10 cm; it holds. The verdict
(:func:`~semgrasp_env.envs.success.judge_lift`): success unless the object slid more than
``slide_threshold`` relative to the wrist.

Action: normalised residuals in [-1, 1] added to the scripted PD targets (the protocol's
nominal wrist trajectory and finger closing), one per actuator, scaled by the hand's
``action_scale()``. Observation: :mod:`semgrasp_env.envs.observation`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any, ClassVar, NamedTuple

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.utils import EzPickle
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from semgrasp_env import objects
from semgrasp_env._headless import launch_viewer
from semgrasp_env.envs.grasp_close import (
    CloseConfig,
    HandChains,
    preshape_qpos,
    press_offsets,
)
from semgrasp_env.envs.hands import HandReference, LiftHand
from semgrasp_env.envs.mujoco_warnings import install_warning_handler
from semgrasp_env.envs.observation import observation_layout
from semgrasp_env.envs.physics import PhysicsConfig
from semgrasp_env.envs.placement import lowest_geom_z, palm_down_rotation
from semgrasp_env.envs.protocol import Protocol, Schedule
from semgrasp_env.envs.randomization import DomainRandomization
from semgrasp_env.envs.scene import LiftScene, build_scene
from semgrasp_env.envs.success import LiftVerdict, judge_lift
from semgrasp_env.envs.validation import (
    check_action,
    check_kwargs,
    check_reset_options,
    reset_needed,
)
from semgrasp_env.errors import SemGraspError
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.grasp_io import load_grasps
from semgrasp_env.mano.kinematics import palm_normal
from semgrasp_env.paths import asset_path
from semgrasp_env.shadow.frames import euler_xyz_to_matrix, wrist_qpos

__all__ = [
    "CLEARANCE_M",
    "CONTACT_DISTANCE_M",
    "IMPULSE_CAP_WEIGHTS",
    "LiftEnv",
    "Placement",
    "ReleaseState",
]

#: Gap between the table top and the lowest point of object and hand-at-reference (m).
CLEARANCE_M = 0.001
#: A hand link within this distance of the object at the reference is a reference contact.
CONTACT_DISTANCE_M = 0.003
#: :meth:`LiftEnv.reward_impulse` is full once the reference's contact links press with this
#: many times the object's weight (D-Grasp caps its impulse reward likewise). The scripted
#: Shadow controller presses a median 12 weights in the lifts it holds (bundled train set).
IMPULSE_CAP_WEIGHTS = 20.0


class Placement(NamedTuple):
    """Where the lift test puts a grasp pair (see :meth:`LiftEnv.placement`).

    Attributes:
        scene: The compiled scene of the grasp's object.
        R: Rotation (3, 3) from the object frame to the world (palm down).
        t: World position (3,) of the object frame's origin (on the table).
        reference: The hand at the reference grasp (world qpos, residual).
        reference_contacts: 1 for each contact link within 3 mm of the object there.
        wrist_rotation: World rotation (3, 3) of the wrist body at the reference.
        wrist_position: World position (3,) of the wrist body at the reference.
        goal_keypoints: The hand's keypoint sites at the reference, object frame (K, 3).
        open_qpos: The open hand of the approach (world qpos, reference wrist): fingers
            flat, the thumb opened away from the object
            (:func:`~semgrasp_env.envs.grasp_close.preshape_qpos`).
        press: qpos offsets of the press past the reference
            (:func:`~semgrasp_env.envs.grasp_close.press_offsets`; 0 for digits off the
            object).
    """

    scene: LiftScene
    R: NDArray[np.float64]
    t: NDArray[np.float64]
    reference: HandReference
    reference_contacts: NDArray[np.float64]
    wrist_rotation: NDArray[np.float64]
    wrist_position: NDArray[np.float64]
    goal_keypoints: NDArray[np.float64]
    open_qpos: NDArray[np.float64]
    press: NDArray[np.float64]


#: What :class:`ReleaseState` holds: qpos, qvel, actuator state, warm start, controls,
#: applied forces, mocap poses and the weld's activity (mj_getState's "integration" set).
_RELEASE_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


class ReleaseState(NamedTuple):
    """The simulation at the end of the close, just before the object is released.

    Attributes:
        grasp_index: The grasp of the episode.
        state: ``mujoco.mj_getState(model, data, state, mjSTATE_INTEGRATION)`` of the
            scene (restore with ``mj_setState``): the grasp the hand formed, with the
            controls it was holding it with.
    """

    grasp_index: int
    state: NDArray[np.float64]


def _resolve_grasps(grasps) -> list[ReferenceGrasp]:
    if grasps is None:
        grasps = asset_path("grasps", "default.npz")
    if isinstance(grasps, (str, os.PathLike)):
        grasps = load_grasps(Path(grasps))
    grasps = list(grasps)
    if not grasps:
        raise SemGraspError("the environment needs at least one reference grasp")
    for g in grasps:
        if not isinstance(g, ReferenceGrasp):
            raise SemGraspError(
                f"grasps must be ReferenceGrasp objects (or a grasp file path), got {type(g)}"
            )
    return grasps


class LiftEnv(gym.Env, EzPickle):
    """Base of the lift environments; subclasses choose the hand (:meth:`_make_hand`).

    Args:
        grasps: A grasp file path, a list of :class:`~semgrasp_env.ReferenceGrasp`, or None
            for the bundled default set.
        protocol: "semgrasp" (lift 10 cm) or "dgrasp" (the table drops away).
        object_mass: Object mass (kg); None keeps each object's own (0.3 kg default).
        friction: Sliding friction of the object; None keeps each object's own.
        lift_height: Wrist rise of the lift (m).
        slide_threshold: Largest allowed object slide relative to the wrist (m).
        render_mode: None, "rgb_array" or "human".
        width: Width of rendered frames (px).
        height: Height of rendered frames (px).
        physics: MuJoCo settings; None for the measured defaults.
        grasp_close: Settings of the scripted close (the thumb's pre-shape and the press;
            :mod:`~semgrasp_env.envs.grasp_close`); None for the measured defaults.
        randomization: Per-episode randomisation for training (the reference, the start
            pose, friction, mass, servo gains, noise;
            :class:`~semgrasp_env.envs.randomization.DomainRandomization`); None (default):
            none, every episode of a grasp the same.
        keypoint_weight: Weight of :meth:`reward_keypoints`.
        pose_weight: Weight of :meth:`reward_pose`.
        contact_weight: Weight of :meth:`reward_contact`.
        object_velocity_weight: Weight of :meth:`reward_object_velocity`.
        lift_weight: Weight of :meth:`reward_lift`.
        slide_weight: Weight of :meth:`reward_slide`.
        success_weight: Weight of :meth:`reward_success`.
        impulse_weight: Weight of :meth:`reward_impulse` (D-Grasp's impulse reward; 0,
            the default, leaves it out and skips its contact-force pass).
    """

    metadata: ClassVar[dict] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        grasps: str | os.PathLike | Sequence[ReferenceGrasp] | None = None,
        *,
        protocol: str = "semgrasp",
        object_mass: float | None = None,
        friction: float | None = None,
        lift_height: float = 0.10,
        slide_threshold: float = 0.04,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        physics: PhysicsConfig | None = None,
        grasp_close: CloseConfig | None = None,
        randomization: DomainRandomization | None = None,
        keypoint_weight: float = 1.0,
        pose_weight: float = 0.5,
        contact_weight: float = 0.5,
        object_velocity_weight: float = 0.5,
        lift_weight: float = 2.0,
        slide_weight: float = 2.0,
        success_weight: float = 50.0,
        impulse_weight: float = 0.0,
        include_contact_forces_in_observation: bool = False,
        include_previous_action_in_observation: bool = False,
    ) -> None:
        check_kwargs(locals())  # every argument's type and range (validation.py)
        EzPickle.__init__(
            self,
            grasps,
            protocol=protocol,
            object_mass=object_mass,
            friction=friction,
            lift_height=lift_height,
            slide_threshold=slide_threshold,
            render_mode=render_mode,
            width=width,
            height=height,
            physics=physics,
            grasp_close=grasp_close,
            randomization=randomization,
            keypoint_weight=keypoint_weight,
            pose_weight=pose_weight,
            contact_weight=contact_weight,
            object_velocity_weight=object_velocity_weight,
            lift_weight=lift_weight,
            slide_weight=slide_weight,
            success_weight=success_weight,
            impulse_weight=impulse_weight,
            include_contact_forces_in_observation=include_contact_forces_in_observation,
            include_previous_action_in_observation=include_previous_action_in_observation,
        )
        self.grasps = _resolve_grasps(grasps)
        self.protocol = Protocol(name=protocol, lift_height=lift_height)
        self.physics = physics or PhysicsConfig()
        self.close_config = grasp_close or CloseConfig()
        self.randomization = randomization
        self._nominal: dict[int, tuple] = {}  # scene id -> its model's nominal parameters
        self.object_mass = object_mass
        self.friction = friction
        self.slide_threshold = slide_threshold
        self.render_mode = render_mode
        self.width, self.height = width, height
        self._weights = {
            "keypoints": keypoint_weight,
            "pose": pose_weight,
            "contact": contact_weight,
            "object_velocity": object_velocity_weight,
            "lift": lift_weight,
            "slide": slide_weight,
            "success": success_weight,
            "impulse": impulse_weight,
        }
        install_warning_handler()
        self.hand = self._make_hand()
        self.frame_skip = self.physics.frame_skip
        self.dt = self.physics.control_dt
        self.max_steps = self.protocol.n_steps(self.dt)

        self._scenes: dict[str, LiftScene] = {}
        self._assets: dict[str, objects.ObjectAsset] = {}
        self._references: dict[int, tuple] = {}
        self.release_state: ReleaseState | None = None  # set at each release
        self._renderer: mujoco.Renderer | None = None
        self._viewer = None
        self._scene = self._scene_for(self.grasps[0].object)
        nu = self._scene.model.nu
        self._scale = self.hand.action_scale()
        self.n_finger = len(self._scene.hand_qpos) - 6
        self._observe_forces = bool(include_contact_forces_in_observation)
        self._observe_action = bool(include_previous_action_in_observation)
        self.layout = observation_layout(
            self.n_finger,
            len(self.hand.keypoint_sites),
            len(self.hand.link_bodies),
            contact_forces=self._observe_forces,
            n_previous_action=nu if self._observe_action else 0,
        )
        self._previous_action = np.zeros(nu)
        self._forces_at: int | None = None  # the step link_forces() last computed
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(nu,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=(self.layout.size,), dtype=np.float64
        )
        self._grasp_index = 0
        self._phase_rows = np.eye(4)  # one-hot phase
        self._obs_size = self.layout.size
        self._duration = self.protocol.duration
        self._n_links = len(self.hand.link_bodies)
        L = self.layout
        wrist = L["wrist_error"]
        self._slices = SimpleNamespace(
            **L,
            # sensordata carries these 18 values in observation order (see _observation)
            object_to_target=slice(L["object_pos"].start, wrist.start + 3),
            wrist_rot_error=slice(wrist.start + 3, wrist.stop),
        )
        self._k3 = 3 * len(self.hand.keypoint_sites)
        self._phase_names = self.protocol.phases
        # The protocol's schedule at every step (index: steps taken), computed once.
        self._schedules = [self.protocol.schedule(k * self.dt) for k in range(self.max_steps + 1)]
        self._blends = np.array([[x.approach, x.close, x.press, x.lift] for x in self._schedules])

    # ------------------------------------------------------------------ construction
    def _make_hand(self) -> LiftHand:
        raise NotImplementedError

    @property
    def model(self) -> mujoco.MjModel:
        """The compiled model of the current object's scene."""
        return self._scene.model

    @property
    def data(self) -> mujoco.MjData:
        """The simulation state of the current scene."""
        return self._scene.data

    def _asset(self, name: str) -> objects.ObjectAsset:
        if name not in self._assets:
            self._assets[name] = objects.load_object(name, mass=self.object_mass)
        return self._assets[name]

    def _scene_for(self, object_name: str) -> LiftScene:
        if object_name not in self._scenes:
            self._scenes[object_name] = build_scene(
                self.hand, self._asset(object_name), self.physics, friction=self.friction
            )
        return self._scenes[object_name]

    # ------------------------------------------------------------------ placement
    def placement(self, index: int) -> Placement:
        """Return (and cache) the :class:`Placement` of grasp ``index``.

        Computed once per grasp: the palm-down rotation, the table clearance, the hand's
        reference qpos (for the Shadow hand: the retargeted grasp), the reference contact
        links and goal keypoints. Leaves the scene's data to be reset.
        """
        if index in self._references:
            return self._references[index]
        grasp = self.grasps[index]
        scene = self._scene_for(grasp.object)
        m, d = scene.model, scene.data
        R = palm_down_rotation(palm_normal(grasp.keypoints()))
        ref = self.hand.reference(grasp, R, np.zeros(3), self._asset(grasp.object))
        mujoco.mj_resetData(m, d)
        d.qpos[scene.hand_qpos] = ref.qpos
        d.qpos[scene.object_qpos + 3 : scene.object_qpos + 7] = _quat(R)
        mujoco.mj_kinematics(m, d)
        verts = np.concatenate([h.vertices for h in self._asset(grasp.object).hulls])
        lowest = min(float((verts @ R[2]).min()), lowest_geom_z(m, d, scene.hand_geoms))
        t = np.array([0.0, 0.0, CLEARANCE_M - lowest])
        qpos = ref.qpos.copy()
        qpos[:3] += t
        ref = HandReference(qpos, ref.residual_m)
        wrist_rot, wrist_pos, goal = _pose_at(scene, qpos, R, t)
        # Reference contacts: hand links within CONTACT_DISTANCE_M of the object.
        near = np.zeros(len(self.hand.link_bodies))
        fromto = np.zeros(6)
        for g in np.flatnonzero(scene.link_of_geom >= 0):
            for o in scene.object_geoms:
                dist = mujoco.mj_geomDistance(m, d, int(g), int(o), CONTACT_DISTANCE_M, fromto)
                if dist < CONTACT_DISTANCE_M:
                    near[scene.link_of_geom[g]] = 1.0
                    break
        # The close (grasp_close.py): press offsets at the reference, then the open hand.
        mujoco.mj_comPos(m, d)
        chains = HandChains(self.hand.digits, scene.link_of_geom, scene.hand_qpos,
                            scene.hand_qvel, self.hand.coupled)  # fmt: skip
        press = press_offsets(m, d, chains, scene.object_geoms, self.close_config)
        joint_range = _hand_joint_range(scene)
        open_qpos = preshape_qpos(
            m, d, chains, scene.object_geoms, qpos, self.hand.open_qpos(qpos),
            self.hand.opposing_digits, joint_range, self.close_config,
        )  # fmt: skip
        placed = Placement(scene, R, t, ref, near, wrist_rot, wrist_pos, goal, open_qpos, press)
        self._references[index] = placed
        return placed

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = check_reset_options(options, len(self.grasps))
        super().reset(seed=seed)
        options = options or {}
        if "grasp_index" in options:  # an integer in range (check_reset_options)
            index = int(options["grasp_index"])
        else:
            index = int(self.np_random.integers(len(self.grasps)))
        self._grasp_index = index
        grasp = self.grasps[index]
        previous = self._scene
        self._scene = self._scene_for(grasp.object)
        if self._scene is not previous:
            self._close_renderer()
        placed = self.placement(index)
        rand = self.randomization
        if rand is not None:
            if rand.changes_physics:
                self._draw_physics(rand)
            if rand.yaw_rad:
                placed = self._yawed(placed, self.np_random.uniform(-rand.yaw_rad, rand.yaw_rad))
            if rand.perturbs_reference:
                placed = self._perturbed(placed, rand)
        R, t, ref, near = placed.R, placed.t, placed.reference, placed.reference_contacts
        self._wrist_pos_ref = placed.wrist_position
        scene, m, d = self._scene, self._scene.model, self._scene.data
        self._R_obj0, self._t_obj0 = R, t
        self._ref = ref
        self._ref_fingers = ref.qpos[6:]
        self._ref_contacts = near
        self._n_ref_contacts = float(near.sum())
        self._open = placed.open_qpos
        self._closing = ref.qpos - self._open
        self._press = placed.press
        self._up = np.array([0.0, 0.0, 1.0])

        mujoco.mj_resetData(m, d)
        quat = _quat(R)
        d.qpos[scene.object_qpos : scene.object_qpos + 3] = t
        d.qpos[scene.object_qpos + 3 : scene.object_qpos + 7] = quat
        d.mocap_pos[scene.holder_mocap] = t
        d.mocap_quat[scene.holder_mocap] = quat
        d.mocap_pos[scene.table_mocap] = 0.0
        d.eq_active[scene.weld] = 1
        m.site_pos[scene.goal_sites] = placed.goal_keypoints
        d.mocap_quat[scene.target_mocap] = _quat(placed.wrist_rotation)
        self._step_count = 0
        self._grasp_id = grasp.id
        self._plan_targets()
        self._target = self._targets[0]
        d.mocap_pos[scene.target_mocap] = self._mocap_targets[0]
        d.qpos[scene.hand_qpos] = self._target
        if rand is not None and rand.start_wrist_m:
            s = rand.start_wrist_m
            d.qpos[scene.hand_qpos[:3]] += self.np_random.uniform(-s, s, 3)
        d.ctrl[:] = self._ctrl_targets[0]
        mujoco.mj_forward(m, d)
        self._warnings0 = scene.warning_count()
        # Views into the data read every step (slices of MjData's arrays, never copies).
        self._q, self._qd = d.qpos[scene.finger_qpos], d.qvel[scene.finger_qvel]
        self._sd = d.sensordata[scene.sensors]
        self._released = False
        self.release_state = None
        self._formation_error = math.nan
        self._rel_traj: list[NDArray] = []
        self._z_traj: list[float] = []
        self._max_slide = 0.0
        self._lift = 0.0
        self._touched_table = False
        self._verdict: LiftVerdict | None = None
        self._previous_action[:] = 0.0
        self._forces_at = None
        obs = self._noisy(self._observation(self._schedules[0]))
        info = {
            "grasp_index": index,
            "grasp_id": grasp.id,
            "object": grasp.object,
            "reference_residual_m": ref.residual_m,
        }
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _plan_targets(self) -> None:
        """The scripted hand targets of the whole episode, one row per step (qpos, the
        wrist-target mocap position read by the wrist-error sensors, and actuator controls).

        Fingers blend from the open hand (``Placement.open_qpos``) to the reference as the
        close phase goes, then on by the press (``Placement.press``); the wrist starts
        ``backoff_m`` above the reference (the palm faces down, so the negative palm normal
        is +z) and, in the semgrasp protocol, rises ``lift_height`` during the lift. The
        wrist slides are translations along the world axes.
        """
        approach, close, press, lift = self._blends.T
        q = self._open + close[:, None] * self._closing + press[:, None] * self._press
        q[:, :6] = self._ref.qpos[:6]
        q[:, 2] += self.protocol.backoff_m * approach
        if self.protocol.name == "semgrasp":
            q[:, 2] += self.protocol.lift_height * lift
        self._targets = q
        self._mocap_targets = self._wrist_pos_ref + q[:, :3] - self._ref.qpos[:3]
        self._ctrl_targets = self.hand.ctrl(q)
        # Bounds of target + action * scale: clip(target -/+ scale, ctrl range). Clipping
        # to them equals clipping the action to [-1, 1] and then to the control range.
        lo, hi = self._scene.ctrl_lo, self._scene.ctrl_hi
        self._ctrl_lo = np.clip(self._ctrl_targets - self._scale, lo, hi)
        self._ctrl_hi = np.clip(self._ctrl_targets + self._scale, lo, hi)

    def step(self, action):
        if not hasattr(self, "_step_count"):
            raise reset_needed(self)
        action = check_action(action, self.action_space.shape)
        if self._observe_action:
            np.clip(action, -1.0, 1.0, out=self._previous_action)
        if self.randomization is not None and self.randomization.action_noise:
            noise = self.np_random.normal(0.0, self.randomization.action_noise, action.shape)
            action = np.clip(action + noise, -1.0, 1.0)
        scene, m, d = self._scene, self._scene.model, self._scene.data
        self._step_count += 1
        k = min(self._step_count, self.max_steps)  # stepping past the end holds the last
        s = self._schedules[k]
        if s.released and not self._released:
            # How far the hand is from the reference grasp when the close ends: the mean
            # keypoint distance of the last observation (reported, not judged).
            self._formation_error = self._kp_dist
            # The formed grasp, for the simulation displacement (scoring.physical).
            state = np.empty(mujoco.mj_stateSize(m, _RELEASE_STATE))
            mujoco.mj_getState(m, d, state, _RELEASE_STATE)
            self.release_state = ReleaseState(self._grasp_index, state)
            d.eq_active[scene.weld] = 0
            self._released = True
        if self.protocol.name == "dgrasp":
            d.mocap_pos[scene.table_mocap, 2] = -self.protocol.table_drop_m * s.lift
        self._target = self._targets[k]
        d.mocap_pos[scene.target_mocap] = self._mocap_targets[k]
        # ctrl = clip(target + clip(action, -1, 1) * scale, ctrl range), as one clip of
        # target + action * scale to per-step bounds (see _plan_targets); the same numbers.
        ctrl = np.multiply(action, self._scale)
        ctrl += self._ctrl_targets[k]
        np.minimum(np.maximum(ctrl, self._ctrl_lo[k], out=ctrl), self._ctrl_hi[k], out=d.ctrl)
        mujoco.mj_step(m, d, nstep=self.frame_skip)
        # MuJoCo resets the data when it meets a bad (NaN, inf or huge) qpos/qvel/qacc and
        # counts a warning, so a warning is the one sign of instability to look for.
        unstable = scene.warning_count() > self._warnings0

        if unstable:
            obs, self._kp_dist = np.zeros(self._obs_size), 0.0
        else:
            obs = self._noisy(self._observation(s))
        # The object's position in the wrist frame is a sensor (see the observation).
        k = 2 * self._k3
        rel, z = self._sd[k : k + 3].copy(), d.xpos[scene.object_body, 2]
        if self._released and not unstable:
            self._rel_traj.append(rel)
            self._z_traj.append(z)
            slide = rel - self._rel_traj[0]
            self._max_slide = max(self._max_slide, math.sqrt(slide @ slide))
            self._lift = z - self._z_traj[0]
            if self.protocol.name == "dgrasp" and s.lift > 0.05:
                self._touched_table |= self._object_touches_table()
        terminated = unstable or s.done or self._max_slide > self.slide_threshold
        if self.protocol.name == "dgrasp":
            terminated |= self._touched_table
        if terminated:
            if self._rel_traj:
                self._verdict = judge_lift(
                    self._rel_traj,
                    self._z_traj,
                    slide_threshold=self.slide_threshold,
                    min_lift=0.5 * self.protocol.lift_height
                    if self.protocol.name == "semgrasp"
                    else -np.inf,
                    unstable=unstable,
                    touched_table=self._touched_table,
                )
            else:
                failure = "unstable" if unstable else "not lifted"
                self._verdict = LiftVerdict(False, float(self._max_slide), 0.0, failure)

        terms = self._reward_terms(obs, terminated)
        reward = float(sum(terms.values()))
        success = bool(terminated and self._verdict is not None and self._verdict.success)
        info = terms  # the reward_* terms, then the rest
        info["is_success"] = success
        info["max_slide_m"] = float(self._max_slide)
        info["lift_m"] = float(self._lift)
        info["phase"] = self._phase_names[s.phase]
        info["grasp_id"] = self._grasp_id
        if terminated:
            info["failure"] = self._verdict.failure
            info["verdict"] = self._verdict
            info["formation_error_m"] = float(self._formation_error)
        if self.render_mode == "human":
            self.render()
        return obs, reward, bool(terminated), False, info

    # ------------------------------------------------------------------ randomisation
    def _draw_physics(self, rand: DomainRandomization) -> None:
        """Set this episode's hand friction, object mass and finger gains: the scene's
        nominal values times factors drawn from the ranges."""
        scene, m = self._scene, self._scene.model
        key = id(scene)
        fingers = np.arange(6, m.nu)  # ctrl layout of both hands: 6 wrist actuators first
        if key not in self._nominal:
            self._nominal[key] = (
                m.geom_friction[scene.hand_geoms, 0].copy(),
                float(m.body_mass[scene.object_body]),
                m.body_inertia[scene.object_body].copy(),
                m.actuator_gainprm[fingers, 0].copy(),
                m.actuator_biasprm[fingers, 1].copy(),
            )
        friction, mass, inertia, gain, bias = self._nominal[key]
        rng = self.np_random
        f, w, k = (rng.uniform(*r) for r in (rand.hand_friction, rand.object_mass,
                                              rand.finger_gain))  # fmt: skip
        m.geom_friction[scene.hand_geoms, 0] = friction * f
        m.body_mass[scene.object_body] = mass * w
        m.body_inertia[scene.object_body] = inertia * w
        m.actuator_gainprm[fingers, 0] = gain * k
        m.actuator_biasprm[fingers, 1] = bias * k
        # The constants MuJoCo derives from masses (the constraints' inverse weights, which
        # set their softness) follow the new mass; stale, a lighter object can blow up.
        mujoco.mj_setConst(m, scene.data)
        m.site_sameframe[scene.goal_sites] = 0  # they move each reset (see build_scene)

    def _yawed(self, placed: Placement, yaw: float) -> Placement:
        """``placed`` with object and hand turned by ``yaw`` (rad) about the vertical through
        the object's origin: the object's rotation, the wrist of the reference and of the
        open hand, and the wrist target. The finger joints, press, goal keypoints (object
        frame) and reference contacts do not change."""
        c, s = math.cos(yaw), math.sin(yaw)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        t, R = placed.t, Rz @ placed.R
        # Both hands' wrists: slides along the world axes, then hinges X, Y, Z (intrinsic
        # Euler angles); the wrist body sits at the slides plus an offset that turns with
        # the hinges, found by posing the turned hinges at zero slides.
        ref = placed.reference.qpos.copy()
        ref[3:6] = wrist_qpos(Rz @ euler_xyz_to_matrix(ref[3:6]), np.zeros(3))[3:6]
        ref[:3] = 0.0
        offset = _pose_at(self._scene, ref, R, t)[1]
        ref[:3] = t + Rz @ (placed.wrist_position - t) - offset
        wrist_rot, wrist_pos, _ = _pose_at(self._scene, ref, R, t)
        opened = placed.open_qpos.copy()
        opened[:6] = ref[:6]
        return placed._replace(
            R=R,
            reference=HandReference(ref, placed.reference.residual_m),
            open_qpos=opened,
            wrist_rotation=wrist_rot,
            wrist_position=wrist_pos,
        )

    def _perturbed(self, placed: Placement, rand: DomainRandomization) -> Placement:
        """``placed`` with its reference moved (see ``DomainRandomization``): the wrist,
        the finger joints (clipped to their ranges; coupled joints follow), and what is
        derived from the reference pose (the goal keypoints, the wrist target, the open
        hand's wrist)."""
        scene, m, d = self._scene, self._scene.model, self._scene.data
        rng = self.np_random
        q = placed.reference.qpos.copy()
        q[:3] += rng.uniform(-rand.reference_wrist_m, rand.reference_wrist_m, 3)
        q[3:6] += rng.uniform(-rand.reference_wrist_rad, rand.reference_wrist_rad, 3)
        q[6:] += rng.uniform(-rand.reference_joint_rad, rand.reference_joint_rad, len(q) - 6)
        lo, hi = _hand_joint_range(scene)[6:].T
        q[6:] = np.clip(q[6:], lo, hi)
        for driver, (follower, ratio) in self.hand.coupled.items():
            q[follower] = ratio * q[driver]
        opened = placed.open_qpos.copy()
        opened[:6] = q[:6]
        mujoco.mj_resetData(m, d)
        wrist_rot, wrist_pos, goal = _pose_at(scene, q, placed.R, placed.t)
        return placed._replace(
            reference=HandReference(q, placed.reference.residual_m),
            open_qpos=opened,
            goal_keypoints=goal,
            wrist_rotation=wrist_rot,
            wrist_position=wrist_pos,
        )

    def _noisy(self, obs: NDArray[np.float64]) -> NDArray[np.float64]:
        """``obs`` with the observation noise (not on the contact flags and what follows
        them: the phase, its progress, the time and the opt-in groups)."""
        rand = self.randomization
        if rand is None or not rand.observation_noise:
            return obs
        end = self._slices.contacts.start
        obs[:end] += self.np_random.normal(0.0, rand.observation_noise, end)
        return obs

    # ------------------------------------------------------------------ sensing
    def _object_touches_table(self) -> bool:
        d, scene = self._scene.data, self._scene
        n = d.ncon
        if not n:
            return False
        g = d.contact.geom[:n]
        obj = scene.is_object_geom
        return bool(
            np.any(
                (obj[g[:, 0]] & (g[:, 1] == scene.table_geom))
                | (obj[g[:, 1]] & (g[:, 0] == scene.table_geom))
            )
        )

    def _observation(self, s: Schedule) -> NDArray[np.float64]:
        # Filled slice by slice in place (see semgrasp_env.envs.observation for the layout);
        # sd follows semgrasp_env.envs.scene.SENSOR_PREFIX.
        sd, q, k3, L = self._sd, self._q, self._k3, self._slices
        obs = np.empty(self._obs_size)
        obs[L.finger_qpos] = q
        np.multiply(self._qd, 0.1, out=obs[L.finger_qvel])
        np.subtract(self._ref_fingers, q, out=obs[L.finger_error])
        kp_error = obs[L.keypoint_error]
        np.subtract(sd[k3 : 2 * k3], sd[:k3], out=kp_error)
        e = kp_error.reshape(-1, 3)
        self._kp_dist = float(np.sqrt(np.square(e).sum(axis=1)).sum()) / (k3 // 3)
        obs[L.object_to_target] = sd[2 * k3 : 2 * k3 + 18]  # object pose, velocity; target
        mujoco.mju_quat2Vel(obs[L.wrist_rot_error], sd[2 * k3 + 18 : 2 * k3 + 22], 1.0)
        # 1 where a link touches the object: its contact sensor counts the contacts.
        np.minimum(sd[2 * k3 + 22 : 2 * k3 + 22 + self._n_links], 1.0, out=obs[L.contacts])
        obs[L.phase] = self._phase_rows[s.phase]
        obs[L.phase_progress] = s.progress
        obs[L.time] = min(self._step_count * self.dt / self._duration, 1.0)
        if self._observe_forces:
            obs[L.reference_contacts] = self._ref_contacts > 0
            np.minimum(0.1 * self.link_forces(), 10.0, out=obs[L.contact_forces])
        if self._observe_action:
            obs[L.previous_action] = self._previous_action
        return obs

    def link_forces(self) -> NDArray[np.float64]:
        """The normal force each contact link presses on the object with (N; the sum over
        its contacts, from ``mujoco.mj_contactForce``), in the hand's link order.

        Computed once per step (the observation and :meth:`reward_impulse` both read it)
        and returned read-only.
        """
        if self._forces_at == self._step_count:
            return self._forces
        scene = self._scene
        m, d = scene.model, scene.data
        forces = np.zeros(self._n_links)
        geoms = d.contact.geom[: d.ncon]
        on_object = scene.is_object_geom[geoms]
        # The hand's geom of each hand-object contact, and its link (-1: not a link).
        link = scene.link_of_geom[np.where(on_object[:, 1], geoms[:, 0], geoms[:, 1])]
        force = np.zeros(6)
        for i in np.flatnonzero((on_object[:, 0] != on_object[:, 1]) & (link >= 0)):
            mujoco.mj_contactForce(m, d, int(i), force)
            forces[link[i]] += force[0]
        forces.flags.writeable = False
        self._forces, self._forces_at = forces, self._step_count
        return forces

    # ------------------------------------------------------------------ reward
    def _reward_terms(self, obs: NDArray, terminated: bool) -> dict[str, float]:
        """The reward terms by their ``info`` keys (``reward_<term>``); reward = their sum."""
        L = self._slices
        released = self._released
        return {
            "reward_keypoints": self.reward_keypoints(self._kp_dist),
            "reward_pose": self.reward_pose(obs[L.finger_error]),
            "reward_contact": self.reward_contact(obs[L.contacts]),
            "reward_object_velocity": self.reward_object_velocity(obs[L.object_linvel], released),
            "reward_lift": self.reward_lift(released),
            "reward_slide": self.reward_slide(released),
            "reward_success": self.reward_success(terminated),
            "reward_impulse": self.reward_impulse(),
        }

    def reward_keypoints(self, mean_distance: float) -> float:
        """exp(-mean keypoint distance (m) / 2 cm): tracking of the reference keypoints."""
        return self._weights["keypoints"] * math.exp(-mean_distance / 0.02)

    def reward_pose(self, finger_error: NDArray) -> float:
        """exp(-mean |finger angle error| / 0.2 rad): tracking of the reference pose."""
        mean = float(np.abs(finger_error).sum()) / len(finger_error)
        return self._weights["pose"] * math.exp(-mean / 0.2)

    def reward_contact(self, contacts: NDArray) -> float:
        """Share of the reference's contact links that touch the object."""
        n_wanted = self._n_ref_contacts
        if n_wanted == 0:
            return 0.0
        return self._weights["contact"] * float(contacts @ self._ref_contacts) / n_wanted

    def reward_object_velocity(self, object_linvel: NDArray, released: bool) -> float:
        """-|object velocity relative to the wrist| (m/s), once released."""
        if not released:
            return 0.0
        return -self._weights["object_velocity"] * math.sqrt(object_linvel @ object_linvel)

    def reward_lift(self, released: bool) -> float:
        """Lift progress: object rise / lift height, clipped to [0, 1], once released."""
        if not released or self.protocol.name != "semgrasp":
            return 0.0
        return self._weights["lift"] * min(max(self._lift / self.protocol.lift_height, 0.0), 1.0)

    def reward_slide(self, released: bool) -> float:
        """-(largest slide so far / slide threshold), once released."""
        if not released:
            return 0.0
        return -self._weights["slide"] * float(self._max_slide / self.slide_threshold)

    def reward_impulse(self) -> float:
        """D-Grasp's impulse reward: the normal force the reference's contact links press
        on the object with, in units of the object's weight, capped at
        :data:`IMPULSE_CAP_WEIGHTS` and scaled to [0, 1].

        Only the links in contact at the reference count (those the grasp says touch),
        so it rewards pressing with the given grasp, not closing other fingers onto the
        object.
        """
        weight = self._weights["impulse"]
        if weight == 0.0 or self._n_ref_contacts == 0:
            return 0.0
        m = self._scene.model
        total = float(self.link_forces() @ (self._ref_contacts > 0))
        object_weight = float(m.body_mass[self._scene.object_body]) * -float(m.opt.gravity[2])
        return weight * min(total / (IMPULSE_CAP_WEIGHTS * object_weight), 1.0)

    def reward_success(self, terminated: bool) -> float:
        """Bonus on the last step of a successful lift."""
        if not terminated or self._verdict is None or not self._verdict.success:
            return 0.0
        return self._weights["success"]

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                try:
                    self._renderer = mujoco.Renderer(self.model, self.height, self.width)
                except Exception as exc:
                    raise SemGraspError(
                        f"offscreen rendering failed ({exc}); without a display set "
                        "MUJOCO_GL=osmesa (CPU, Debian package libosmesa6) or MUJOCO_GL=egl "
                        "(GPU) before Python starts"
                    ) from exc
            self._renderer.update_scene(self.data, camera="grasp")
            return self._renderer.render()
        if self.render_mode == "human":
            if self._viewer is None:
                self._viewer = launch_viewer(self.model, self.data)  # checks the display
            self._viewer.sync()
        return None

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def close(self) -> None:
        self._close_renderer()


def _hand_joint_range(scene: LiftScene) -> NDArray[np.float64]:
    """(len(hand_qpos), 2) ranges of the hand's joints; (-inf, inf) where unlimited."""
    m = scene.model
    joints = m.dof_jntid[scene.hand_qvel]
    limited = m.jnt_limited[joints, None].astype(bool)
    return np.where(limited, m.jnt_range[joints], [-np.inf, np.inf])


def _pose_at(scene: LiftScene, hand_qpos: NDArray, R: NDArray, t: NDArray):
    """Pose the scene's data (kinematics) with the hand at ``hand_qpos`` and the object at
    rotation ``R`` and position ``t``; return the wrist body's world rotation (3, 3) and
    position (3,), and the hand's keypoint sites in the object frame (K, 3): the goal
    keypoints of a reference pose."""
    m, d = scene.model, scene.data
    d.qpos[scene.hand_qpos] = hand_qpos
    d.qpos[scene.object_qpos : scene.object_qpos + 3] = t
    d.qpos[scene.object_qpos + 3 : scene.object_qpos + 7] = _quat(R)
    mujoco.mj_kinematics(m, d)
    wrist_rot = d.xmat[scene.wrist_body].reshape(3, 3).copy()
    wrist_pos = d.xpos[scene.wrist_body].copy()
    return wrist_rot, wrist_pos, (d.site_xpos[scene.keypoint_sites] - t) @ R


def _quat(R: NDArray) -> NDArray[np.float64]:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])
