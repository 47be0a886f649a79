"""Test inputs of the scoring tests: hand-designed MANO grasps around the bundled can.

The finger pose blends two hand-built grasp prototypes of ``retarget.samples`` (palmar:
fingers nearly flat; power: curled around a thin bar), per finger and thumb, the blend
picked on a grid so the tip ends one pad radius off the can without the finger entering
it. The wrist is placed in closed form: the palm faces the can's axis from a chosen side
and height, the knuckle line parallel to the axis (as a hand holds a bottle), the palm
centre ``standoff`` off the can's side. The scoring tests need real pipeline inputs, not
grasps that hold (the thumb's base, fixed by the wrist, still sinks into the can).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation
from semgrasp_env.retarget.samples import prototype_euler

from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.mano.constants import JOINT_RANGES, REST_JOINTS
from semgrasp_env.mano.kinematics import euler_to_rotvec, keypoints, palm_normal

CAN_RADIUS_M = 0.033

# (rows of the (15, 3) MANO angles, tip keypoint) per finger, thumb last.
_CHAINS = (
    (slice(0, 3), 8),
    (slice(3, 6), 12),
    (slice(6, 9), 20),
    (slice(9, 12), 16),
    (slice(12, 15), 4),
)
# Keypoint -> the tip keypoint of its finger (wrist: 0).
_OWNER = [0] + [tip for tip in (4, 8, 12, 16, 20) for _ in range(4)]


def _place(hand_pose, height_z, approach, standoff):
    kp0 = keypoints(np.zeros(3), np.zeros(3), hand_pose)
    centre0 = kp0[[0, 5, 9, 13, 17]].mean(axis=0)
    normal = palm_normal(kp0)
    fingers = kp0[9] - kp0[0]
    fingers -= normal * (fingers @ normal)
    fingers /= np.linalg.norm(fingers)
    # Hand frame (palm normal, finger direction, knuckle line) -> world (towards the axis,
    # around the can, along the axis).
    hand = np.stack([normal, fingers, np.cross(normal, fingers)], axis=1)
    side = np.array([np.cos(approach), np.sin(approach), 0.0])
    around = np.array([-np.sin(approach), np.cos(approach), 0.0])
    world = np.stack([-side, around, np.cross(-side, around)], axis=1)
    R = world @ hand.T
    centre = side * (CAN_RADIUS_M + standoff) + np.array([0.0, 0.0, height_z])
    transl = centre - REST_JOINTS[0] - R @ (centre0 - REST_JOINTS[0])
    return Rotation.from_matrix(R).as_rotvec(), transl


def can_grasp(
    gid: str,
    *,
    height_z: float = 0.0,
    approach: float = 0.0,
    standoff: float = 0.012,
    pad: float = 0.008,
    text: str | None = None,
) -> ReferenceGrasp:
    """A MANO grasp of the bundled "can" (radius 33 mm, height 122 mm, axis z).

    Args:
        gid: Grasp id.
        height_z: Height of the palm centre along the can's axis (m).
        approach: Side the hand comes from, angle about the axis (rad).
        standoff: Palm centre distance from the can's side (m).
        pad: Wanted fingertip distance from the can's axis beyond its radius (m).
        text: Instruction text.
    """
    palmar, power = prototype_euler("palmar"), prototype_euler("power")
    euler = palmar.copy()
    # The MCP joints, hence the wrist placement, do not depend on the finger angles: place
    # once, then pick each finger's (and the thumb's) blend on its own.
    go, transl = _place(euler_to_rotvec(euler).reshape(45), height_z, approach, standoff)
    for rows, tip in _CHAINS:
        best = None
        for t in np.linspace(-1.5, 1.2, 55):
            trial = euler.copy()
            blend = (1 - t) * palmar[rows] + t * power[rows]
            trial[rows] = np.clip(blend, JOINT_RANGES[rows, :, 0], JOINT_RANGES[rows, :, 1])
            kp = keypoints(go, transl, euler_to_rotvec(trial).reshape(45))
            radial = np.linalg.norm(kp[:, :2], axis=1)
            chain = [k for k in range(1, 21) if _OWNER[k] == tip]
            inside = np.clip(CAN_RADIUS_M + 0.008 - radial[chain], 0.0, None).sum()
            err = abs(radial[tip] - CAN_RADIUS_M - pad) + 10 * inside
            if best is None or err < best[0]:
                best = (err, trial)
        euler = best[1]
    hand_pose = euler_to_rotvec(euler).reshape(45)
    return ReferenceGrasp(
        id=gid,
        object="can",
        global_orient=go,
        transl=transl,
        hand_pose=hand_pose,
        text=text,
    )


def can_grasps(n: int) -> list[ReferenceGrasp]:
    """``n`` different grasps of the can (heights and approach sides spread)."""
    return [
        can_grasp(
            f"can{i}",
            height_z=0.02 * ((i % 3) - 1),
            approach=2 * np.pi * i / max(n, 1),
            text="hold the can" if i % 2 == 0 else "grab the can from the side",
        )
        for i in range(n)
    ]
