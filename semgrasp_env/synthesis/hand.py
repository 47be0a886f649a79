"""The MANO-like hand's collision geometry and a differentiable (torch) forward kinematics.

The geometry is read from the compiled MuJoCo hand (:func:`semgrasp_env.mano.model.
hand_model`), so synthesis sees exactly the capsules and palm hull that the simulator
collides: one capsule per phalanx body (radius ``PHALANX_RADII_M``), a convex palm hull.
Body ``b`` of the MuJoCo hand (after the world body) is MANO joint ``b - 1``, and its
frame is the MANO joint frame G_i translated by ``transl``.

The torch FK follows the MANO recursion of ``shared/DESIGN.md`` with each joint rotation
given as the intrinsic XYZ Euler angles of its three hinges (the hand's qpos), and is
tested against :func:`semgrasp_env.mano.kinematics.keypoints`.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

from semgrasp_env.mano.constants import (
    FINGERS,
    JOINT_NAMES,
    KEYPOINT_TO_JOINT,
    PARENTS,
    REST_JOINTS,
    TIP_PARENT_JOINT,
)
from semgrasp_env.mano.kinematics import TIP_OFFSETS_LOCAL
from semgrasp_env.mano.model import hand_model

__all__ = [
    "PALM",
    "HandGeometry",
    "euler_xyz_matrix",
    "fk_torch",
    "hand_geometry",
    "keypoints_torch",
    "rotvec_matrix",
]

#: Group index of the palm; fingers are 0..4 in ``FINGERS`` order (thumb .. pinky).
PALM = 5

#: Finger (``FINGERS`` index) of each MANO joint 1..15; the wrist/palm is ``PALM``.
JOINT_FINGER = (PALM, 1, 1, 1, 2, 2, 2, 4, 4, 4, 3, 3, 3, 0, 0, 0)


class HandGeometry(NamedTuple):
    """Collision geometry of the MANO-like hand in its body frames (metres).

    Attributes:
        capsule_body: MANO joint (0..15) carrying each of the 15 capsules.
        capsule_a: Capsule segment start in its body frame (15, 3).
        capsule_b: Capsule segment end in its body frame (15, 3).
        capsule_radius: Capsule radii (15,).
        capsule_name: MuJoCo geom names.
        palm_vertices: Palm hull vertices in the palm (joint 0) frame (K, 3).
        palm_planes: Palm hull facets ``n · x <= d`` as rows ``(nx, ny, nz, d)`` (F, 4),
            outward unit normals, palm frame.
        sample_body: Joint frame of each surface/axis sample point (P,).
        sample_local: Sample points in their body frames (P, 3): points on the capsule axes
            (every ``spacing``) and on the palm hull's surface.
        sample_radius: Capsule radius of each sample point (0 for palm surface points) (P,).
        sample_group: Finger of each sample point, 0..4 (``FINGERS`` order) or ``PALM`` (P,).
        sample_capsule: Capsule index of each sample point, -1 for the palm (P,).
    """

    capsule_body: NDArray[np.int64]
    capsule_a: NDArray[np.float64]
    capsule_b: NDArray[np.float64]
    capsule_radius: NDArray[np.float64]
    capsule_name: tuple[str, ...]
    palm_vertices: NDArray[np.float64]
    palm_planes: NDArray[np.float64]
    sample_body: NDArray[np.int64]
    sample_local: NDArray[np.float64]
    sample_radius: NDArray[np.float64]
    sample_group: NDArray[np.int64]
    sample_capsule: NDArray[np.int64]


def _quat_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(q, dtype=float))
    return mat.reshape(3, 3)


@functools.lru_cache(maxsize=4)
def hand_geometry(spacing_m: float = 0.003, palm_spacing_m: float = 0.006) -> HandGeometry:
    """Return the MANO-like hand's collision geometry, read from the compiled MuJoCo hand.

    Args:
        spacing_m: Spacing of the sample points along capsule axes, metres.
        palm_spacing_m: Spacing of the sample points on the palm hull's surface, metres.
    """
    model = hand_model()
    bodies, a_list, b_list, radii, names = [], [], [], [], []
    palm_verts = None
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g]) - 1
        if JOINT_NAMES[body] != mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body + 1):
            raise RuntimeError("MuJoCo hand body order differs from MANO joint order")
        rot = _quat_matrix(model.geom_quat[g])
        pos = model.geom_pos[g]
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            half = rot @ np.array([0.0, 0.0, model.geom_size[g, 1]])
            bodies.append(body)
            a_list.append(pos - half)
            b_list.append(pos + half)
            radii.append(float(model.geom_size[g, 0]))
            names.append(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g))
        elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = model.geom_dataid[g]
            start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            verts = model.mesh_vert[start : start + count].astype(float)
            palm_verts = verts @ rot.T + pos
    if palm_verts is None or len(bodies) != 15:
        raise RuntimeError("the MuJoCo hand lacks its palm hull or a phalanx capsule")
    # The capsule's first end is at its body origin (the joint): orient segments that way.
    a = np.array(a_list)
    b = np.array(b_list)
    swap = np.linalg.norm(a, axis=1) > np.linalg.norm(b, axis=1)
    a[swap], b[swap] = b[swap].copy(), a[swap].copy()
    hull = ConvexHull(palm_verts)
    planes = np.unique(np.round(hull.equations, 12), axis=0)
    planes = np.concatenate([planes[:, :3], -planes[:, 3:]], axis=1)

    s_body, s_local, s_rad, s_group, s_caps = [], [], [], [], []
    for c in range(15):
        length = np.linalg.norm(b[c] - a[c])
        n = max(2, int(np.ceil(length / spacing_m)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        s_local.append(a[c] + t * (b[c] - a[c]))
        s_body += [bodies[c]] * n
        s_rad += [radii[c]] * n
        s_group += [JOINT_FINGER[bodies[c]]] * n
        s_caps += [c] * n
    palm_pts = _hull_surface_points(palm_verts, hull, palm_spacing_m)
    s_local.append(palm_pts)
    s_body += [0] * len(palm_pts)
    s_rad += [0.0] * len(palm_pts)
    s_group += [PALM] * len(palm_pts)
    s_caps += [-1] * len(palm_pts)
    return HandGeometry(
        capsule_body=np.array(bodies),
        capsule_a=a,
        capsule_b=b,
        capsule_radius=np.array(radii),
        capsule_name=tuple(names),
        palm_vertices=palm_verts,
        palm_planes=planes,
        sample_body=np.array(s_body),
        sample_local=np.concatenate(s_local),
        sample_radius=np.array(s_rad),
        sample_group=np.array(s_group),
        sample_capsule=np.array(s_caps),
    )


def _hull_surface_points(verts, hull: ConvexHull, spacing: float) -> NDArray[np.float64]:
    """Deterministic points on a convex hull's surface, about ``spacing`` apart."""
    import trimesh

    v, _ = trimesh.remesh.subdivide_to_size(verts, hull.simplices, max_edge=1.5 * spacing)
    _, keep = np.unique(np.round(v / (0.25 * spacing)), axis=0, return_index=True)
    return v[np.sort(keep)]


# ---------------------------------------------------------------------------------------
# torch kinematics
# ---------------------------------------------------------------------------------------


def euler_xyz_matrix(angles):
    """Intrinsic XYZ Euler angles (..., 3) -> rotation matrices Rx·Ry·Rz (..., 3, 3) (torch)."""
    import torch

    a, b, c = angles.unbind(-1)
    ca, sa, cb, sb, cc, sc = a.cos(), a.sin(), b.cos(), b.sin(), c.cos(), c.sin()
    row0 = torch.stack([cb * cc, -cb * sc, sb], dim=-1)
    row1 = torch.stack([ca * sc + sa * sb * cc, ca * cc - sa * sb * sc, -sa * cb], dim=-1)
    row2 = torch.stack([sa * sc - ca * sb * cc, sa * cc + ca * sb * sc, ca * cb], dim=-1)
    return torch.stack([row0, row1, row2], dim=-2)


def rotvec_matrix(rotvec):
    """Axis-angle (..., 3) -> rotation matrices (..., 3, 3) (torch, smooth at zero)."""
    import torch

    theta2 = torch.sum(rotvec * rotvec, dim=-1, keepdim=True)[..., None]
    theta = torch.sqrt(theta2 + 1e-24)
    small = theta2 < 1e-8
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / (theta2 + 1e-24))
    x, y, z = rotvec.unbind(-1)
    zero = torch.zeros_like(x)
    K = torch.stack(
        [
            torch.stack([zero, -z, y], dim=-1),
            torch.stack([z, zero, -x], dim=-1),
            torch.stack([-y, x, zero], dim=-1),
        ],
        dim=-2,
    )
    eye = torch.eye(3, dtype=rotvec.dtype).expand(K.shape)
    return eye + a * K + b * (K @ K)


def fk_torch(root_rot, wrist_pos, joint_euler):
    """Differentiable MANO forward kinematics (torch).

    Args:
        root_rot: Wrist rotation matrices (B, 3, 3) (Rodrigues(global_orient)).
        wrist_pos: Wrist joint positions J_0 + transl (B, 3), metres.
        joint_euler: Intrinsic XYZ Euler angles of MANO joints 1..15 (B, 15, 3), radians
            (the hand's finger qpos, reshaped).

    Returns:
        ``(rot, pos)``: joint frames (B, 16, 3, 3) and joint positions (B, 16, 3).
    """
    import torch

    local = euler_xyz_matrix(joint_euler)
    rest = torch.tensor(np.array(REST_JOINTS), dtype=wrist_pos.dtype)
    rots = [root_rot]
    poss = [wrist_pos]
    for i in range(1, 16):
        p = PARENTS[i]
        rots.append(rots[p] @ local[:, i - 1])
        poss.append(poss[p] + rots[p] @ (rest[i] - rest[p]))
    return torch.stack(rots, dim=1), torch.stack(poss, dim=1)


def keypoints_torch(rot, pos):
    """21 keypoints (B, 21, 3) from joint frames of :func:`fk_torch` (torch)."""
    import torch

    tips = torch.tensor(np.array(TIP_OFFSETS_LOCAL), dtype=pos.dtype)
    out = []
    tip_i = 0
    for j in KEYPOINT_TO_JOINT:
        if j >= 0:
            out.append(pos[:, j])
        else:
            last = TIP_PARENT_JOINT[FINGERS[tip_i]]
            out.append(pos[:, last] + rot[:, last] @ tips[tip_i])
            tip_i += 1
    return torch.stack(out, dim=1)
