"""Placement of a grasp pair on the table (pure geometry, no simulation state).

The protocol rotates the object together with the hand at its reference so that the palm
faces the table (palm normal -> -z) by the smallest such rotation, and puts the table top
1 mm below the lowest point of object and hand-at-reference.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from semgrasp_env.mano.constants import REST_JOINTS

__all__ = ["lowest_geom_z", "palm_down_rotation", "transform_mano"]


def palm_down_rotation(palm_normal: ArrayLike) -> NDArray[np.float64]:
    """Return the smallest rotation (3, 3) that turns ``palm_normal`` to -z."""
    n = np.asarray(palm_normal, dtype=float)
    n = n / np.linalg.norm(n)
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(n, down)
    s, c = np.linalg.norm(axis), float(np.dot(n, down))
    if s < 1e-9:
        return np.eye(3) if c > 0 else Rotation.from_rotvec([np.pi, 0.0, 0.0]).as_matrix()
    return Rotation.from_rotvec(axis / s * np.arctan2(s, c)).as_matrix()


def transform_mano(
    global_orient: ArrayLike, transl: ArrayLike, R: ArrayLike, t: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Move a MANO wrist by the rigid motion x -> R x + t.

    The global rotation turns about the wrist joint J_0, which sits at J_0 + transl.

    Returns:
        The new ``(global_orient, transl)``; ``hand_pose`` is unchanged by a rigid motion.
    """
    R = np.asarray(R, dtype=float)
    wrist = R @ (REST_JOINTS[0] + np.asarray(transl, dtype=float)) + np.asarray(t, dtype=float)
    rot = R @ Rotation.from_rotvec(np.array(global_orient, dtype=float)).as_matrix()
    return Rotation.from_matrix(rot).as_rotvec(), wrist - REST_JOINTS[0]


def lowest_geom_z(model: mujoco.MjModel, data: mujoco.MjData, geom_ids: ArrayLike) -> float:
    """Lowest world z of the given geoms at the current kinematics (exact for spheres,
    capsules, boxes and meshes; other shapes by their bounding box)."""
    lowest = np.inf
    for g in np.asarray(geom_ids, dtype=int):
        pos, mat = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
        size, kind = model.geom_size[g], model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            z = pos[2] - size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            z = pos[2] - abs(mat[2, 2]) * size[1] - size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            z = pos[2] - np.abs(mat[2]) @ size
        elif kind == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = model.geom_dataid[g]
            start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            verts = model.mesh_vert[start : start + count]
            z = pos[2] + (verts @ mat[2]).min()
        else:
            center = model.geom_aabb[g, :3]
            half = model.geom_aabb[g, 3:]
            z = pos[2] + mat[2] @ center - np.abs(mat[2]) @ half
        lowest = min(lowest, float(z))
    return lowest
