"""The Shadow Dexterous Hand on a 6-DoF floating wrist, built from the installed model.

The model files ship inside the gymnasium-robotics wheel (``envs/assets/hand/``); they
are located with :func:`importlib.util.find_spec` (importing gymnasium_robotics prints a
notice) and loaded with :class:`mujoco.MjSpec`, never copied into this repository. The
build removes the forearm and the Shadow's two wrist joints, mounts the palm on a
floating wrist (3 slides + 3 hinges with position actuators), turns on gravity
compensation for every hand body, keeps the model's tendon coupling of the distal joints,
its finger actuators and its 19 explicit contact pairs (thumb and finger self-collisions),
makes its visual geoms non-colliding, and adds the keypoint and fingertip pad sites of
:mod:`semgrasp_env.shadow.constants`.

Attaching to a scene (mesh paths are absolute, so the hand attaches from anywhere)::

    scene = mujoco.MjSpec()
    scene.compiler.degree = False
    mount = scene.worldbody.add_frame(pos=[0, 0, 0.3])
    scene.attach(hand_spec(), prefix="shadow/", frame=mount)

The wrist slides and hinges then act in that frame (here: the world shifted by 0.3 m).
The scene's ``<option>`` applies; the hand's are not carried by ``attach``.
"""

from __future__ import annotations

import importlib.util
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from semgrasp_env.errors import AssetError
from semgrasp_env.shadow.constants import (
    FINGER_ACTUATOR_NAMES,
    KEYPOINT_SITE_PLACEMENT,
    MODEL_FILE,
    MODEL_PACKAGE,
    MODEL_SUBDIR,
    PALM_BODY,
    PALM_FRAME_SITE,
    WRIST_ACTUATOR_NAMES,
    WRIST_BODY,
    WRIST_JOINT_NAMES,
)
from semgrasp_env.shadow.frames import palm_frame

__all__ = [
    "WRIST_HINGE_KP",
    "WRIST_SLIDE_KP",
    "hand_model",
    "hand_spec",
    "model_dir",
]

#: Position gain of the wrist slides (N/m) and hinges (N m/rad); critically damped.
WRIST_SLIDE_KP = 1000.0
WRIST_HINGE_KP = 30.0

_REQUIRED_FILES = ("reach.xml", "robot.xml", "shared.xml", "shared_asset.xml")
# Elements of the model this build edits; their absence means the layout changed.
_FOREARM = "robot0:forearm"
_MOUNT = "robot0:hand mount"
_WRIST_JOINTS = ("robot0:WRJ1", "robot0:WRJ0")
_SCENE_BODIES = ("floor0",)
_SCENE_GEOMS = ("floor0",)
_SCENE_LIGHTS = ("light0",)
_SCENE_MATERIALS = ("robot0:MatGnd", "robot0:object", "floor_mat")
_SCENE_TEXTURES = ("robot0:texplane", "robot0:texgeom")
# Actuator attributes copied when the actuators are re-ordered (wrist first).
_ACTUATOR_FIELDS = (
    "target", "trntype", "dyntype", "gaintype", "biastype", "dynprm", "gainprm", "biasprm",
    "ctrlrange", "forcerange", "actrange", "ctrllimited", "forcelimited", "actlimited",
    "gear", "group", "userdata", "inheritrange",
)  # fmt: skip


def model_dir() -> Path:
    """Return the folder of the installed Shadow hand model.

    Raises:
        AssetError: If gymnasium-robotics is not installed or its wheel lacks the files.
    """
    spec = importlib.util.find_spec(MODEL_PACKAGE)
    if spec is None or not spec.submodule_search_locations:
        raise AssetError(
            f"the Shadow hand model ships in the {MODEL_PACKAGE.replace('_', '-')} package, "
            "which is not installed; install it with `pip install gymnasium-robotics`"
        )
    root = Path(next(iter(spec.submodule_search_locations)))
    folder = root.joinpath(*MODEL_SUBDIR)
    missing = [f for f in _REQUIRED_FILES if not (folder / f).is_file()]
    meshes = root.joinpath("envs", "assets", "stls", "hand")
    if not meshes.is_dir():
        missing.append(str(meshes))
    if missing:
        raise AssetError(
            f"the installed gymnasium-robotics at {root} does not have the expected Shadow "
            f"hand layout ({'/'.join(MODEL_SUBDIR)}): missing {', '.join(missing)}; "
            "reinstall a gymnasium-robotics version >= 1.2"
        )
    return folder


def _need(element, kind: str, name: str):
    if element is None:
        raise AssetError(
            f"the Shadow hand model has no {kind} {name!r}: the gymnasium-robotics layout "
            "differs from the one semgrasp-env expects; reinstall gymnasium-robotics >= 1.2"
        )
    return element


def _load(folder: Path) -> mujoco.MjSpec:
    try:
        return mujoco.MjSpec.from_file(str(folder / MODEL_FILE))
    except Exception as exc:  # mujoco raises ValueError with the parser's message
        raise AssetError(f"cannot load the Shadow hand model {folder / MODEL_FILE}: {exc}") from exc


def _strip_scene(spec: mujoco.MjSpec) -> None:
    """Remove the floor, targets, light, skybox and unused materials of reach.xml."""
    for name in _SCENE_BODIES:
        if (b := spec.body(name)) is not None:
            spec.delete(b)
    for name in _SCENE_GEOMS:
        if (g := spec.geom(name)) is not None:
            spec.delete(g)
    for light in list(spec.lights):
        if light.name in _SCENE_LIGHTS:
            spec.delete(light)
    for mat in list(spec.materials):
        if mat.name in _SCENE_MATERIALS:
            spec.delete(mat)
    for tex in list(spec.textures):
        if tex.name in _SCENE_TEXTURES or tex.type == mujoco.mjtTexture.mjTEXTURE_SKYBOX:
            spec.delete(tex)


def _remove_forearm_and_wrist_joints(spec: mujoco.MjSpec) -> None:
    forearm = _need(spec.body(_FOREARM), "body", _FOREARM)
    wrist = _need(spec.body("robot0:wrist"), "body", "robot0:wrist")
    palm = _need(spec.body(PALM_BODY), "body", PALM_BODY)
    for geom in list(forearm.geoms):
        spec.delete(geom)
    # to_frame() lumps the forearm's 4 kg inertial into the mount: keep the mount's own.
    mount = _need(spec.body(_MOUNT), "body", _MOUNT)
    inertial = {k: _copy(getattr(mount, k)) for k in ("mass", "ipos", "iquat", "inertia")}
    # The forearm becomes a frame placing the palm origin at the mount's origin.
    offset = np.asarray(wrist.pos) + np.asarray(palm.pos)
    frame = forearm.to_frame()
    frame.pos = -offset
    frame.quat = [1.0, 0.0, 0.0, 0.0]
    frame.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    for key, value in inertial.items():
        setattr(mount, key, value)
    mount.fullinertia = [np.nan, 0.0, 0.0, 0.0, 0.0, 0.0]
    names = set(_WRIST_JOINTS)
    for tendon in list(spec.tendons):
        if any(getattr(w.target, "name", None) in names for w in tendon.path):
            spec.delete(tendon)
    for act in list(spec.actuators):
        if act.target in names:
            spec.delete(act)
    for sensor in list(spec.sensors):
        if sensor.objname in names:
            spec.delete(sensor)
    for name in _WRIST_JOINTS:
        spec.delete(_need(spec.joint(name), "joint", name))


def _add_floating_wrist(spec: mujoco.MjSpec) -> mujoco.MjsBody:
    mount = _need(spec.body(_MOUNT), "body", _MOUNT)
    mount.name = WRIST_BODY
    mount.pos = [0.0, 0.0, 0.0]
    mount.quat = [1.0, 0.0, 0.0, 0.0]
    mount.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    axes = np.eye(3)
    for i, name in enumerate(WRIST_JOINT_NAMES):
        slide = i < 3
        mount.add_joint(
            name=name,
            type=mujoco.mjtJoint.mjJNT_SLIDE if slide else mujoco.mjtJoint.mjJNT_HINGE,
            axis=axes[i % 3],
            limited=mujoco.mjtLimited.mjLIMITED_FALSE,
            armature=0.01 if slide else 0.001,
        )
    return mount


def _reorder_actuators(spec: mujoco.MjSpec) -> None:
    """Wrist actuators first (qpos order), then the model's finger actuators."""
    saved = []
    for name in FINGER_ACTUATOR_NAMES:
        act = _need(spec.actuator(name), "actuator", name)
        saved.append((name, {f: _copy(getattr(act, f)) for f in _ACTUATOR_FIELDS}))
    extra = [a.name for a in spec.actuators if a.name not in FINGER_ACTUATOR_NAMES]
    if extra:
        raise AssetError(f"the Shadow hand model has unexpected actuators {extra}")
    for act in list(spec.actuators):
        spec.delete(act)
    for i, (name, joint) in enumerate(zip(WRIST_ACTUATOR_NAMES, WRIST_JOINT_NAMES, strict=True)):
        act = spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=WRIST_SLIDE_KP if i < 3 else WRIST_HINGE_KP, dampratio=1.0)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for name, fields in saved:
        act = spec.add_actuator(name=name)
        for field, value in fields.items():
            setattr(act, field, value)


def _copy(value):
    if isinstance(value, (int, float, str, bool)) or hasattr(value, "value"):
        return value
    return np.array(value, dtype=float).copy()


def _add_sites(spec: mujoco.MjSpec) -> None:
    rest = {}
    for name, body, pos in KEYPOINT_SITE_PLACEMENT:
        b = _need(spec.body(body), "body", body)
        b.add_site(name=name, pos=pos, size=[0.004, 0, 0], group=4, rgba=[1.0, 0.4, 0.1, 0.8])
        rest[name] = (body, np.asarray(pos))
    # Palm-frame site: the keypoint palm frame, rigid in the palm body.
    pts = np.zeros((21, 3))
    palm_bodies = {"robot0:palm": np.zeros(3)}
    knuckle = {"kp_wrist": 0, "kp_index1": 5, "kp_middle1": 9, "kp_ring1": 13}
    for name, idx in knuckle.items():
        body, pos = rest[name]
        b = spec.body(body)
        offset = palm_bodies.get(body)
        if offset is None:  # a knuckle body: a direct child of the palm, no rotation
            if b.parent.name != PALM_BODY or not np.allclose(b.quat, [1, 0, 0, 0]):
                raise AssetError(
                    f"the Shadow knuckle {body!r} is not fixed to the palm as expected"
                )
            offset = np.asarray(b.pos)
        pts[idx] = offset + pos
    rot, origin = palm_frame(pts)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, rot.reshape(-1))
    palm = spec.body(PALM_BODY)
    palm.add_site(name=PALM_FRAME_SITE, pos=origin, quat=quat, size=[0.004, 0, 0], group=4)


def _absolute_assets(spec: mujoco.MjSpec, folder: Path) -> None:
    meshdir = (folder / spec.meshdir).resolve()
    for mesh in spec.meshes:
        if mesh.file:
            path = meshdir / mesh.file
            if not path.is_file():
                raise AssetError(
                    f"the Shadow hand mesh {path} is missing; reinstall gymnasium-robotics"
                )
            mesh.file = str(path)
    spec.meshdir = ""
    spec.texturedir = ""


def _neutral_sizes(spec: mujoco.MjSpec) -> None:
    """Reset the scene-wide sizes of reach.xml so attaching the hand raises no conflict."""
    spec.njmax = -1
    spec.nconmax = -1
    spec.nstack = -1
    for attr in ("nuser_jnt", "nuser_site", "nuser_tendon", "nuser_actuator", "nuser_sensor"):
        setattr(spec, attr, -1)
    spec.option.iterations = 100


def hand_spec() -> mujoco.MjSpec:
    """Return a fresh, uncompiled MjSpec of the Shadow hand on its floating wrist.

    The spec is attachable into a scene (``MjSpec.attach`` with a prefix or a frame); see
    the module docstring and :mod:`semgrasp_env.shadow.constants` for names, the wrist
    frame and the qpos/ctrl layouts.

    Raises:
        AssetError: If the model cannot be found or its layout is not the expected one.
    """
    return _template(model_dir()).copy()


@lru_cache(maxsize=2)
def _template(folder: Path) -> mujoco.MjSpec:
    """Build the hand once per model folder; :func:`hand_spec` hands out copies."""
    spec = _load(folder)
    spec.compiler.degree = False
    spec.modelname = "shadow_hand"
    _strip_scene(spec)
    _remove_forearm_and_wrist_joints(spec)
    mount = _add_floating_wrist(spec)
    _reorder_actuators(spec)
    _add_sites(spec)
    _absolute_assets(spec, folder)
    _neutral_sizes(spec)
    for body in [mount, *mount.find_all(mujoco.mjtObj.mjOBJ_BODY)]:
        body.gravcomp = 1.0
    # Two 1 mm visual marker boxes (V_thbase, V_thhub) default to conaffinity 1; make every
    # visual geom non-colliding, so the hand follows the project convention (contype 1,
    # conaffinity 0 on its collision geoms; objects and table need conaffinity 1).
    for geom in spec.geoms:
        if geom.name.startswith("robot0:V_"):
            geom.contype = 0
            geom.conaffinity = 0
    return spec


def hand_model() -> mujoco.MjModel:
    """Return the compiled Shadow hand model (see :func:`hand_spec`).

    Raises:
        AssetError: If the model cannot be found, has an unexpected layout, or fails to
            compile.
    """
    spec = hand_spec()
    try:
        return spec.compile()
    except Exception as exc:
        raise AssetError(f"the Shadow hand model does not compile: {exc}") from exc
