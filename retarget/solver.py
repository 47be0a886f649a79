"""The keypoint-fitting solver: mink differential IK iterated to convergence.

Per grasp (see :meth:`Retargeter.fit`):

1. Targets: the 21 MANO keypoints, tips moved back by ``tip_inset_m``
   (:mod:`retarget.keypoint_map`).
2. Wrist initialisation: the Shadow palm frame is put on the MANO palm frame
   (:func:`semgrasp_env.shadow.palm_frame`, built from the wrist and the index, middle
   and ring knuckles on both hands); the fingers start half-closed (the neutral posture:
   each finger joint at mid-range, which halves the iterations natural grasps need
   against an open start). The solve runs in that initial wrist frame, so the wrist's
   Euler hinges start at 0, far from their gimbal lock, and the targets are expressed
   there.
3. Iterations of :func:`retarget.qp.solve_step` (one QP each, dt = 1, i.e. Gauss-Newton
   steps: the QP and the step of :func:`mink.solve_ik`, bit for bit, with less wrapping)
   over the tasks: keypoints (:class:`retarget.tasks.KeypointTask`), palm orientation
   (:class:`mink.FrameTask`), joint-limit loss (:class:`retarget.tasks.JointLimitTask`),
   distal coupling (:class:`retarget.tasks.CouplingTask`), posture
   (:class:`retarget.tasks.PostureTask`); limits: the joints' hard ranges
   (:class:`retarget.JointRangeLimit`, mink's ``ConfigurationLimit`` computed in one
   vector expression) and the exact :class:`retarget.CouplingLimit`. Stops after
   ``max_iterations`` or when the largest step is below ``step_tol_rad``.
4. With an object, the contact stage: the MANO parts within ``contact_threshold_m`` of
   it are found from the keypoints (:mod:`retarget.contact_map`); up to
   ``contact_iterations`` more iterations add the contact task
   (:class:`retarget.tasks.ContactTask`: the Shadow links standing for those parts end at
   ``contact_target_m`` from the surface) and the penetration loss
   (:class:`retarget.tasks.PenetrationTask`: contact links may reach
   ``contact_allowance_m`` into the object, weighted ``contact_penetration_weight``; the
   others keep ``penetration_clearance_m`` clear of it, weighted ``penetration_weight``),
   while the keypoint tasks keep the rest of the grasp. Each of these iterations takes
   ``contact_step`` of its Gauss-Newton step (full steps oscillate about the surface); the
   stage stops once every contact link is within ``contact_tolerance_m`` of its target and
   no probe reaches that much beyond its allowance.
5. The wrist pose is mapped back to the object frame.

Unreachable targets never raise: the fit reports its residuals and the flag.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import mink
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from semgrasp_env.retarget.config import RetargetConfig
from semgrasp_env.retarget.contact_map import CONTACT_PARTS, mano_contacts
from semgrasp_env.retarget.coupling import coupling_from_model
from semgrasp_env.retarget.coupling_limit import CouplingLimit
from semgrasp_env.retarget.errors import RetargetInputError
from semgrasp_env.retarget.fit import ShadowFit
from semgrasp_env.retarget.geometry import HullSDF, SignedDistance, transformed
from semgrasp_env.retarget.joint_range_limit import JointRangeLimit
from semgrasp_env.retarget.keypoint_map import keypoint_weights, targets_from_keypoints
from semgrasp_env.retarget.qp import solve_step
from semgrasp_env.retarget.tasks import (
    ContactTask,
    CouplingTask,
    JointLimitTask,
    KeypointTask,
    PenetrationTask,
    PostureTask,
)

from semgrasp_env.mano.constants import TIP_KEYPOINTS
from semgrasp_env.shadow.constants import NQ, PALM_FRAME_SITE, WRIST_BODY
from semgrasp_env.shadow.frames import palm_frame, wrist_pose, wrist_qpos

__all__ = ["Retargeter", "check_keypoints", "limit_violation"]

# The contact stage works on the hulls whose bounding sphere lies within this of a probe at
# its start (a fraction of an object's hulls; HullSDF.subset): distances below
# HullSDF.exact_within_m (2 cm) are those of the whole object for probes that move less than
# the 3 cm difference. Where the stage moved the hand near a hull left out (a wrist turn can
# swing a probe further), the fit's gaps and penetration are measured on the whole object.
_STAGE_REACH_M = 0.05


def check_keypoints(keypoints: ArrayLike, *, batched: bool) -> NDArray[np.float64]:
    """Validate keypoints: (21, 3) (or (N, 21, 3) when ``batched``), finite, metres.

    Raises:
        RetargetInputError: Naming the wrong shape or the first non-finite grasp.
    """
    try:
        k = np.asarray(keypoints, dtype=float)
    except (TypeError, ValueError) as exc:
        raise RetargetInputError(f"keypoints must be a numeric array: {exc}") from exc
    want = "(N, 21, 3)" if batched else "(21, 3)"
    if k.shape[-2:] != (21, 3) or k.ndim != (3 if batched else 2):
        raise RetargetInputError(
            f"keypoints must have shape {want} (21 keypoints in the DESIGN.md order, "
            f"x y z in metres, object frame), got {k.shape}"
        )
    bad = ~np.isfinite(k).reshape(-1 if batched else 1, 63).all(axis=1)
    if bad.any():
        where = f"grasp {int(np.argmax(bad))}" if batched else "the grasp"
        raise RetargetInputError(f"keypoints of {where} contain NaN or inf")
    span = np.ptp(k, axis=-2).max(axis=-1)
    if np.any(span > 1.0):
        where = f"grasp {int(np.argmax(span > 1.0))}" if batched else "the grasp"
        raise RetargetInputError(
            f"keypoints of {where} span more than 1 m: they look like millimetres; "
            "convert them to metres"
        )
    if np.any(span < 1e-4):
        where = f"grasp {int(np.argmax(span < 1e-4))}" if batched else "the grasp"
        raise RetargetInputError(f"keypoints of {where} are all (nearly) the same point")
    return k


def limit_violation(model: mujoco.MjModel, qpos: ArrayLike) -> float:
    """Largest distance of a limited joint outside its range (0 when all inside)."""
    q = np.asarray(qpos, dtype=float)
    lim = model.jnt_limited.astype(bool)
    rng = model.jnt_range[lim]
    v = q[model.jnt_qposadr[lim]]
    return float(np.max(np.maximum(rng[:, 0] - v, v - rng[:, 1]), initial=0.0))


class Retargeter:
    """Fits Shadow configurations to MANO keypoints (build one, fit many).

    Attributes:
        config: The configuration (never modified).
        model: The Shadow hand model (:func:`semgrasp_env.shadow.hand_model`).
        configuration: The mink configuration the iterations run on.
        tasks: The mink tasks of the keypoint fit.
        velocity_task: Sequences: the change from the previous frame's configuration.
        penetration_task: The contact stage's penetration loss (its probes).
        contact_task: The contact stage's contact task (one row per contact part).
        limits: The mink limits.
        neutral: The starting configuration in the solve frame (wrist at 0,
            finger joints at mid-range, J0 on its coupling line); also the posture target.
    """

    def __init__(self, config: RetargetConfig, model: mujoco.MjModel | None = None) -> None:
        """Build the tasks and limits.

        Args:
            config: The retargeting configuration.
            model: A compiled :func:`semgrasp_env.shadow.hand_model` (built if None).
        """
        from semgrasp_env.shadow.model import hand_model

        self.config = config
        self.model = hand_model() if model is None else model
        if self.model.nq != NQ:
            raise RetargetInputError(
                f"the model has nq={self.model.nq}; pass semgrasp_env.shadow.hand_model()"
            )
        self.configuration = mink.Configuration(self.model)
        self.coupling = coupling_from_model(self.model)
        self.keypoint_task = KeypointTask(
            self.model,
            config.keypoint_sites,
            keypoint_weights(config),
            lm_damping=config.keypoint_lm_damping,
        )
        self.palm_task = mink.FrameTask(
            PALM_FRAME_SITE,
            "site",
            position_cost=0.0,
            orientation_cost=config.palm_orientation_weight,
        )
        wrist_dofs = self._wrist_dofs()
        posture_cost = np.full(self.model.nv, config.posture_weight)
        posture_cost[wrist_dofs] = 0.0
        self.posture_task = PostureTask(self.model, cost=posture_cost)
        self.neutral = self._neutral()
        self.posture_task.set_target(self.neutral)
        # Sequences: the joint change from the previous frame (wrist translation in m).
        self.velocity_task = PostureTask(
            self.model, cost=np.full(self.model.nv, config.velocity_weight)
        )
        wrist_cost = np.zeros(self.model.nv)
        wrist_cost[wrist_dofs] = config.contact_wrist_weight
        self.wrist_task = PostureTask(self.model, cost=wrist_cost)
        self.tasks: list[mink.Task] = [self.keypoint_task, self.palm_task, self.posture_task]
        if config.limit_weight > 0:
            self.tasks.append(
                JointLimitTask(self.model, config.limit_weight, config.limit_margin_rad)
            )
        if config.coupling_weight > 0:
            self.tasks.append(CouplingTask(self.coupling, config.coupling_weight))
        self.limits: list[mink.Limit] = [JointRangeLimit(self.model)]
        if config.hard_coupling:
            self.limits.append(CouplingLimit(self.coupling))
        self.penetration_task = PenetrationTask(
            self.model, config.penetration_weight, config.penetration_clearance_m
        )
        part_bodies = [[self.model.body(b).id for b in p.shadow_bodies] for p in CONTACT_PARTS]
        self.contact_task = ContactTask(
            self.penetration_task, part_bodies, config.contact_weight, config.contact_target_m
        )
        # Contact part of each probe sphere (-1: none, e.g. the wrist).
        self._part_of_probe = np.full(self.penetration_task.k, -1)
        for part, idx in enumerate(self.contact_task.parts):
            self._part_of_probe[idx] = part
        # The palm-frame site's pose in the wrist frame (rigid), for the initialisation.
        self.configuration.update(self.neutral)
        sid = self.model.site(PALM_FRAME_SITE).id
        self._palm_in_wrist = (
            self.configuration.data.site_xmat[sid].reshape(3, 3).copy(),
            self.configuration.data.site_xpos[sid].copy(),
        )
        self.palm_task.set_target(
            mink.SE3.from_rotation_and_translation(
                mink.SO3.from_matrix(self._palm_in_wrist[0]), self._palm_in_wrist[1]
            )
        )

    def _wrist_dofs(self) -> NDArray[np.int_]:
        body = self.model.body(WRIST_BODY).id
        joints = np.flatnonzero(self.model.jnt_bodyid == body)
        return self.model.jnt_dofadr[joints]

    def _neutral(self) -> NDArray[np.float64]:
        """The relaxed hand: wrist at 0, every finger joint at the middle of its range,
        each distal J0 then put on its coupling line (tendon length at its range centre).

        Starting half-closed rather than open halves the iterations natural grasps need
        and avoids the poorer local minima an open start falls into.
        """
        q = np.zeros(self.model.nq)
        lim = self.model.jnt_limited.astype(bool)
        adr = self.model.jnt_qposadr[lim]
        q[adr] = self.model.jnt_range[lim].mean(axis=1)
        c = self.coupling
        centre = 0.5 * (c.lower + c.upper)
        for row in range(len(c.names)):
            a = c.qpos_matrix[row]
            j0 = int(np.flatnonzero(a > 0)[0])  # the distal joint: positive coefficient
            q[j0] += (centre[row] - a @ q) / a[j0]
        q[adr] = np.clip(q[adr], *self.model.jnt_range[lim].T)
        return q

    def initial_wrist(self, keypoints: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """Wrist pose (R, p) in the object frame that puts the Shadow palm frame on the
        MANO palm frame of ``keypoints`` (21, 3)."""
        r_palm, o_palm = palm_frame(keypoints)
        r_site, o_site = self._palm_in_wrist
        r_w = r_palm @ r_site.T
        return r_w, o_palm - r_w @ o_site

    def set_targets(self, targets: NDArray[np.float64]) -> None:
        """Set the 21 site targets (21, 3) in the solve frame (the initial wrist frame)."""
        self.keypoint_task.set_targets(targets)

    def fit(
        self,
        keypoints: ArrayLike,
        sdf: SignedDistance | None = None,
        *,
        grasp_id: str | None = None,
        object_name: str | None = None,
        contacts: ArrayLike | None = None,
    ) -> ShadowFit:
        """Fit one grasp.

        Args:
            keypoints: (21, 3) MANO keypoints in the object frame, metres.
            sdf: Optional signed distance of the object (object frame) for the
                penetration loss; see :func:`retarget.geometry.as_signed_distance`.
            grasp_id: Stored in the result.
            object_name: Stored in the result.
            contacts: With ``sdf``: which of the 16 MANO parts
                (:data:`retarget.CONTACT_PARTS` order) the contact stage puts on the
                surface, (16,) bools; default: those the keypoints put within
                ``contact_threshold_m`` (:func:`retarget.mano_contacts`).

        Returns:
            The fit; never raises for unreachable targets.

        Raises:
            RetargetInputError: For malformed keypoints or contacts.
        """
        kp = check_keypoints(keypoints, batched=False)
        if contacts is not None:
            contacts = np.asarray(contacts)
            if contacts.shape != (len(CONTACT_PARTS),) or contacts.dtype != bool:
                raise RetargetInputError(
                    f"contacts must be {len(CONTACT_PARTS)} bools (retarget.CONTACT_PARTS "
                    f"order), got {contacts.dtype} {contacts.shape}"
                )
            if sdf is None:
                raise RetargetInputError("contacts need the object: pass sdf as well")
        return self._fit(kp, sdf, None, grasp_id, object_name, contacts)

    def _fit(
        self,
        kp: NDArray[np.float64],
        sdf: SignedDistance | None,
        previous: NDArray[np.float64] | None,
        grasp_id: str | None,
        object_name: str | None,
        contacts: NDArray[np.bool_] | None = None,
    ) -> ShadowFit:
        """Fit validated keypoints; ``previous`` (object-frame qpos) warm-starts the solve
        and anchors the velocity task (sequences); ``contacts`` overrides the MANO
        contacts found from the keypoints."""
        cfg = self.config
        targets = targets_from_keypoints(kp, cfg)
        r_w, p_w = self.initial_wrist(kp)
        self.set_targets((targets - p_w) @ r_w)
        configuration = self.configuration
        tasks = self.tasks
        if previous is None:
            configuration.update(self.neutral)
        else:
            start = previous.copy()
            r_prev, p_prev = wrist_pose(previous)
            start[0:6] = wrist_qpos(r_w.T @ r_prev, r_w.T @ (p_prev - p_w))
            configuration.update(start)
            if cfg.velocity_weight > 0:
                self.velocity_task.set_target(start)
                tasks = [*tasks, self.velocity_task]
        iterations, failed = self._iterate(tasks, cfg.max_iterations)
        gaps = None
        penetration = 0.0
        if sdf is not None:
            if contacts is None:
                contacts = mano_contacts(kp, sdf, cfg.contact_threshold_m)
            # The object in the solve frame: only the hulls near the hand are transformed.
            near = self._near_hulls(sdf, r_w, p_w, _STAGE_REACH_M)
            self._set_object(
                transformed(sdf if near is None else sdf.subset(near), r_w, p_w), contacts
            )
            if cfg.contact_iterations and not failed:
                stage = [*tasks, self.penetration_task, self.contact_task]
                if cfg.contact_wrist_weight > 0:
                    self.wrist_task.set_target(configuration.q)
                    stage.append(self.wrist_task)
                more, failed = self._iterate(
                    stage, cfg.contact_iterations, cfg.contact_step, self._contacts_met
                )
                iterations += more
            if near is not None:
                now = self._near_hulls(sdf, r_w, p_w, sdf.exact_within_m)
                if now is not None and not np.isin(now, near).all():  # near one left out
                    self.penetration_task.set_sdf(transformed(sdf, r_w, p_w))
            gaps = self.contact_task.part_gaps(configuration)
            penetration = self.penetration_task.depth(configuration)
            self.penetration_task.set_sdf(None)
        q_local = configuration.q
        residuals = np.linalg.norm(
            self.keypoint_task.site_positions(configuration) - self.keypoint_task.targets, axis=1
        )
        r_l, p_l = wrist_pose(q_local)
        qpos = q_local.copy()
        qpos[0:6] = wrist_qpos(r_w @ r_l, r_w @ p_l + p_w)
        unreachable = failed or bool(residuals[list(TIP_KEYPOINTS)].max() > cfg.unreachable_tip_m)
        return ShadowFit(
            qpos=qpos,
            residuals=residuals,
            max_limit_violation=limit_violation(self.model, qpos),
            coupling_violation=float(self.coupling.violation(qpos).max()),
            iterations=iterations,
            unreachable=unreachable,
            penetration=penetration,
            id=grasp_id,
            object=object_name,
            keypoints=kp,
            contacts=contacts,
            contact_gaps=gaps,
        )

    def _near_hulls(
        self, sdf: SignedDistance, r_w: NDArray, p_w: NDArray, within_m: float
    ) -> NDArray[np.int_] | None:
        """The hulls of a :class:`HullSDF` (object frame) within ``within_m`` of the hand's
        probes at the current configuration (solve frame, ``x_object = r_w x + p_w``);
        None to use the object whole (another signed distance, or no hull that near: the
        hand is far from the object)."""
        if not isinstance(sdf, HullSDF):
            return None
        probes = self.penetration_task.probe_positions(self.configuration) @ r_w.T + p_w
        near = sdf.near_hulls(probes, within_m)
        return near if near.size else None

    def _set_object(self, sdf: SignedDistance, contacts: NDArray[np.bool_]) -> None:
        """Arm the contact stage: the object (solve frame) and its contact parts."""
        cfg = self.config
        self.penetration_task.set_sdf(sdf)
        on = (self._part_of_probe >= 0) & contacts[np.maximum(self._part_of_probe, 0)]
        self.penetration_task.set_allowance(
            np.where(on, cfg.contact_allowance_m, -cfg.penetration_clearance_m)
        )
        self.penetration_task.set_weights(
            np.where(on, cfg.contact_penetration_weight, cfg.penetration_weight)
        )
        self.contact_task.set_active(contacts)

    def _contacts_met(self) -> bool:
        """Whether every contact link is within ``contact_tolerance_m`` of its target gap
        and no probe reaches more than that beyond its allowance."""
        tol = self.config.contact_tolerance_m
        configuration = self.configuration
        gap_error = self.contact_task.compute_error(configuration)
        depth = self.penetration_task.compute_error(configuration)
        return bool(np.abs(gap_error).max() <= tol and depth.max() <= tol)

    def _iterate(
        self,
        tasks: list[mink.Task],
        budget: int,
        step: float = 1.0,
        done: Callable[[], bool] | None = None,
    ) -> tuple[int, bool]:
        """Run up to ``budget`` IK iterations, each taking ``step`` of its Gauss-Newton step,
        stopping early when the steps get small or ``done()`` holds; return (iterations,
        whether the QP failed)."""
        cfg = self.config
        configuration = self.configuration
        for i in range(budget):
            if done is not None and done():
                return i, False
            try:
                v = solve_step(configuration, tasks, self.limits, cfg.damping, cfg.solver)
            except mink.NoSolutionFound:
                return i, True
            configuration.integrate_inplace(v, step)
            if step * np.max(np.abs(v)) < cfg.step_tol_rad:
                return i + 1, False
        return budget, False

    def fit_many(
        self,
        keypoints: ArrayLike,
        sdfs: Sequence[SignedDistance | None] | SignedDistance | None = None,
        *,
        ids: Sequence[str | None] | None = None,
        objects: Sequence[str | None] | None = None,
        progress: bool = False,
    ) -> list[ShadowFit]:
        """Fit a batch (N, 21, 3) of grasps; ``sdfs`` is one geometry or one per grasp.

        Args:
            keypoints: (N, 21, 3) MANO keypoints in their object frames, metres.
            sdfs: None, one signed distance for all, or a sequence of N (items may be None).
            ids: Optional N grasp ids stored in the results.
            objects: Optional N object names stored in the results.
            progress: Show a progress bar (tqdm) on stderr.
        """
        kp = check_keypoints(keypoints, batched=True)
        n = kp.shape[0]
        if sdfs is None or callable(sdfs):
            per = [sdfs] * n
        else:
            per = list(sdfs)
            if len(per) != n:
                raise RetargetInputError(f"got {len(per)} object geometries for {n} grasps")
        ids = [None] * n if ids is None else list(ids)
        objects = [None] * n if objects is None else list(objects)
        if len(ids) != n or len(objects) != n:
            raise RetargetInputError(f"ids/objects must have one entry per grasp ({n})")
        rows = range(n)
        if progress:
            from tqdm import tqdm

            rows = tqdm(rows, desc="retarget", unit="grasp")
        return [self.fit(kp[i], per[i], grasp_id=ids[i], object_name=objects[i]) for i in rows]

    def fit_sequence(
        self,
        keypoints: ArrayLike,
        sdf: SignedDistance | None = None,
        *,
        progress: bool = False,
    ) -> list[ShadowFit]:
        """Fit the frames of a motion (T, 21, 3) in order, each from the last.

        Frame 0 is fitted as :meth:`fit` does. Every later frame starts from the previous
        frame's configuration (its wrist pose moved into the new frame's solve frame) and
        adds a velocity task: the change of every joint from the previous frame, weighted
        by ``RetargetConfig.velocity_weight`` (per radian; per metre for the wrist
        translation). That keeps the fit on one branch of the hand's many near-equal
        solutions (the thumb has several) instead of jumping between them.

        Args:
            keypoints: (T, 21, 3) MANO keypoints per frame, metres (any fixed frame).
            sdf: Optional object (the same frame) for the contact stage of every frame.
            progress: Show a progress bar (tqdm) on stderr.

        Returns:
            One :class:`ShadowFit` per frame, ``id`` the frame index.
        """
        kp = check_keypoints(keypoints, batched=True)
        rows = range(kp.shape[0])
        if progress:
            from tqdm import tqdm

            rows = tqdm(rows, desc="retarget", unit="frame")
        fits: list[ShadowFit] = []
        for t in rows:
            previous = fits[-1].qpos if fits else None
            fits.append(self._fit(kp[t], sdf, previous, str(t), None))
        return fits
