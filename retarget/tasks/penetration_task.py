"""Penetration loss: the hand's collision shapes, as probe spheres, stay out of the object."""

from __future__ import annotations

import math

import mink
import mujoco
import numpy as np
from numpy.typing import NDArray
from semgrasp_env.retarget.errors import RetargetConfigError
from semgrasp_env.retarget.geometry import SignedDistance

__all__ = ["PenetrationTask", "probe_spheres"]

# Geoms smaller than this (m) are markers, not collision shapes.
_MIN_SIZE = 0.002


def probe_spheres(model: mujoco.MjModel) -> tuple[NDArray, NDArray, NDArray]:
    """Cover the hand's collision capsules and boxes with spheres.

    A capsule gives three spheres of its radius (both ends and the middle of its axis); a
    box gives a grid of spheres of its smallest half-size over its mid-plane.

    Returns:
        ``(geom_ids (P,), local_points (P, 3), radii (P,))``: points in their geom's frame.
    """
    ids, pts, radii = [], [], []
    for g in range(model.ngeom):
        if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0:
            continue
        size = model.geom_size[g]
        gtype = model.geom_type[g]
        if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE and size[0] >= _MIN_SIZE:
            for z in (-size[1], 0.0, size[1]):
                ids.append(g)
                pts.append((0.0, 0.0, z))
                radii.append(size[0])
        elif gtype == mujoco.mjtGeom.mjGEOM_BOX and size.min() >= _MIN_SIZE:
            thin = int(np.argmin(size))
            r = float(size[thin])
            axes = [a for a in range(3) if a != thin]
            grids = []
            for a in axes:
                half = size[a] - r
                n = max(1, math.ceil(2 * half / (1.5 * r)) + 1)
                grids.append(np.linspace(-half, half, n) if half > 0 else np.zeros(1))
            for u in grids[0]:
                for v in grids[1]:
                    p = np.zeros(3)
                    p[axes[0]], p[axes[1]] = u, v
                    ids.append(g)
                    pts.append(tuple(p))
                    radii.append(r)
    return np.asarray(ids, dtype=int), np.asarray(pts, dtype=float), np.asarray(radii)


class PenetrationTask(mink.Task):
    """Push probe spheres on the hand out of an object given by a signed distance.

    Per probe sphere of radius r at p: error ``max(0, r + clearance - sdf(p))`` (its
    depth into the object, metres); Jacobian ``-n^T J_p`` on the penetrating rows, with
    n the object's outward normal there. Without an object set, the task is inert.
    """

    def __init__(self, model: mujoco.MjModel, weight: float, clearance: float = 0.0) -> None:
        """Create the task.

        Args:
            model: The hand model (its collision geoms give the probes).
            weight: Cost per metre of penetration, >= 0.
            clearance: Extra distance to keep from the surface, metres, >= 0.
        """
        if weight < 0 or clearance < 0:
            raise RetargetConfigError("PenetrationTask weight and clearance must be >= 0")
        self.geom_ids, self.local_points, self.radii = probe_spheres(model)
        self.k = len(self.geom_ids)
        if self.k == 0:
            raise RetargetConfigError("the hand model has no collision capsules or boxes")
        super().__init__(cost=np.full(self.k, float(weight)), gain=1.0)
        self.clearance = float(clearance)
        self.sdf: SignedDistance | None = None
        self._model = model
        self._bodies = model.geom_bodyid[self.geom_ids]
        self._jac = np.zeros((self.k, model.nv))
        self._jacp = np.zeros((3, model.nv))

    def set_sdf(self, sdf: SignedDistance | None) -> None:
        """Set the object's signed distance, in the frame the configuration lives in."""
        self.sdf = sdf

    def probe_positions(self, configuration: mink.Configuration) -> NDArray[np.float64]:
        """World positions of the probe centres (P, 3)."""
        d = configuration.data
        rot = d.geom_xmat[self.geom_ids].reshape(-1, 3, 3)
        return d.geom_xpos[self.geom_ids] + np.einsum("pij,pj->pi", rot, self.local_points)

    def _depth_normal(self, configuration: mink.Configuration):
        pos = self.probe_positions(configuration)
        if self.sdf is None:
            return pos, np.zeros(self.k), np.zeros((self.k, 3))
        dist, normal = self.sdf(pos)
        return pos, np.maximum(self.radii + self.clearance - dist, 0.0), normal

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Penetration depth per probe (P,), metres."""
        return self._depth_normal(configuration)[1]

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """``-n^T J_p`` on penetrating probes, 0 elsewhere (P, nv)."""
        pos, depth, normal = self._depth_normal(configuration)
        self._jac[:] = 0.0
        for i in np.flatnonzero(depth > 0):
            mujoco.mj_jac(
                self._model, configuration.data, self._jacp, None, pos[i], int(self._bodies[i])
            )
            self._jac[i] = -normal[i] @ self._jacp
        return self._jac

    def depth(self, configuration: mink.Configuration) -> float:
        """Deepest penetration (without clearance) of any probe, metres (0 if none)."""
        if self.sdf is None:
            return 0.0
        dist, _ = self.sdf(self.probe_positions(configuration))
        return max(0.0, float(np.max(self.radii - dist)))

    def depth_of(self, qpos: NDArray[np.float64], sdf: SignedDistance) -> float:
        """Deepest penetration of the hand at ``qpos`` into ``sdf`` (same frame), metres."""
        data = mujoco.MjData(self._model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(self._model, data)
        rot = data.geom_xmat[self.geom_ids].reshape(-1, 3, 3)
        pos = data.geom_xpos[self.geom_ids] + np.einsum("pij,pj->pi", rot, self.local_points)
        dist, _ = sdf(pos)
        return max(0.0, float(np.max(self.radii - dist)))
