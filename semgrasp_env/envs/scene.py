"""The lift scene: a table, one object held by a weld until release, and one hand.

Bodies: ``table`` (mocap, :func:`semgrasp_env.scene.add_table`; its top at z = 0, it drops
away in the D-Grasp protocol),
``object_holder`` (mocap) welded to the free body ``object`` until the release, and the
hand attached under the prefix of its :class:`~semgrasp_env.envs.hands.LiftHand`. A camera
``grasp`` tracks the object. The object body carries one ``goal_k`` site per hand keypoint
(moved to the reference keypoints at each reset) and the mocap body ``wrist_target`` follows
the scripted wrist target; frame sensors read both relative to the wrist.
Collision convention: table and object hulls contype=1, conaffinity=1; hand geoms
contype=1, conaffinity=0 (they touch those, never each other).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from semgrasp_env import objects
from semgrasp_env.envs.hands import LiftHand
from semgrasp_env.envs.physics import PhysicsConfig
from semgrasp_env.errors import AssetError
from semgrasp_env.scene import add_table

__all__ = ["SENSOR_PREFIX", "LiftScene", "build_scene"]

#: Prefix of the observation sensors the scene adds. In sensordata order, each relative to
#: the wrist body's frame
#: and expressed in it (K keypoints): hand keypoint sites (3K), goal keypoint sites carried
#: by the object (3K), object origin (3), object x and y axes (3 + 3), object linear and
#: angular velocity relative to the wrist (3 + 3), wrist target position (3) and
#: orientation (quaternion, 4); then, per contact link of the hand (L), the number of its
#: contacts with the object. MuJoCo computes them in C at every step.
SENSOR_PREFIX = "obs/"


@dataclass
class LiftScene:
    """A compiled lift scene and the indices the environment reads every step."""

    model: mujoco.MjModel
    data: mujoco.MjData
    hand_qpos: np.ndarray  # qpos addresses of the hand's joints, in the hand's order
    hand_qvel: np.ndarray  # dof addresses of the hand's joints
    object_body: int
    object_qpos: int  # address of the object's free joint (7 qpos)
    object_qvel: int  # its 6 dofs
    object_geoms: np.ndarray  # collision geoms of the object
    hand_geoms: np.ndarray
    table_geom: int
    weld: int
    holder_mocap: int
    table_mocap: int
    wrist_body: int
    keypoint_sites: np.ndarray
    link_of_geom: np.ndarray  # (ngeom,) index into the hand's link_bodies, or -1
    is_object_geom: np.ndarray  # (ngeom,) bool
    ctrl_lo: np.ndarray  # (nu,) lower control bound (-inf where unlimited)
    ctrl_hi: np.ndarray
    goal_sites: np.ndarray  # the goal keypoint sites on the object body
    target_mocap: int  # the nominal wrist target (a mocap body the sensors read)
    sensors: slice  # this scene's observation sensors in sensordata (see SENSOR_PREFIX)
    finger_qpos: slice  # qpos of the hand's finger joints (hand_qpos[6:], contiguous)
    finger_qvel: slice  # their dofs (hand_qvel[6:])
    unstable_warnings: tuple[int, ...] = (
        int(mujoco.mjtWarning.mjWARN_BADQACC),
        int(mujoco.mjtWarning.mjWARN_BADQVEL),
        int(mujoco.mjtWarning.mjWARN_BADQPOS),
    )

    def warning_count(self, data: mujoco.MjData | None = None) -> int:
        """Number of instability warnings MuJoCo raised so far on ``data`` (default: the
        scene's own data; another MjData of the same model, e.g. a probe's, works too)."""
        n = (self.data if data is None else data).warning.number  # a view of the counters
        a, b, c = self.unstable_warnings
        return int(n[a] + n[b] + n[c])


def build_scene(
    hand: LiftHand,
    asset: objects.ObjectAsset,
    physics: PhysicsConfig,
    *,
    friction: float | None = None,
) -> LiftScene:
    """Build and compile the lift scene for one object and one hand.

    Args:
        hand: The hand to attach.
        asset: The object (its hulls collide, its mesh is visual only).
        physics: MuJoCo options.
        friction: Sliding friction of the object's hulls; None keeps the object's own.
    """
    spec = mujoco.MjSpec()
    spec.modelname = f"lift_{hand.name}_{asset.name}"
    spec.compiler.degree = False
    physics.apply(spec)
    world = spec.worldbody
    world.add_light(
        name="top",
        pos=[0.0, 0.0, 1.5],
        dir=[0.0, 0.0, -1.0],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
    )

    add_table(spec, top_z=0.0, friction=(physics.table_friction, 0.005, 0.0001), mocap=True)
    world.add_body(name="object_holder", mocap=True)
    objects.add_to_spec(spec, asset, name="object")
    weld = spec.add_equality(
        name="object_hold",
        type=mujoco.mjtEq.mjEQ_WELD,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1="object",
        name2="object_holder",
    )
    # anchor (3), relative pose (pos 3, quat 4), torque scale, unused: object frame = holder.
    weld.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0], dtype=float)
    weld.solref = list(physics.weld_solref)
    hand_spec = hand.spec()
    physics.apply(hand_spec)  # attached specs keep no options; matching them avoids conflicts
    spec.attach(hand_spec, prefix=hand.prefix, frame=world.add_frame())
    world.add_body(name="wrist_target", mocap=True)
    obj = spec.body("object")
    for k in range(len(hand.keypoint_sites)):
        obj.add_site(name=f"goal_{k}", size=[0.003, 0, 0], rgba=[0.1, 0.8, 0.2, 1], group=5)
    _add_observation_sensors(spec, hand)
    world.add_camera(
        name="grasp",
        pos=[0.28, -0.28, 0.22],
        mode=mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODY,
        targetbody="object",
    )
    model = spec.compile()
    data = mujoco.MjData(model)

    pre = hand.prefix
    hand_joints = [j for j in range(model.njnt) if model.joint(j).name.startswith(pre)]
    obj_body = model.body("object").id
    obj_joint = model.body_jntadr[obj_body]
    geom_body = model.geom_bodyid
    collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    object_geoms = np.flatnonzero((geom_body == obj_body) & collides)
    link_ids = [model.body(pre + b).id for b in hand.link_bodies]
    link_of_geom = np.full(model.ngeom, -1, dtype=int)
    for i, b in enumerate(link_ids):
        link_of_geom[(geom_body == b) & collides] = i
    hand_bodies = [b for b in range(model.nbody) if model.body(b).name.startswith(pre)]
    hand_geoms = np.flatnonzero(np.isin(geom_body, hand_bodies) & collides)
    is_object_geom = np.zeros(model.ngeom, dtype=bool)
    is_object_geom[object_geoms] = True
    if friction is not None:
        model.geom_friction[object_geoms, 0] = friction
    goal_sites = np.array([model.site(f"goal_{k}").id for k in range(len(hand.keypoint_sites))])
    # Moved at every reset: MuJoCo must not take them for copies of the body frame.
    model.site_sameframe[goal_sites] = 0
    first = model.sensor(SENSOR_PREFIX + "kp_0")
    last = model.sensor(f"{SENSOR_PREFIX}contact_{len(hand.link_bodies) - 1}")
    sensors = slice(int(first.adr[0]), int(last.adr[0] + last.dim[0]))
    limited = model.actuator_ctrllimited.astype(bool)
    ctrl_lo = np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf)
    ctrl_hi = np.where(limited, model.actuator_ctrlrange[:, 1], np.inf)
    hand_qpos = np.array([model.jnt_qposadr[j] for j in hand_joints])
    hand_qvel = np.array([model.jnt_dofadr[j] for j in hand_joints])
    return LiftScene(
        model=model,
        data=data,
        hand_qpos=hand_qpos,
        hand_qvel=hand_qvel,
        object_body=obj_body,
        object_qpos=int(model.jnt_qposadr[obj_joint]),
        object_qvel=int(model.jnt_dofadr[obj_joint]),
        object_geoms=object_geoms,
        hand_geoms=hand_geoms,
        table_geom=model.geom("table_top").id,
        weld=model.equality("object_hold").id,
        holder_mocap=int(model.body_mocapid[model.body("object_holder").id]),
        table_mocap=int(model.body_mocapid[model.body("table").id]),
        wrist_body=model.body(pre + hand.wrist_body).id,
        keypoint_sites=np.array([model.site(pre + s).id for s in hand.keypoint_sites]),
        link_of_geom=link_of_geom,
        is_object_geom=is_object_geom,
        ctrl_lo=ctrl_lo,
        ctrl_hi=ctrl_hi,
        goal_sites=goal_sites,
        target_mocap=int(model.body_mocapid[model.body("wrist_target").id]),
        sensors=sensors,
        finger_qpos=_run(hand_qpos[6:]),
        finger_qvel=_run(hand_qvel[6:]),
    )


def _run(addresses: np.ndarray) -> slice:
    """The slice of consecutive addresses (the hand's 1-DoF joints are one subtree)."""
    start = int(addresses[0])
    if not np.array_equal(addresses, np.arange(start, start + len(addresses))):
        raise AssetError(f"the hand's joint addresses are not consecutive: {addresses}")
    return slice(start, start + len(addresses))


def _add_observation_sensors(spec: mujoco.MjSpec, hand: LiftHand) -> None:
    """Frame sensors relative to (and expressed in) the wrist frame, then one contact sensor
    per hand link against the object; see SENSOR_PREFIX."""
    S, Obj = mujoco.mjtSensor, mujoco.mjtObj
    wrist = hand.prefix + hand.wrist_body

    def add(name, kind, objtype, objname):
        spec.add_sensor(name=SENSOR_PREFIX + name, type=kind, objtype=objtype, objname=objname,
                        reftype=Obj.mjOBJ_XBODY, refname=wrist)  # fmt: skip

    for k, site in enumerate(hand.keypoint_sites):
        add(f"kp_{k}", S.mjSENS_FRAMEPOS, Obj.mjOBJ_SITE, hand.prefix + site)
    for k in range(len(hand.keypoint_sites)):
        add(f"goal_{k}", S.mjSENS_FRAMEPOS, Obj.mjOBJ_SITE, f"goal_{k}")
    add("object_pos", S.mjSENS_FRAMEPOS, Obj.mjOBJ_XBODY, "object")
    add("object_xaxis", S.mjSENS_FRAMEXAXIS, Obj.mjOBJ_XBODY, "object")
    add("object_yaxis", S.mjSENS_FRAMEYAXIS, Obj.mjOBJ_XBODY, "object")
    add("object_linvel", S.mjSENS_FRAMELINVEL, Obj.mjOBJ_XBODY, "object")
    add("object_angvel", S.mjSENS_FRAMEANGVEL, Obj.mjOBJ_XBODY, "object")
    add("target_pos", S.mjSENS_FRAMEPOS, Obj.mjOBJ_XBODY, "wrist_target")
    add("target_quat", S.mjSENS_FRAMEQUAT, Obj.mjOBJ_XBODY, "wrist_target")
    found = 1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)
    for i, body in enumerate(hand.link_bodies):
        spec.add_sensor(
            name=f"{SENSOR_PREFIX}contact_{i}",
            type=S.mjSENS_CONTACT,
            objtype=Obj.mjOBJ_BODY,
            objname=hand.prefix + body,
            reftype=Obj.mjOBJ_BODY,
            refname="object",
            intprm=[found, 0, 1],  # data "found" (number of matching contacts), no reduce, 1
        )
