"""Putting an :class:`ObjectAsset` into a MuJoCo scene as one free body.

The body's frame is the object's canonical frame (the frame grasps are expressed in), so a
grasp pose given in that frame is a pose relative to this body: nothing is recentred (MuJoCo
itself places mesh geoms so that their vertices keep the coordinates they were given).

- Collision: one mesh geom per convex hull, ``contype=1, conaffinity=1`` (collides with the
  hands, whose geoms are contype=1/conaffinity=0, and with the table), ``group=3``, friction
  ``asset.friction``.
- Visual: the original mesh, ``contype=0, conaffinity=0`` (never collides), ``group=2``,
  ``mass=0``.
- Inertia: explicit, from the closed mesh as a uniform solid of ``asset.mass`` (centre of
  mass and full inertia tensor), never from the geoms and never identity.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from semgrasp_env.errors import AssetError
from semgrasp_env.objects.asset import ObjectAsset

__all__ = ["COLLISION_GROUP", "VISUAL_GROUP", "add_to_spec"]

#: MuJoCo geom group of the collision hulls (hidden in the viewer by default).
COLLISION_GROUP = 3
#: MuJoCo geom group of the visual mesh.
VISUAL_GROUP = 2


def add_to_spec(
    spec: mujoco.MjSpec,
    asset: ObjectAsset,
    *,
    name: str = "object",
    pos: Sequence[float] = (0.0, 0.0, 0.0),
    quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    parent: mujoco.MjsBody | None = None,
    free: bool = True,
    friction: Sequence[float] | None = None,
    condim: int = 3,
    rgba: Sequence[float] = (0.85, 0.55, 0.3, 1.0),
) -> mujoco.MjsBody:
    """Add ``asset`` to ``spec`` as a body named ``name``.

    Args:
        spec: The scene being built (its compiler settings are not changed).
        asset: The object (see :func:`load_object`).
        name: Body name; geoms are ``{name}_hull{i}`` and ``{name}_visual``, meshes the same,
            the free joint ``{name}_free``.
        pos: Position of the object's canonical frame in the parent frame (m).
        quat: Orientation of that frame, (w, x, y, z).
        parent: Parent body (default: the world body).
        free: Add a free joint (False: the object is fixed to its parent).
        friction: (sliding, torsional, rolling) override of ``asset.friction``.
        condim: Contact dimensionality of the hulls (3: sliding friction; MuJoCo uses the
            larger condim of the two geoms, so a hand can ask for 4 or 6 on its side).
        rgba: Colour of the visual mesh.

    Returns:
        The new body.

    Raises:
        AssetError: The name is already used in the spec, or bad pose/friction.
    """
    for kind, taken in (("body", spec.body(name)), ("mesh", spec.mesh(f"{name}_visual"))):
        if taken is not None:
            raise AssetError(f"a {kind} named {name!r} is already in the scene; pass another "
                             "name= to add_to_spec")  # fmt: skip
    pos = np.asarray(pos, dtype=float)
    quat = np.asarray(quat, dtype=float)
    if pos.shape != (3,) or quat.shape != (4,) or not np.isfinite([*pos, *quat]).all():
        raise AssetError(f"pos must be 3 and quat 4 finite numbers, got {pos!r}, {quat!r}")
    if not np.isclose(np.linalg.norm(quat), 1.0, atol=1e-6):
        raise AssetError(f"quat must be a unit quaternion (w, x, y, z), got {quat.tolist()}")
    friction = np.asarray(asset.friction if friction is None else friction, dtype=float)
    if friction.shape != (3,) or (friction < 0).any():
        raise AssetError(f"friction must be 3 non-negative numbers, got {friction.tolist()}")

    body = (parent or spec.worldbody).add_body(name=name, pos=pos, quat=quat)
    if free:
        body.add_freejoint(name=f"{name}_free")
    com, tensor = asset.inertia()
    body.explicitinertial = True
    body.mass = float(asset.mass)
    body.ipos = com
    body.fullinertia = [tensor[0, 0], tensor[1, 1], tensor[2, 2],
                        tensor[0, 1], tensor[0, 2], tensor[1, 2]]  # fmt: skip

    for i, hull in enumerate(asset.hulls):
        mesh_name = f"{name}_hull{i}"
        spec.add_mesh(
            name=mesh_name,
            uservert=np.asarray(hull.vertices, dtype=np.float32).ravel(),
            userface=np.asarray(hull.faces, dtype=np.int32).ravel(),
        )
        body.add_geom(
            name=mesh_name,
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh_name,
            contype=1,
            conaffinity=1,
            condim=int(condim),
            friction=friction,
            group=COLLISION_GROUP,
            mass=0.0,
            rgba=(0.3, 0.6, 0.9, 0.5),
        )
    visual = f"{name}_visual"
    spec.add_mesh(
        name=visual,
        uservert=np.asarray(asset.mesh.vertices, dtype=np.float32).ravel(),
        userface=np.asarray(asset.mesh.faces, dtype=np.int32).ravel(),
        inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL,
    )
    body.add_geom(
        name=visual,
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=visual,
        contype=0,
        conaffinity=0,
        group=VISUAL_GROUP,
        mass=0.0,
        rgba=rgba,
    )
    return body
