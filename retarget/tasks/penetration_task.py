"""Penetration loss: the hand's collision shapes, as probe spheres, stay out of the object."""

from __future__ import annotations

import math

import mink
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from semgrasp_env.retarget.errors import RetargetConfigError, RetargetInputError
from semgrasp_env.retarget.geometry import SignedDistance
from semgrasp_env.retarget.tasks.residual import weighted_error

__all__ = ["PenetrationTask", "probe_spheres"]

# Geoms smaller than this (m) are markers, not collision shapes.
_MIN_SIZE = 0.002
# Probe spacing along a capsule's axis and over a box's mid-plane, in units of the
# probe radius: the union of the spheres then lies within 3 % (capsules) and 13 %
# (boxes) of the radius of the shape's surface.
_CAPSULE_SPACING = 0.5
_BOX_SPACING = 1.0


def probe_spheres(model: mujoco.MjModel) -> tuple[NDArray, NDArray, NDArray]:
    """Cover the hand's collision capsules and boxes with spheres.

    A capsule gets spheres of its radius along its axis, at most half a radius apart (so
    their union is within 3 % of the radius of the capsule's surface); a box gets a grid
    of spheres of its smallest half-size over its mid-plane, at most one radius apart.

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
            n = max(2, math.ceil(2 * size[1] / (_CAPSULE_SPACING * size[0])) + 1)
            for z in np.linspace(-size[1], size[1], n):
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
                n = max(1, math.ceil(2 * half / (_BOX_SPACING * r)) + 1)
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

    Per probe sphere of radius r at p: error ``max(0, r - allowance - sdf(p))`` (how far
    it reaches deeper than allowed into the object, metres); Jacobian ``-n^T J_p`` on the
    penetrating rows, with n the object's outward normal there. The allowance is
    ``-clearance`` (keep that far out) unless :meth:`set_allowance` gives one per probe
    (the contact stage lets contact links press in a little). Without an object set, the
    task is inert. The probes' distances are computed once per configuration and shared
    with a :class:`~retarget.tasks.ContactTask` built on this task.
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
        self.allowance = np.full(self.k, -self.clearance)
        self.sdf: SignedDistance | None = None
        self._model = model
        self.nv = model.nv
        self.probe_bodies = model.geom_bodyid[self.geom_ids]
        self._jac = np.zeros((self.k, model.nv))
        self._cache: tuple[bytes, tuple] | None = None
        # probe_jacobians: each dof's joint and whether it is a hinge (else a slide), and
        # which dofs move each probe (those of its body and of the body's ancestors).
        types = model.jnt_type[model.dof_jntid]
        hinge, slide = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
        if not np.isin(types, [hinge, slide]).all():
            raise RetargetConfigError("PenetrationTask needs a model of hinge and slide joints")
        self._dof_joint = np.ascontiguousarray(model.dof_jntid, dtype=np.int64)
        self._dof_hinge = types == hinge
        moves = np.zeros((model.nbody, model.nv), dtype=bool)
        for body in range(model.nbody):
            b = body
            while b > 0:
                moves[body, model.dof_bodyid == b] = True
                b = model.body_parentid[b]
        self._probe_moves = moves[self.probe_bodies]

    def set_sdf(self, sdf: SignedDistance | None) -> None:
        """Set the object's signed distance, in the frame the configuration lives in."""
        self.sdf = sdf
        self._cache = None

    def set_allowance(self, allowance: ArrayLike | None) -> None:
        """Set how deep each probe may reach into the object (P,), metres; None: the
        clearance for all."""
        if allowance is None:
            self.allowance = np.full(self.k, -self.clearance)
            return
        a = np.asarray(allowance, dtype=float)
        if a.shape != (self.k,) or not np.isfinite(a).all():
            raise RetargetInputError(f"allowance must be finite with shape ({self.k},)")
        self.allowance = a.copy()

    def set_weights(self, weights: ArrayLike) -> None:
        """Set the cost per metre of penetration of each probe (P,), >= 0."""
        w = np.asarray(weights, dtype=float)
        if w.shape != (self.k,) or not np.isfinite(w).all() or (w < 0).any():
            raise RetargetInputError(f"weights must be finite, >= 0, with shape ({self.k},)")
        self.cost = w.copy()

    def probe_positions(self, configuration: mink.Configuration) -> NDArray[np.float64]:
        """World positions of the probe centres (P, 3)."""
        return self._centres(configuration.data)

    def _centres(self, data: mujoco.MjData) -> NDArray[np.float64]:
        from semgrasp_env.retarget.kernels import probe_centres

        return probe_centres(data.geom_xpos, data.geom_xmat, self.geom_ids, self.local_points)

    def surface_distances(self, configuration: mink.Configuration):
        """``(centres (P, 3), sphere-surface distances sdf - r (P,), normals (P, 3))`` at
        this configuration (cached until it changes); requires an object."""
        key = configuration.q.tobytes()
        if self._cache is None or self._cache[0] != key:
            pos = self.probe_positions(configuration)
            dist, normal = self.sdf(pos)
            self._cache = (key, (pos, np.asarray(dist) - self.radii, np.asarray(normal)))
        return self._cache[1]

    def probe_jacobians(self, configuration: mink.Configuration, probes, pos, normal):
        """``n^T J_p`` of the probes ``probes`` (indices), with ``pos`` (P, 3) and
        ``normal`` (P, 3) those of every probe: how each one's signed distance changes
        with the joints, (len(probes), nv) (:func:`retarget.kernels.normal_jacobians`)."""
        from semgrasp_env.retarget.kernels import normal_jacobians

        d = configuration.data
        return normal_jacobians(
            np.asarray(probes, dtype=np.int64), pos, normal, self._probe_moves,
            self._dof_joint, self._dof_hinge, d.xanchor, d.xaxis,
        )  # fmt: skip

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Penetration beyond the allowance per probe (P,), metres."""
        if self.sdf is None:
            return np.zeros(self.k)
        _, gap, _ = self.surface_distances(configuration)
        return np.maximum(-self.allowance - gap, 0.0)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """``-n^T J_p`` on penetrating probes, 0 elsewhere (P, nv)."""
        self._jac[:] = 0.0
        if self.sdf is None:
            return self._jac
        pos, gap, normal = self.surface_distances(configuration)
        deep = np.flatnonzero(-self.allowance - gap > 0)
        self._jac[deep] = -self.probe_jacobians(configuration, deep, pos, normal)
        return self._jac

    def depth(self, configuration: mink.Configuration) -> float:
        """Deepest penetration (without clearance) of any probe, metres (0 if none)."""
        if self.sdf is None:
            return 0.0
        _, gap, _ = self.surface_distances(configuration)
        return max(0.0, float(-gap.min()))

    def depth_of(self, qpos: NDArray[np.float64], sdf: SignedDistance) -> float:
        """Deepest penetration of the hand at ``qpos`` into ``sdf`` (same frame), metres."""
        data = mujoco.MjData(self._model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(self._model, data)
        dist, _ = sdf(self._centres(data))
        return max(0.0, float(np.max(self.radii - dist)))

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """mink's weighted residual ``(cost J, -cost e, mu)`` of the penetrating probes
        only: the other rows are zero in both, so the QP is the same, with fewer rows."""
        if self.sdf is None:
            return np.zeros((0, self._model.nv)), np.zeros(0), 0.0
        pos, gap, normal = self.surface_distances(configuration)
        excess = -self.allowance - gap
        deep = np.flatnonzero(excess > 0)
        cost = self.cost[deep]
        weighted_jac = cost[:, None] * -self.probe_jacobians(configuration, deep, pos, normal)
        weighted, mu = weighted_error(self, excess[deep], cost)
        return weighted_jac, weighted, mu
