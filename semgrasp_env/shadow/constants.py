"""Constants of the Shadow Dexterous Hand on a 6-DoF floating wrist.

The hand is the model that ships inside the gymnasium-robotics wheel
(``gymnasium_robotics/envs/assets/hand/``, OpenAI's Shadow hand). Element names are the
model's own (``robot0:`` prefix); the elements semgrasp-env adds (wrist joints and
actuators, fingertip pad sites, keypoint sites) have plain names. A scene that attaches the
hand with a prefix (``MjSpec.attach(hand_spec(), prefix="shadow/")``) prepends that prefix
to every name listed here.

Wrist frame (``WRIST_BODY``; the frame the floating wrist moves): its origin is the
Shadow's WRJ0 centre at the base of the palm (the point the MANO wrist keypoint maps to);
+z points from the wrist along the palm towards the fingers (the middle-finger knuckle is at
(0.011, 0, 0.099) m), +x is radial (towards the index finger and thumb), +y is dorsal (back
of the hand): the palm faces -y. At ``qpos = 0`` the hand stands upright, fingers up,
palm towards -y of its parent frame. The Shadow's own two wrist joints (WRJ1, WRJ0) and
its forearm are removed: the floating wrist subsumes them.

``qpos`` layout (nq = nv = 28)::

    [0:3]    wrist_tx, wrist_ty, wrist_tz   slides: origin of the wrist frame in the
                                             parent frame (world if attached there), m
    [3:6]    wrist_rx, wrist_ry, wrist_rz   hinges: intrinsic XYZ Euler angles of the
                                             wrist frame's rotation, rad (R = Rx Ry Rz)
    [6:10]   robot0:FFJ3, FFJ2, FFJ1, FFJ0   index (first) finger: spread, MCP, PIP, DIP
    [10:14]  robot0:MFJ3, MFJ2, MFJ1, MFJ0   middle finger
    [14:18]  robot0:RFJ3, RFJ2, RFJ1, RFJ0   ring finger
    [18:23]  robot0:LFJ4, LFJ3, LFJ2, LFJ1, LFJ0   little finger (J4: metacarpal cup)
    [23:28]  robot0:THJ4, THJ3, THJ2, THJ1, THJ0   thumb

``ctrl`` layout (nu = 24, position actuators): the six wrist actuators in qpos order,
then the model's 18 finger actuators (``ACTUATOR_NAMES``). The distal joints J0 of the
four fingers have no actuator: as in the model, a fixed tendon per finger
(``COUPLING_TENDONS``, length ``0.00705 J0 - 0.00805 J1`` limited to +-1 mm) makes J0
follow J1 (J0 = 1.142 J1 +- 0.142 rad).
"""

from __future__ import annotations

__all__ = [
    "ACTUATOR_NAMES",
    "COUPLED_JOINTS",
    "COUPLING_RANGE_M",
    "COUPLING_TENDONS",
    "FINGERS",
    "FINGERTIP_RADIUS_M",
    "FINGER_ACTUATOR_NAMES",
    "FINGER_JOINT_NAMES",
    "JOINT_NAMES",
    "KEYPOINT_SITES",
    "KEYPOINT_SITE_PLACEMENT",
    "MODEL_FILE",
    "MODEL_PACKAGE",
    "MODEL_SUBDIR",
    "NQ",
    "NU",
    "NV",
    "PAD_TO_TIP_M",
    "PALM_BODY",
    "PALM_FRAME_SITE",
    "TIP_BODIES",
    "TIP_SITES",
    "WRIST_ACTUATOR_NAMES",
    "WRIST_BODY",
    "WRIST_JOINT_NAMES",
]

#: The package whose wheel ships the model (located with importlib, never imported).
MODEL_PACKAGE = "gymnasium_robotics"
#: Folder of the hand model inside that package, and the scene file loaded from it.
MODEL_SUBDIR = ("envs", "assets", "hand")
MODEL_FILE = "reach.xml"

#: The floating body whose frame is the wrist frame (see the module docstring).
WRIST_BODY = "wrist_mount"
#: The Shadow's palm body (rigidly fixed to the wrist frame, same origin and axes).
PALM_BODY = "robot0:palm"
#: A site on the palm body whose frame is the keypoint palm frame (see
#: ``retarget.keypoint_map.palm_frame``): origin at the wrist keypoint, z towards the
#: middle knuckle, x radial (index minus ring knuckle), y = z x x (dorsal).
PALM_FRAME_SITE = "palm_frame"

#: Fingers in the MANO keypoint order (the Shadow calls the pinky the little finger, LF).
FINGERS = ("thumb", "index", "middle", "ring", "pinky")

#: The six floating-wrist joints (same names as the MANO-like hand's wrist).
WRIST_JOINT_NAMES = ("wrist_tx", "wrist_ty", "wrist_tz", "wrist_rx", "wrist_ry", "wrist_rz")
#: Their position actuators, in the same order.
WRIST_ACTUATOR_NAMES = tuple(f"A_{j}" for j in WRIST_JOINT_NAMES)

#: The 22 finger joints in qpos order.
FINGER_JOINT_NAMES = tuple(
    f"robot0:{j}"
    for j in (
        "FFJ3", "FFJ2", "FFJ1", "FFJ0",
        "MFJ3", "MFJ2", "MFJ1", "MFJ0",
        "RFJ3", "RFJ2", "RFJ1", "RFJ0",
        "LFJ4", "LFJ3", "LFJ2", "LFJ1", "LFJ0",
        "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
    )
)  # fmt: skip

#: Every joint in qpos order (nq = nv = 28: all joints are 1-DoF).
JOINT_NAMES = WRIST_JOINT_NAMES + FINGER_JOINT_NAMES
NQ = NV = len(JOINT_NAMES)

#: The model's 18 finger actuators (no actuator on the coupled J0 joints).
FINGER_ACTUATOR_NAMES = tuple(
    f"robot0:A_{j}"
    for j in (
        "FFJ3", "FFJ2", "FFJ1", "MFJ3", "MFJ2", "MFJ1", "RFJ3", "RFJ2", "RFJ1",
        "LFJ4", "LFJ3", "LFJ2", "LFJ1", "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
    )
)  # fmt: skip
#: Every actuator in ctrl order (nu = 24).
ACTUATOR_NAMES = WRIST_ACTUATOR_NAMES + FINGER_ACTUATOR_NAMES
NU = len(ACTUATOR_NAMES)

#: (distal J0, middle J1) joint pairs coupled by the model's tendons, fingers in order
#: index, middle, ring, little.
COUPLED_JOINTS = tuple((f"robot0:{f}J0", f"robot0:{f}J1") for f in ("FF", "MF", "RF", "LF"))
#: The fixed tendons that couple them (length 0.00705 J0 - 0.00805 J1, metres).
COUPLING_TENDONS = tuple(f"robot0:T_{f}J1c" for f in ("FF", "MF", "RF", "LF"))
#: The range the model gives those tendons' length, metres.
COUPLING_RANGE_M = (-0.001, 0.001)

#: Distal bodies in finger order (thumb, index, middle, ring, pinky).
TIP_BODIES = (
    "robot0:thdistal", "robot0:ffdistal", "robot0:mfdistal", "robot0:rfdistal",
    "robot0:lfdistal",
)  # fmt: skip
#: Fingertip pad sites in finger order: on the distal phalanx's axis under the centre of
#: its pad (the model's touch-sensor pad), i.e. inside the pad.
TIP_SITES = tuple(f"{f}_pad" for f in FINGERS)
#: Radius of each distal phalanx's collision capsule (the pad surface lies this far from
#: the pad site, towards the palm side), metres.
FINGERTIP_RADIUS_M = {
    "thumb": 0.00918, "index": 0.00705, "middle": 0.00705, "ring": 0.00705,
    "pinky": 0.00705,
}  # fmt: skip
#: How far the end of each distal collision capsule (the end of the fingertip) lies
#: beyond the pad site along the distal axis, metres, finger order: the thumb's capsule
#: ends 35.2 mm from its joint, the fingers' 31.05 mm; the pads are at 20 and 18 mm.
PAD_TO_TIP_M = (0.01518, 0.01305, 0.01305, 0.01305, 0.01305)

#: Shadow site matched to each of the 21 MANO keypoints, in keypoint order: joint centres
#: (``kp_<keypoint>``) and, for the five tips, the pad sites ``TIP_SITES``.
KEYPOINT_SITES = (
    "kp_wrist",
    "kp_thumb1", "kp_thumb2", "kp_thumb3", "thumb_pad",
    "kp_index1", "kp_index2", "kp_index3", "index_pad",
    "kp_middle1", "kp_middle2", "kp_middle3", "middle_pad",
    "kp_ring1", "kp_ring2", "kp_ring3", "ring_pad",
    "kp_pinky1", "kp_pinky2", "kp_pinky3", "pinky_pad",
)  # fmt: skip

#: Where each keypoint site sits: (site, body, position in the body frame in metres).
#: Joint sites are at the joint's centre (the Shadow's MCP joints J3/J2 and the thumb's
#: THJ4/THJ3 and THJ2/THJ1 pairs share a centre); pads are on the distal axis at the
#: height of the model's touch-sensor pad centre.
KEYPOINT_SITE_PLACEMENT = (
    ("kp_wrist", "robot0:palm", (0.0, 0.0, 0.0)),
    ("kp_thumb1", "robot0:thbase", (0.0, 0.0, 0.0)),
    ("kp_thumb2", "robot0:thhub", (0.0, 0.0, 0.0)),
    ("kp_thumb3", "robot0:thdistal", (0.0, 0.0, 0.0)),
    ("thumb_pad", "robot0:thdistal", (0.0, 0.0, 0.020)),
    ("kp_index1", "robot0:ffknuckle", (0.0, 0.0, 0.0)),
    ("kp_index2", "robot0:ffmiddle", (0.0, 0.0, 0.0)),
    ("kp_index3", "robot0:ffdistal", (0.0, 0.0, 0.0)),
    ("index_pad", "robot0:ffdistal", (0.0, 0.0, 0.018)),
    ("kp_middle1", "robot0:mfknuckle", (0.0, 0.0, 0.0)),
    ("kp_middle2", "robot0:mfmiddle", (0.0, 0.0, 0.0)),
    ("kp_middle3", "robot0:mfdistal", (0.0, 0.0, 0.0)),
    ("middle_pad", "robot0:mfdistal", (0.0, 0.0, 0.018)),
    ("kp_ring1", "robot0:rfknuckle", (0.0, 0.0, 0.0)),
    ("kp_ring2", "robot0:rfmiddle", (0.0, 0.0, 0.0)),
    ("kp_ring3", "robot0:rfdistal", (0.0, 0.0, 0.0)),
    ("ring_pad", "robot0:rfdistal", (0.0, 0.0, 0.018)),
    ("kp_pinky1", "robot0:lfknuckle", (0.0, 0.0, 0.0)),
    ("kp_pinky2", "robot0:lfmiddle", (0.0, 0.0, 0.0)),
    ("kp_pinky3", "robot0:lfdistal", (0.0, 0.0, 0.0)),
    ("pinky_pad", "robot0:lfdistal", (0.0, 0.0, 0.018)),
)
