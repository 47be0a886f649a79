"""The MANO-like MuJoCo hand, built with MjSpec from the MANO rest skeleton.

Bodies: ``palm`` at J_0 (6-DoF wrist: slides x, y, z along world axes, then hinges X, Y, Z
turning about J_0), then one body per MANO joint 1..15 at its rest joint, each with three
hinges X, Y, Z (intrinsic XYZ Euler angles of that joint's Rodrigues rotation). With the
hand at qpos from :func:`semgrasp_env.mano.pose.qpos`, body frames equal the MANO joint
frames G_i (translated by ``transl``), so the keypoint sites reproduce
:func:`semgrasp_env.mano.kinematics.keypoints`.

Collision geometry (contype=1, conaffinity=0: the hand touches objects and tables that
have conaffinity=1, never itself): a convex palm hull spanning the wrist, the thumb CMC and
the four MCP knuckles, ``PALM_PALMAR_M`` below and ``PALM_DORSAL_M`` above the joints; one
capsule per phalanx from its joint to the next joint (the distal capsule ends so its cap
touches the fingertip keypoint), radii in ``PHALANX_RADII_M``.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from semgrasp_env.errors import SemGraspError
from semgrasp_env.mano.constants import (
    HAND_JOINT_NAMES,
    JOINT_NAMES,
    JOINT_RANGES,
    KEYPOINT_NAMES,
    KEYPOINT_SITES,
    KEYPOINT_TO_JOINT,
    PARENTS,
    REST_JOINTS,
    TIP_PARENT_JOINT,
    WRIST_JOINT_NAMES,
)
from semgrasp_env.mano.kinematics import TIP_OFFSETS_LOCAL

__all__ = [
    "PALM_DORSAL_M",
    "PALM_PALMAR_M",
    "PHALANX_RADII_M",
    "ManoHandConfig",
    "hand_model",
    "hand_spec",
    "palm_hull_vertices",
]

#: Capsule radius of each phalanx body (MANO joints 1..15), metres: proximal, middle and
#: distal phalanx per finger, from adult finger widths (index ~18/16/14.5 mm wide).
PHALANX_RADII_M = {
    "index1": 0.0090, "index2": 0.0080, "index3": 0.0072,
    "middle1": 0.0092, "middle2": 0.0082, "middle3": 0.0074,
    "pinky1": 0.0078, "pinky2": 0.0070, "pinky3": 0.0064,
    "ring1": 0.0087, "ring2": 0.0078, "ring3": 0.0070,
    "thumb1": 0.0125, "thumb2": 0.0105, "thumb3": 0.0090,
}  # fmt: skip

#: Palm thickness below (palmar side, -y) and above (dorsal side, +y) the joints, metres.
PALM_PALMAR_M = 0.011
PALM_DORSAL_M = 0.009
#: Half-width of the wrist end of the palm and lateral margin beyond the index/pinky MCPs.
_WRIST_HALF_WIDTH_M = 0.027
_KNUCKLE_MARGIN_M = 0.007

#: Joint indices of each body's child, used to aim its capsule (tips handled separately).
_CHILD = {1: 2, 2: 3, 4: 5, 5: 6, 7: 8, 8: 9, 10: 11, 11: 12, 13: 14, 14: 15}


@dataclasses.dataclass(frozen=True)
class ManoHandConfig:
    """Physical parameters of the MANO-like hand.

    Attributes:
        finger_kp: Position gain of the finger hinges (N·m/rad).
        finger_force: Torque limits of the four fingers' hinges at the MCP, PIP and DIP
            joints (N·m; one number: the same at all three). Human strength: Purves & Berme
            (J Biomed Eng 1980) measured up to 1.0 N·m at the index MCP and 0.6 N·m at the
            PIP while subjects twisted a jar cap with ~100 N at the fingers; the DIP's
            0.35 N·m scales the PIP's by the shorter lever.
        thumb_force: Torque limits of the thumb's CMC, MCP and IP hinges (N·m), 1.5x the
            fingers' (the thumb opposes them all in a pinch).
        finger_armature: Armature of the finger hinges (kg·m²); keeps PD stable at dt 2 ms.
        wrist_kp: Position gain of the wrist slides (N/m).
        wrist_force: Force limit of the wrist slides (N).
        wrist_rot_kp: Position gain of the wrist hinges (N·m/rad).
        wrist_rot_force: Torque limit of the wrist hinges (N·m).
        wrist_armature: Armature of the wrist slides (kg) and hinges (kg·m²).
        dampratio: Damping ratio of every position actuator (1 = critical at qpos0).
        density: Density of the hand geometry (kg/m³), for mass and inertia.
        friction: Sliding, torsional and rolling friction of the hand geoms.
        condim: Contact dimensionality of the hand geoms (4 adds torsional friction).
        gravcomp: Compensate gravity on every hand body.
    """

    finger_kp: float = 15.0
    finger_force: float | tuple[float, float, float] = (1.0, 0.6, 0.35)
    thumb_force: tuple[float, float, float] = (1.5, 1.0, 0.6)
    finger_armature: float = 1e-3
    wrist_kp: float = 2000.0
    wrist_force: float = 200.0
    wrist_rot_kp: float = 40.0
    wrist_rot_force: float = 20.0
    wrist_armature: float = 1e-2
    dampratio: float = 1.0
    density: float = 1000.0
    friction: tuple[float, float, float] = (1.0, 0.01, 0.0001)
    condim: int = 4
    gravcomp: bool = True

    def __post_init__(self) -> None:
        for name in ("finger_force", "thumb_force"):
            value = getattr(self, name)
            try:
                triple = (value,) * 3 if np.ndim(value) == 0 else tuple(np.ravel(value))
            except Exception:  # not a number nor a sequence
                triple = ()
            if len(triple) != 3 or not all(
                isinstance(v, (int, float, np.floating, np.integer))
                and not isinstance(v, (bool, np.bool_))
                and np.isfinite(v)
                and v > 0
                for v in triple
            ):
                raise SemGraspError(
                    f"ManoHandConfig.{name} must be a positive number or 3 positive numbers "
                    f"(N·m), got {value!r}"
                )
            object.__setattr__(self, name, tuple(float(v) for v in triple))
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name in ("friction", "gravcomp", "condim", "finger_force", "thumb_force"):
                continue
            if not np.isfinite(value) or value <= 0:
                raise SemGraspError(
                    f"ManoHandConfig.{field.name} must be a positive finite number, got {value!r}"
                )
        if len(self.friction) != 3 or min(self.friction) < 0:
            raise SemGraspError(
                f"ManoHandConfig.friction must be 3 non-negative numbers, got {self.friction!r}"
            )
        if self.condim not in (1, 3, 4, 6):
            raise SemGraspError(f"ManoHandConfig.condim must be 1, 3, 4 or 6, got {self.condim}")


def palm_hull_vertices() -> np.ndarray:
    """Return the palm hull's points in the palm body frame (origin J_0), metres (K, 3)."""
    j = REST_JOINTS - REST_JOINTS[0]
    knuckles = {1: +_KNUCKLE_MARGIN_M, 4: 0.0, 10: 0.0, 7: -_KNUCKLE_MARGIN_M}
    points = []
    for idx, dz in knuckles.items():
        points.append(j[idx] + [0.0, 0.0, dz])
    points.append(j[13])
    wrist_z = j[0, 2] + np.array([-_WRIST_HALF_WIDTH_M, _WRIST_HALF_WIDTH_M])
    for z in wrist_z:
        points.append([0.0, 0.0, z])
    points = np.array(points)
    palmar = points - np.array([0.0, PALM_PALMAR_M, 0.0])
    dorsal = points + np.array([0.0, PALM_DORSAL_M, 0.0])
    return np.concatenate([palmar, dorsal])


def _add_position_actuator(spec, joint_name, kp, force, dampratio, ctrlrange=None):
    act = spec.add_actuator(name=joint_name, target=joint_name)
    act.trntype = mujoco.mjtTrn.mjTRN_JOINT
    act.set_to_position(kp=kp, dampratio=dampratio)
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-force, force]
    if ctrlrange is not None:
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = list(ctrlrange)
    else:
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return act


def hand_spec(config: ManoHandConfig | None = None) -> mujoco.MjSpec:
    """Return a new MjSpec of the MANO-like hand alone (attachable into scenes).

    The hand's qpos layout is documented in :mod:`semgrasp_env.mano.constants`.

    Args:
        config: Physical parameters; defaults to ``ManoHandConfig()``.
    """
    cfg = config or ManoHandConfig()
    spec = mujoco.MjSpec()
    spec.modelname = "mano_hand"
    spec.compiler.degree = False
    spec.compiler.autolimits = True

    spec.add_mesh(name="palm_hull", uservert=palm_hull_vertices().ravel().tolist())
    geom_kw = dict(
        contype=1,
        conaffinity=0,
        condim=cfg.condim,
        friction=list(cfg.friction),
        density=cfg.density,
        rgba=[0.85, 0.68, 0.58, 1.0],
    )
    site_kw = dict(size=[0.003, 0.0, 0.0], rgba=[0.1, 0.4, 0.9, 1.0], group=3)
    gravcomp = 1.0 if cfg.gravcomp else 0.0

    palm = spec.worldbody.add_body(name=JOINT_NAMES[0], pos=REST_JOINTS[0].tolist())
    palm.gravcomp = gravcomp
    for name, axis in zip(WRIST_JOINT_NAMES, np.eye(3).tolist() * 2, strict=True):
        jtype = mujoco.mjtJoint.mjJNT_SLIDE if name[-2] == "t" else mujoco.mjtJoint.mjJNT_HINGE
        palm.add_joint(name=name, type=jtype, axis=axis, armature=cfg.wrist_armature)
    palm.add_geom(name="palm", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="palm_hull", **geom_kw)
    palm.add_site(name=KEYPOINT_SITES[0], **site_kw)

    bodies = {0: palm}
    for i in range(1, 16):
        p = PARENTS[i]
        body = bodies[p].add_body(
            name=JOINT_NAMES[i], pos=(REST_JOINTS[i] - REST_JOINTS[p]).tolist()
        )
        body.gravcomp = gravcomp
        bodies[i] = body
        for axis_i, axis in enumerate("xyz"):
            lo, hi = JOINT_RANGES[i - 1, axis_i]
            body.add_joint(
                name=f"{JOINT_NAMES[i]}_{axis}",
                type=mujoco.mjtJoint.mjJNT_HINGE,
                axis=np.eye(3)[axis_i].tolist(),
                range=[float(lo), float(hi)],
                armature=cfg.finger_armature,
            )
        radius = PHALANX_RADII_M[JOINT_NAMES[i]]
        if i in _CHILD:
            end = REST_JOINTS[_CHILD[i]] - REST_JOINTS[i]
        else:
            tip = TIP_OFFSETS_LOCAL[_tip_index(i)]
            end = tip * (1.0 - radius / np.linalg.norm(tip))
        body.add_geom(
            name=f"{JOINT_NAMES[i]}_capsule",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0.0, 0.0, 0.0, *end.tolist()],
            size=[radius, 0.0, 0.0],
            **geom_kw,
        )

    for k, (site, j) in enumerate(zip(KEYPOINT_SITES, KEYPOINT_TO_JOINT, strict=True)):
        if k == 0:
            continue
        if j >= 0:
            bodies[j].add_site(name=site, **site_kw)
        else:
            finger = KEYPOINT_NAMES[k].removesuffix("_tip")
            last = TIP_PARENT_JOINT[finger]
            bodies[last].add_site(name=site, pos=TIP_OFFSETS_LOCAL[_tip_index(last)].tolist(),
                                  **site_kw)  # fmt: skip

    for name in WRIST_JOINT_NAMES[:3]:
        _add_position_actuator(spec, name, cfg.wrist_kp, cfg.wrist_force, cfg.dampratio)
    for name in WRIST_JOINT_NAMES[3:]:
        _add_position_actuator(spec, name, cfg.wrist_rot_kp, cfg.wrist_rot_force, cfg.dampratio)
    for k, (name, rng) in enumerate(zip(HAND_JOINT_NAMES, JOINT_RANGES.reshape(45, 2),
                                        strict=True)):  # fmt: skip
        joint = k // 3 + 1  # MANO joint 1..15; thumb 13..15
        level = (joint - 1) % 3  # MCP/CMC, PIP/MCP, DIP/IP
        force = (cfg.thumb_force if joint >= 13 else cfg.finger_force)[level]
        _add_position_actuator(spec, name, cfg.finger_kp, force, cfg.dampratio, rng)
    return spec


def _tip_index(last_joint: int) -> int:
    order = ("thumb", "index", "middle", "ring", "pinky")
    return [TIP_PARENT_JOINT[f] for f in order].index(last_joint)


def hand_model(config: ManoHandConfig | None = None) -> mujoco.MjModel:
    """Compile and return the MANO-like hand alone (see :func:`hand_spec`)."""
    return hand_spec(config).compile()
