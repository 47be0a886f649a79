"""Test and benchmark inputs: natural MANO grasps and random Shadow poses.

Natural MANO grasps (:func:`natural_mano_grasps`) are built, not invented: six grasp
prototypes (power, spherical, pinch, tripod, lateral/key, palmar) set the four fingers'
MANO hinge angles (intrinsic XYZ Euler: x twist, y spread, z flexion towards the palm)
by hand inside ``semgrasp_env.mano.constants.JOINT_RANGES``; the thumb's nine angles are
were fitted once inside the thumb's ranges so that its tip lands where that grasp puts
it (e.g. the pinch: on the palmar side of the index tip, 17 mm away, one pad thickness per
finger; see ``_THUMB_DEG``). A sample blends two prototypes at a uniform random ratio,
adds 3 deg of noise per angle, clips to the ranges, and gets a uniform random global rotation and a
translation in [-0.1, 0.1] m per axis. The keypoints are exact MANO FK
(:func:`semgrasp_env.mano.keypoints`).

Random Shadow poses (:func:`random_shadow_poses`) draw every limited joint uniformly in
its range, then each distal J0 uniformly in the band its coupling tendon allows, with a
random wrist pose: the poses a real Shadow hand can take.
"""

from __future__ import annotations

from functools import cache

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from semgrasp_env.retarget.config import RetargetConfig
from semgrasp_env.retarget.coupling import coupling_from_model
from semgrasp_env.retarget.keypoint_map import keypoints_from_targets

from semgrasp_env.mano.constants import JOINT_RANGES
from semgrasp_env.mano.kinematics import euler_to_rotvec, keypoints

__all__ = [
    "GRASP_PROTOTYPES",
    "natural_mano_grasps",
    "prototype_euler",
    "random_shadow_poses",
    "shadow_keypoints",
    "thumb_target",
]

#: The prototypes, in the order :func:`prototype_euler` knows them.
GRASP_PROTOTYPES = ("power", "spherical", "pinch", "tripod", "lateral", "palmar")

# Finger hinge angles (deg): per prototype, per finger in MANO order (index, middle,
# pinky, ring), (MCP, PIP, DIP) flexion and the MCP spread.
_FINGERS_DEG = {
    #             index            middle           pinky            ring
    "power": ((55, 70, 40, 0), (58, 72, 42, 0), (60, 75, 40, -5), (60, 74, 42, -2)),
    "spherical": ((35, 45, 25, 10), (35, 45, 25, 0), (40, 45, 25, -15), (38, 45, 25, -7)),
    "pinch": ((40, 45, 20, 0), (50, 70, 40, 0), (55, 75, 40, -5), (52, 72, 40, -2)),
    "tripod": ((40, 45, 20, 5), (42, 45, 20, -3), (60, 80, 45, -5), (58, 78, 45, -3)),
    "lateral": ((70, 90, 50, 0), (75, 90, 50, 0), (80, 90, 50, -5), (78, 90, 50, -2)),
    "palmar": ((20, 30, 15, 5), (20, 30, 15, 0), (22, 30, 15, -10), (21, 30, 15, -5)),
}
# MANO joint index of each finger's MCP (index, middle, pinky, ring).
_MCP = (1, 4, 7, 10)
_THUMB = (13, 14, 15)


def _finger_euler(name: str) -> NDArray[np.float64]:
    e = np.zeros((15, 3))
    for mcp, (f_mcp, f_pip, f_dip, spread) in zip(_MCP, _FINGERS_DEG[name], strict=True):
        j = mcp - 1
        e[j] = np.deg2rad([0.0, spread, f_mcp])
        e[j + 1] = np.deg2rad([0.0, 0.0, f_pip])
        e[j + 2] = np.deg2rad([0.0, 0.0, f_dip])
    return e


def _kp(euler: NDArray) -> NDArray:
    return keypoints(np.zeros(3), np.zeros(3), euler_to_rotvec(euler).reshape(45))


def _palmar(kp: NDArray, a: int, b: int) -> NDArray:
    """Palmar direction of the bone a -> b (flexion about the MANO z axis)."""
    d = kp[b] - kp[a]
    p = np.cross([0.0, 0.0, 1.0], d / np.linalg.norm(d))
    return p / np.linalg.norm(p)


def _thumb_target(name: str, kp: NDArray) -> NDArray:
    """Where the prototype puts the thumb tip, from the finger keypoints (MANO frame)."""
    pad = 0.017  # two pad half-thicknesses
    if name == "pinch":
        return kp[8] + pad * _palmar(kp, 7, 8)
    if name == "tripod":
        p = _palmar(kp, 7, 8) + _palmar(kp, 11, 12)
        return 0.5 * (kp[8] + kp[12]) + pad * p / np.linalg.norm(p)
    if name == "lateral":  # thumb pad on the radial side of the index middle phalanx
        return 0.5 * (kp[6] + kp[7]) + np.array([0.0, 0.0, 0.018])
    if name == "power":  # thumb wraps the bar, its tip by the index DIP's radial side
        return kp[7] + np.array([0.0, 0.0, 0.02])
    if name == "spherical":  # across a 6 cm ball from the index and middle tips
        p = _palmar(kp, 7, 8) + _palmar(kp, 11, 12)
        return 0.5 * (kp[8] + kp[12]) + 0.06 * p / np.linalg.norm(p)
    if name == "palmar":  # a 2.5 cm thick flat object against the index middle phalanx
        return 0.5 * (kp[6] + kp[7]) + 0.025 * _palmar(kp, 6, 7)
    raise KeyError(name)


# Thumb hinge angles (deg) per prototype, MANO joints 13, 14, 15 x (x, y, z): the result
# of a bounded least-squares fit (L-BFGS-B from the zero pose, inside the thumb's
# JOINT_RANGES, cost 1e4 |tip - target|^2 + 1e-3 |angles|^2) of the thumb tip to the
# prototype's thumb target (_thumb_target), rounded to 0.1 deg, with MANO's own fingertips
# (mano.constants.FINGERTIP_OFFSET_LOCAL_M). The tests check that the
# tips land on their targets.
_THUMB_DEG = {
    "power": ((1.6, 2.1, -3.0), (15.4, -21.0, 13.6), (19.0, -17.6, 18.8)),
    "spherical": ((12.9, -6.5, -9.7), (49.4, 1.9, 30.9), (43.4, 15.6, 46.1)),
    "pinch": ((14.1, -13.7, 9.4), (14.5, -12.3, 11.3), (16.5, -9.6, 15.2)),
    "tripod": ((22.3, -27.4, 20.0), (11.8, -17.1, 12.7), (5.8, -7.9, 6.6)),
    "lateral": ((-7.9, 10.3, -7.5), (21.9, -29.3, 17.8), (23.3, -25.5, 22.3)),
    "palmar": ((1.4, -12.9, -0.7), (9.4, -24.1, 6.7), (7.8, -16.7, 6.1)),
}


@cache
def prototype_euler(name: str) -> NDArray[np.float64]:
    """Return the MANO hinge angles (15, 3) of a grasp prototype, inside JOINT_RANGES."""
    if name not in GRASP_PROTOTYPES:
        raise KeyError(f"unknown grasp prototype {name!r}; choose from {GRASP_PROTOTYPES}")
    e = _finger_euler(name)
    e[[t - 1 for t in _THUMB]] = np.deg2rad(_THUMB_DEG[name])
    e.flags.writeable = False
    return e


def thumb_target(name: str) -> NDArray[np.float64]:
    """Where prototype ``name`` puts the thumb tip (MANO frame, zero global pose), m."""
    return _thumb_target(name, _kp(_finger_euler(name)))


def natural_mano_grasps(
    n: int, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[str]]:
    """Return ``n`` natural MANO grasps (see the module docstring).

    Returns:
        ``(keypoints (n, 21, 3), euler (n, 15, 3), labels)``: object-frame keypoints in
        metres, the MANO hinge angles used (inside JOINT_RANGES), and labels such as
        ``"pinch"`` or ``"power+tripod@0.31"``.
    """
    rng = np.random.default_rng(seed)
    lo, hi = JOINT_RANGES[..., 0], JOINT_RANGES[..., 1]
    protos = [prototype_euler(p) for p in GRASP_PROTOTYPES]
    eulers, labels = [], []
    for i in range(n):
        if i < len(GRASP_PROTOTYPES):  # every prototype once, as built
            e = protos[i].copy()
            labels.append(GRASP_PROTOTYPES[i])
        else:
            a, b = rng.choice(len(protos), size=2, replace=False)
            t = rng.uniform()
            e = (1 - t) * protos[a] + t * protos[b] + np.deg2rad(3.0) * rng.standard_normal((15, 3))
            e = np.clip(e, lo, hi)
            labels.append(f"{GRASP_PROTOTYPES[a]}+{GRASP_PROTOTYPES[b]}@{t:.2f}")
        eulers.append(e)
    euler = np.array(eulers)
    go = Rotation.random(n, random_state=rng).as_rotvec().reshape(n, 3)
    transl = rng.uniform(-0.1, 0.1, (n, 3))
    kp = keypoints(go, transl, euler_to_rotvec(euler).reshape(n, 45))
    return kp, euler, labels


def random_shadow_poses(model: mujoco.MjModel, n: int, seed: int = 0) -> NDArray[np.float64]:
    """Return ``n`` random Shadow configurations (n, 28) inside the joint ranges with the
    distal coupling respected; wrist: uniform rotation, position in [-0.2, 0.2] m."""
    rng = np.random.default_rng(seed)
    coupling = coupling_from_model(model)
    lim = model.jnt_limited.astype(bool)
    adr = model.jnt_qposadr[lim]
    lo, hi = model.jnt_range[lim].T
    q = np.zeros((n, model.nq))
    q[:, 0:3] = rng.uniform(-0.2, 0.2, (n, 3))
    q[:, 3:6] = Rotation.random(n, random_state=rng).as_euler("XYZ").reshape(n, 3)
    q[:, adr] = rng.uniform(lo, hi, (n, len(adr)))
    full_lo = np.full(model.nq, -np.inf)
    full_hi = np.full(model.nq, np.inf)
    full_lo[adr], full_hi[adr] = lo, hi
    for row in range(len(coupling.names)):
        a = coupling.qpos_matrix[row]
        j0, j1 = np.flatnonzero(a > 0)[0], np.flatnonzero(a < 0)[0]
        # L = a0 J0 + a1 J1 in [lower, upper]; J1 first (only values that leave J0 room).
        j1_hi = min(full_hi[j1], (coupling.lower[row] - a[j0] * full_hi[j0]) / a[j1])
        q[:, j1] = rng.uniform(full_lo[j1], j1_hi, n)
        b_lo = np.maximum(full_lo[j0], (coupling.lower[row] - a[j1] * q[:, j1]) / a[j0])
        b_hi = np.minimum(full_hi[j0], (coupling.upper[row] - a[j1] * q[:, j1]) / a[j0])
        q[:, j0] = rng.uniform(b_lo, b_hi)
    return q


def shadow_keypoints(
    model: mujoco.MjModel, qpos: NDArray[np.float64], config: RetargetConfig
) -> NDArray[np.float64]:
    """The MANO-like keypoints (..., 21, 3) of Shadow configurations (..., 28).

    The positions of ``config.keypoint_sites`` with the tips moved out by ``tip_inset_m``,
    so that retargeting them can reproduce the pose exactly."""
    q = np.asarray(qpos, dtype=float)
    flat = q.reshape(-1, model.nq)
    data = mujoco.MjData(model)
    ids = [model.site(s).id for s in config.keypoint_sites]
    out = np.empty((flat.shape[0], 21, 3))
    for i, row in enumerate(flat):
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        out[i] = data.site_xpos[ids]
    return keypoints_from_targets(out, config).reshape(*q.shape[:-1], 21, 3)
