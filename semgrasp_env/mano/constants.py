"""Constants of the MANO hand and of the MANO-like MuJoCo hand built from it.

Conventions (see ``shared/DESIGN.md``): right hand, mean shape, ``flat_hand_mean=True``,
metres and radians. MANO joint order: 0 wrist, 1-3 index, 4-6 middle, 7-9 pinky,
10-12 ring, 13-15 thumb. Keypoint order (21, manopth/OpenPose): wrist, thumb1-3, thumb tip,
index1-3, index tip, middle1-3, middle tip, ring1-3, ring tip, pinky1-3, pinky tip.

MuJoCo hand ``qpos`` layout (nq = nv = nu = 51, actuators in the same order)::

    [0:3]   wrist_tx, wrist_ty, wrist_tz   slides: MANO ``transl`` (world axes)
    [3:6]   wrist_rx, wrist_ry, wrist_rz   hinges about J_0: intrinsic XYZ Euler of global_orient
    [6:51]  <joint>_x, _y, _z for MANO joints 1..15 in MANO order: intrinsic XYZ Euler of
            Rodrigues(hand_pose[j])
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "FINGERS",
    "FINGERTIP_OFFSET_LOCAL_M",
    "HAND_JOINT_NAMES",
    "JOINT_NAMES",
    "JOINT_RANGES",
    "KEYPOINT_NAMES",
    "KEYPOINT_SITES",
    "KEYPOINT_TO_JOINT",
    "NQ",
    "PARENTS",
    "REST_JOINTS",
    "TIP_KEYPOINTS",
    "TIP_PARENT_JOINT",
    "WRIST_JOINT_NAMES",
]

#: Rest joint positions of the mean-shape right MANO hand (16, 3), metres, MANO frame.
REST_JOINTS = np.array(
    [
        [0.09566994, 0.00638343, 0.0061863],
        [0.00757268, 0.00118307, 0.0268723],
        [-0.02510622, 0.00519243, 0.02908936],
        [-0.04726213, 0.003894, 0.02897524],
        [0.00100949, 0.00490447, 0.00282876],
        [-0.03017318, 0.00676579, -0.00276574],
        [-0.05307782, 0.00551369, -0.00671026],
        [0.02688296, -0.0035569, -0.03702303],
        [0.00986855, -0.00349507, -0.04952181],
        [-0.00599835, -0.00418623, -0.05985371],
        [0.01393437, 0.00242601, -0.02048689],
        [-0.0143799, 0.00449301, -0.02558542],
        [-0.03790042, 0.0028049, -0.03321924],
        [0.07158022, -0.00913891, 0.03199915],
        [0.05194698, -0.00824762, 0.0556987],
        [0.02972924, -0.01368059, 0.07022282],
    ]
)
REST_JOINTS.flags.writeable = False

#: MANO kinematic tree: parent of each of the 16 joints (-1 for the wrist).
PARENTS = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14)

#: Names of the 16 MANO joints in MANO order (also the MuJoCo body names).
JOINT_NAMES = (
    "palm",
    "index1", "index2", "index3",
    "middle1", "middle2", "middle3",
    "pinky1", "pinky2", "pinky3",
    "ring1", "ring2", "ring3",
    "thumb1", "thumb2", "thumb3",
)  # fmt: skip

#: Finger names in keypoint order.
FINGERS = ("thumb", "index", "middle", "ring", "pinky")

#: The last MANO joint of each finger (keypoint order), whose frame carries the tip.
TIP_PARENT_JOINT = {"thumb": 15, "index": 3, "middle": 6, "ring": 12, "pinky": 9}

#: Fingertip keypoints in the frame of their finger's last joint (metres; at rest that
#: frame has the MANO frame's axes): MANO's own fingertips, the mean-shape mesh vertices
#: that DexYCB, OakInk, SemGrasp and manopth use as tips (thumb 745, index 317, middle
#: 444, ring 556, pinky 673), which sit on the skin at the end of each finger. Read off
#: D-Grasp's mean-shape MANO model (its DexYCB labels carry these points rigidly in the
#: distal joint frames: the same offset in all 376 labels to 1e-7 m). They lie 38.2, 23.6,
#: 31.7, 30.5 and 22.8 mm beyond the last joint, not only along the bone.
FINGERTIP_OFFSET_LOCAL_M = {
    "thumb": (-0.0315492, -0.0065266, 0.0204863),
    "index": (-0.0232627, 0.0007179, 0.0040493),
    "middle": (-0.0310300, -0.0014151, -0.0063715),
    "ring": (-0.0292042, 0.0037421, -0.0080899),
    "pinky": (-0.0195595, 0.0025908, -0.0114812),
}

#: Keypoint names in the 21-keypoint order.
KEYPOINT_NAMES = (
    "wrist",
    "thumb1", "thumb2", "thumb3", "thumb_tip",
    "index1", "index2", "index3", "index_tip",
    "middle1", "middle2", "middle3", "middle_tip",
    "ring1", "ring2", "ring3", "ring_tip",
    "pinky1", "pinky2", "pinky3", "pinky_tip",
)  # fmt: skip

#: MANO joint index of each keypoint, or -1 for a fingertip.
KEYPOINT_TO_JOINT = (0, 13, 14, 15, -1, 1, 2, 3, -1, 4, 5, 6, -1, 10, 11, 12, -1, 7, 8, 9, -1)

#: Keypoint indices of the fingertips (thumb, index, middle, ring, pinky).
TIP_KEYPOINTS = (4, 8, 12, 16, 20)

#: MuJoCo site name of each keypoint, in keypoint order.
KEYPOINT_SITES = tuple(f"kp_{name}" for name in KEYPOINT_NAMES)

#: Names of the six wrist DoF (3 slides, then 3 hinges turning about J_0).
WRIST_JOINT_NAMES = ("wrist_tx", "wrist_ty", "wrist_tz", "wrist_rx", "wrist_ry", "wrist_rz")

#: Names of the 45 finger hinges, MANO joints 1..15 x (x, y, z).
HAND_JOINT_NAMES = tuple(f"{j}_{a}" for j in JOINT_NAMES[1:] for a in "xyz")

#: Number of generalised coordinates of the MANO-like hand.
NQ = 51


def _deg(rows):
    return np.deg2rad(np.array(rows, dtype=float))


# Joint ranges (radians), per MANO joint 1..15, per hinge (x, y, z), shape (15, 3, 2).
# The hinge axes are the MANO frame's axes: the four fingers point along -x and the palm
# faces -y, so for them z is flexion (+ towards the palm), y is spread and x is twist.
# Source: clinical active range of motion (AAOS, "Joint Motion: Method of Measuring and
# Recording", 1965: MCP flexion 90 deg / hyperextension 20-45, PIP 100-110, DIP 80-90,
# abduction ~20-30) and the anatomical limits of mano_pybullet's HandModel20 (spread
# -20..20 to -40..20, flexion -10..90 at MCP, 0..100 at PIP/DIP), widened by 10-15 deg
# because MANO fits put some motion on the off-anatomical axes (the MANO frame is not
# each bone's frame); MCPs hyperextend to -40 deg. DIP joints extend passively to -30 deg
# when a pad is pressed (the distal joint "breaks" in a firm pinch). The thumb's bones run
# along (-x + z), so its flexion mixes x and z; its ranges are wide on both and allow
# opposition at the CMC.
# Real grasps (D-Grasp's 376 DexYCB training labels) go beyond the anatomical ranges only
# on the ring and little fingers, whose bones are the furthest from the MANO axes: their
# flexion shows as "twist" about x (little MCP down to -72 deg, PIP -62..44, DIP -36..-2;
# ring PIP down to -37) and the little DIP extends to -37 deg. Those hinges span the data
# plus 10-13 deg, so that no label is clipped (the anatomical ranges clipped 79 % of them).
_FINGER = {
    "mcp": [(-25, 25), (-30, 30), (-40, 100)],
    "pip": [(-20, 20), (-20, 20), (-10, 115)],
    "dip": [(-20, 20), (-20, 20), (-30, 100)],
}
_RING = {
    "mcp": [(-35, 25), (-30, 30), (-40, 100)],
    "pip": [(-50, 20), (-20, 20), (-10, 115)],
    "dip": _FINGER["dip"],
}
_PINKY = {
    "mcp": [(-85, 25), (-40, 40), (-40, 100)],
    "pip": [(-75, 55), (-25, 20), (-10, 115)],
    "dip": [(-45, 20), (-20, 20), (-50, 100)],
}
_THUMB = {
    "cmc": [(-60, 90), (-60, 60), (-60, 90)],
    "mcp": [(-40, 80), (-40, 40), (-40, 80)],
    "ip": [(-40, 90), (-30, 30), (-40, 90)],
}
JOINT_RANGES = np.stack(
    [
        _deg(_FINGER["mcp"]), _deg(_FINGER["pip"]), _deg(_FINGER["dip"]),  # index
        _deg(_FINGER["mcp"]), _deg(_FINGER["pip"]), _deg(_FINGER["dip"]),  # middle
        _deg(_PINKY["mcp"]), _deg(_PINKY["pip"]), _deg(_PINKY["dip"]),  # pinky
        _deg(_RING["mcp"]), _deg(_RING["pip"]), _deg(_RING["dip"]),  # ring
        _deg(_THUMB["cmc"]), _deg(_THUMB["mcp"]), _deg(_THUMB["ip"]),  # thumb
    ]
)  # fmt: skip
JOINT_RANGES.flags.writeable = False
