"""The table: a static (or mocap-driven) box whose top face is the support plane.

Collision convention of the project: the table, like objects, is ``contype=1,
conaffinity=1`` (it collides with objects and with the hands, whose geoms are
contype=1/conaffinity=0).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from semgrasp_env.errors import ConfigError

__all__ = ["TABLE_FRICTION", "TABLE_SIZE", "TABLE_THICKNESS", "add_table"]

#: MuJoCo friction of the table top: (sliding, torsional, rolling). Sliding 0.5 is a typical
#: value for plastic, ceramic or cardboard on a laminated/wooden table top; torsional and
#: rolling are MuJoCo's defaults. MuJoCo uses the element-wise maximum of the two geoms in
#: a contact, so an object with higher friction (objects default to 0.8) sets the value.
TABLE_FRICTION = (0.5, 0.005, 0.0001)
#: Default table top size, x by y (m).
TABLE_SIZE = (0.8, 0.8)
#: Default table top thickness (m).
TABLE_THICKNESS = 0.04


def add_table(
    spec: mujoco.MjSpec,
    *,
    top_z: float = 0.0,
    center: Sequence[float] = (0.0, 0.0),
    size: Sequence[float] = TABLE_SIZE,
    thickness: float = TABLE_THICKNESS,
    friction: Sequence[float] = TABLE_FRICTION,
    mocap: bool = False,
    name: str = "table",
    rgba: Sequence[float] = (0.55, 0.45, 0.35, 1.0),
) -> mujoco.MjsBody:
    """Add a box table whose top face is at height ``top_z``.

    Args:
        spec: The scene being built.
        top_z: World height of the table top (m).
        center: World (x, y) of the table top's centre (m).
        size: Top size along x and y (m).
        thickness: Box thickness (m), below ``top_z``.
        friction: (sliding, torsional, rolling).
        mocap: Make the body a mocap body (so it can be moved, e.g. dropped away in the
            D-Grasp protocol, through ``data.mocap_pos``); otherwise it is static.
        name: Body name; the box geom is ``{name}_top``.
        rgba: Colour.

    Returns:
        The table body (its frame sits at the centre of the top face).

    Raises:
        ConfigError: Non-positive sizes, negative friction or non-finite values.
    """
    size = np.asarray(size, dtype=float)
    friction = np.asarray(friction, dtype=float)
    if size.shape != (2,) or (size <= 0).any() or not np.isfinite(size).all():
        raise ConfigError(f"table size must be 2 positive lengths (m), got {size.tolist()}")
    if not (np.isfinite(thickness) and thickness > 0):
        raise ConfigError(f"table thickness must be positive (m), got {thickness!r}")
    if friction.shape != (3,) or (friction < 0).any():
        raise ConfigError(f"table friction must be 3 non-negative numbers, got {friction}")
    if not np.isfinite([top_z, *center]).all():
        raise ConfigError(f"table top_z/center must be finite, got {top_z!r}, {center!r}")
    body = spec.worldbody.add_body(name=name, pos=[center[0], center[1], top_z], mocap=mocap)
    body.add_geom(
        name=f"{name}_top",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[size[0] / 2, size[1] / 2, thickness / 2],
        pos=[0.0, 0.0, -thickness / 2],
        contype=1,
        conaffinity=1,
        friction=friction,
        rgba=rgba,
    )
    return body
