"""Optimisation-based grasp synthesis for the MANO-like hand (torch, CPU).

Each round of ``batch`` candidates runs three stages:

1. Placement (:meth:`GraspSynthesizer._initial`): palm facing the object at random points
   of its convex hull (approach tilted up to 20 deg), 8 cm out; roll random or with the
   fingers across the object's long axis; a power pre-shape (flat fingers, thumb back:
   the palm touches first) or a precision one (digits curled towards each other).
2. Approach and close (:meth:`GraspSynthesizer._close`, GraspIt-style auto-grasp): slide
   along the palm normal until the first touch, then flex every digit along a closing
   synergy; a phalanx that presses ``target_depth_m`` into the object stops the hinges
   proximal to it, the distal ones go on, so digits wrap around the object.
3. Refinement (:meth:`GraspSynthesizer._optimise`): Adam on the wrist rotation and
   position and the 45 finger hinges (projected into the MuJoCo joint ranges after each
   step), minimising (distances in mm)

       E = w_contact        · Σ_g a_g · sqrt((d_g + depth_g)² + 1)      contact attraction
         + w_penetration    · Σ_p relu(-(sdf(p) - r_p) - tol_p)²         hand in object
         + w_object_in_hand · Σ_x relu(-h(x) - tol)²                     object in hand
         + w_force_closure  · |Σ_i λ_i n_i|² + |Σ_i λ_i (c_i - com) × n_i / L|²
         + w_gravity        · |Σ_i μ_i n_i - n_palm|² + |Σ_i μ_i (c_i - com) × n_i / L|²
         + w_cage           · Σ_digits a_g · relu(5 - dig_g) / 10
         + w_pad            · Σ_i s_i · relu(n_i · pad_i + 0.5)²
         + w_self_collision · Σ overlap(capsules of different digits)²
         + w_pose_prior     · Σ W ⊙ (q - q_relaxed)²

   with g the contact groups (thumb..pinky: their middle and distal phalanges; palm),
   d_g their soft-min signed distance to the object, a_g the style's attraction weights,
   depth_g the press depth (``target_depth_m`` for digits so the position-controlled hand
   squeezes, 0 for the palm, which would push the object out); p the hand's axis and palm
   samples (capsule radius r_p, tolerance ``penetration_tolerance_m``, palm
   ``palm_penetration_tolerance_m``); x object surface samples and h the hand's signed
   distance there (capsules and palm hull); i the 16 contact sites (each capsule's and
   the palm's nearest sample c_i, object normal n_i from the distance field, soft contact
   indicator s_i); λ (softmax) and μ (softplus) jointly optimised force weights; dig_g how
   deep digit g would dig into the object if it moved 5, 10 or 20 mm along the palm
   normal, out of the palm (the direction it hangs in the lift test, palm down): digits
   that would block it cage the object; pad_i the pad direction of site i's phalanx.

Candidates are then measured exactly (:func:`~semgrasp_env.synthesis.contact.
analyze_contacts`) and kept when they penetrate at most ``max_penetration_m``, touch with
at least ``min_fingers`` fingers including the thumb, their contacts can balance gravity
along the palm normal in friction cones, and they pass the physics check
(``SynthesisConfig.physics_check``: the MANO lift environment's scripted lift, or the
:class:`~semgrasp_env.synthesis.physics.HoldTest`). Later rounds draw the power/precision
styles by their pass rates so far. Kept grasps are chosen by energy with a minimum spread
of palm directions and positions.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from semgrasp_env._threads import torch_threads
from semgrasp_env.errors import SemGraspError
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.mano.constants import JOINT_RANGES, REST_JOINTS
from semgrasp_env.mano.kinematics import euler_to_rotvec
from semgrasp_env.mano.kinematics import keypoints as mano_keypoints
from semgrasp_env.synthesis.config import SynthesisConfig
from semgrasp_env.synthesis.contact import ContactAnalysis, analyze_contacts, gravity_residual
from semgrasp_env.synthesis.hand import PALM, fk_torch, hand_geometry, rotvec_matrix
from semgrasp_env.synthesis.lift_check import LiftCheck
from semgrasp_env.synthesis.physics import HoldTest
from semgrasp_env.synthesis.target import GraspTarget

__all__ = [
    "RELAXED_POSE_EULER",
    "CandidateReport",
    "GraspSynthesizer",
    "SynthesisError",
    "SynthesisResult",
]

_DEG = np.pi / 180.0

#: Relaxed grasping pose: intrinsic XYZ Euler angles (15, 3) of MANO joints 1..15 (rad).
RELAXED_POSE_EULER = np.zeros((15, 3))
for _j in (0, 3, 6, 9):  # MCP
    RELAXED_POSE_EULER[_j, 2] = 25 * _DEG
for _j in (1, 4, 7, 10):  # PIP
    RELAXED_POSE_EULER[_j, 2] = 30 * _DEG
for _j in (2, 5, 8, 11):  # DIP
    RELAXED_POSE_EULER[_j, 2] = 20 * _DEG
RELAXED_POSE_EULER[12] = np.array([45.0, -15.0, 0.0]) * _DEG  # thumb CMC: opposed
RELAXED_POSE_EULER[13] = np.array([0.0, 0.0, 15.0]) * _DEG
RELAXED_POSE_EULER[14] = np.array([0.0, 0.0, 15.0]) * _DEG
RELAXED_POSE_EULER.flags.writeable = False

#: Per-hinge weights of the pose prior (twist, spread, flexion) for fingers; thumb lower.
_PRIOR_W = np.tile(np.array([1.0, 0.3, 0.02]), (15, 1))
_PRIOR_W[12:] = 0.05

#: Margin kept inside the joint ranges so qpos() never clips (rad).
_RANGE_MARGIN = 1e-4

#: Pairs of contact groups whose capsules must not overlap (thumb=0 .. pinky=4).
_SELF_PAIRS = ((1, 2), (2, 3), (3, 4), (0, 1), (0, 2), (1, 3))

#: Share of the approach points drawn on a "handle" part, for objects that have one.
_HANDLE_SHARE = 0.5

#: Approach: start distance of the anchor from the hull, step and largest travel along
#: the palm normal (metres).
_APPROACH_START_M = 0.08
_APPROACH_STEP_M = 0.002
_APPROACH_MAX_M = 0.14

#: Pre-shapes (15, 3) intrinsic XYZ Euler angles of MANO joints 1..15 (rad). Power: flat
#: fingers (the palm touches first), thumb turned back; precision: fingers and thumb
#: curled towards each other (their tips touch first).
_PRESHAPE_POWER = np.zeros((15, 3))
_PRESHAPE_POWER[[0, 3, 6, 9], 2] = -5 * _DEG
_PRESHAPE_POWER[12] = np.array([-20.0, -20.0, 0.0]) * _DEG
_PRESHAPE_PRECISION = np.zeros((15, 3))
_PRESHAPE_PRECISION[:12, 2] = np.tile([20.0, 20.0, 10.0], 4) * _DEG
_PRESHAPE_PRECISION[12] = np.array([40.0, -20.0, 0.0]) * _DEG
_PRESHAPE_PRECISION[13:, 2] = 10 * _DEG
#: Closing: steps, step per synergy unit (rad), and the synergy (15, 3): per MANO joint
#: 1..15, hinge x/y/z rates. Fingers flex MCP/PIP/DIP (z); the thumb opposes at the CMC
#: (x, z) and flexes its MCP and IP (z).
_CLOSE_STEPS = 60
_CLOSE_STEP_RAD = 2.0 * np.pi / 180.0
_CLOSE_SYNERGY = np.zeros((15, 3))
_CLOSE_SYNERGY[:12, 2] = np.tile([1.0, 1.0, 0.8], 4)
_CLOSE_SYNERGY[12] = [1.0, 0.0, 0.5]
_CLOSE_SYNERGY[13, 2] = 0.6
_CLOSE_SYNERGY[14, 2] = 0.8


def _capsule_chains(capsule_body: NDArray[np.int64]) -> NDArray[np.bool_]:
    """(15 capsules, 15 hinges) mask: hinges at or proximal to each capsule's body."""
    from semgrasp_env.mano.constants import PARENTS

    chain = np.zeros((len(capsule_body), 15), dtype=bool)
    for c, body in enumerate(capsule_body):
        j = int(body)
        while j > 0:
            chain[c, j - 1] = True
            j = PARENTS[j]
    return chain


#: Object shifts along the palm normal (metres) and the digging depth (mm) per digit that
#: the cage term asks for.
_CAGE_SHIFTS_M = (0.005, 0.01, 0.02)
_CAGE_GOAL_MM = 5.0

#: MANO joints of the middle and distal phalanges of each digit (the attracted parts).
_DISTAL_BODIES = (2, 3, 5, 6, 8, 9, 11, 12, 14, 15)

#: Pad direction (out of the finger pad) in each finger's joint frames; thumb, fingers.
_PAD_FINGER = np.array([0.0, -1.0, 0.0])
_PAD_THUMB = np.array([0.0, -1.0, -0.5]) / np.linalg.norm([0.0, -1.0, -0.5])


class SynthesisError(SemGraspError):
    """Synthesis could not produce the requested grasps."""


class CandidateReport(NamedTuple):
    """Quality of one kept grasp.

    Attributes:
        energy: Final energy of its candidate.
        penetration_m: Deepest penetration into the object (metres).
        fingers_in_contact: Fingers closer than the contact threshold.
        palm_contact: Whether the palm touches the object.
        gravity_residual: Unbalanced fraction of the gravity wrench (0 = held).
        physics: The physics check it passed: "lift" (the MANO lift env's scripted lift),
            "hold" (:class:`~semgrasp_env.synthesis.physics.HoldTest`) or "none".
        physics_slide_m: Largest object slide relative to the hand in that check, metres
            (NaN for "none").
        analysis: Full contact analysis.
    """

    energy: float
    penetration_m: float
    fingers_in_contact: tuple[str, ...]
    palm_contact: bool
    gravity_residual: float
    physics: str
    physics_slide_m: float
    analysis: ContactAnalysis


class SynthesisResult(NamedTuple):
    """Result of :meth:`GraspSynthesizer.synthesize`.

    Attributes:
        grasps: The kept grasps (MANO form, object frame, no text yet), best first.
        reports: Quality of each kept grasp.
        candidates: Number of candidates optimised.
        accepted: Number of candidates that passed the checks (before diversity).
        seconds: Wall-clock time, seconds.
    """

    grasps: list[ReferenceGrasp]
    reports: list[CandidateReport]
    candidates: int
    accepted: int
    seconds: float


class GraspSynthesizer:
    """Optimises MANO-like hand grasps on objects (see the module docstring for the energy).

    Args:
        config: Settings; defaults to ``SynthesisConfig()``.
    """

    def __init__(self, config: SynthesisConfig | None = None) -> None:
        cfg = config if config is not None else SynthesisConfig()
        if not isinstance(cfg, SynthesisConfig):
            raise SemGraspError(f"config must be a SynthesisConfig, got {type(cfg).__name__}")
        self.config = cfg
        self.geometry = hand_geometry()
        palm_v = self.geometry.palm_vertices
        palmar = palm_v[palm_v[:, 1] < np.median(palm_v[:, 1])]
        #: Palm centre on the palmar face, palm (joint 0) frame.
        self.palm_center_local = palmar.mean(axis=0)

    # -----------------------------------------------------------------------------------
    def synthesize(
        self,
        target: GraspTarget,
        n: int,
        *,
        seed: int = 0,
        id_prefix: str | None = None,
        progress: Callable[[int, int], None] | None = None,
    ) -> SynthesisResult:
        """Synthesise ``n`` diverse grasps of ``target``.

        Args:
            target: The object.
            n: Number of grasps wanted.
            seed: Random seed; the same seed (and config) gives the same grasps.
            id_prefix: Grasp ids are ``f"{id_prefix}-{k:03d}"``; default: the target label.
            progress: Called as ``progress(kept_so_far, n)`` after each round.

        Raises:
            SynthesisError: Fewer than ``n`` grasps passed the checks within ``max_rounds``.
        """
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise SemGraspError(f"n must be a positive integer, got {n!r}")
        import torch

        start = time.perf_counter()
        cfg = self.config
        prefix = id_prefix or target.label.replace(" ", "_")
        rng = np.random.default_rng(seed)
        hold = self._hold_test(target)
        accepted: list[tuple[float, dict, CandidateReport]] = []
        tried = np.zeros(2)  # power, precision candidates
        passed = np.zeros(2)
        candidates = 0
        with torch_threads(1):
            torch.manual_seed(seed)
            hull_pts, hull_n = _hull_samples(target.mesh, rng)
            handle_pts, handle_n = _handle_samples(target)
            if len(handle_pts):
                # Objects with a handle: a share of the approaches aim at the handle.
                k = round(_HANDLE_SHARE / (1.0 - _HANDLE_SHARE) * len(hull_pts))
                pick = rng.choice(len(handle_pts), size=k, replace=True)
                hull_pts = np.concatenate([hull_pts, handle_pts[pick]])
                hull_n = np.concatenate([hull_n, handle_n[pick]])
            for _ in range(cfg.max_rounds):
                # Sample styles by their pass rates so far (Laplace-smoothed).
                rate = (passed + 1.0) / (tried + 2.0)
                p_power = float(np.clip(rate[0] / rate.sum(), 0.2, 0.9))
                init = self._initial(target, hull_pts, hull_n, rng, p_power=p_power)
                init = self._close(target, init)
                result = self._optimise(target, init)
                kept = []
                for k in range(cfg.batch):
                    params = {key: v[k] for key, v in result["params"].items()}
                    report = self._check(target, params, float(result["energy"][k]))
                    if report is not None:
                        kept.append((k, params, report))
                for k, params, report in self._physics(target, kept, hold, candidates):
                    passed[0 if init["power"][k] else 1] += 1
                    accepted.append((report.energy, params, report))
                tried += [np.sum(init["power"]), np.sum(~init["power"])]
                candidates += cfg.batch
                chosen = self._diverse(accepted, n)
                if progress is not None:
                    progress(min(len(chosen), n), n)
                if len(chosen) >= n:
                    break
        chosen = self._diverse(accepted, n)
        if len(chosen) < n:
            raise SynthesisError(
                f"only {len(chosen)} of {n} grasps of {target.name!r} passed the checks "
                f"after {candidates} candidates; raise SynthesisConfig.max_rounds or "
                "batch, or check that the object is hand-sized and in metres"
            )
        grasps, reports = [], []
        for k, (_, params, report) in enumerate(chosen):
            grasps.append(
                ReferenceGrasp(
                    id=f"{prefix}-{k:03d}",
                    object=target.name,
                    global_orient=params["global_orient"],
                    transl=params["transl"],
                    hand_pose=params["hand_pose"],
                )
            )
            reports.append(report)
        return SynthesisResult(
            grasps, reports, candidates, len(accepted), time.perf_counter() - start
        )

    def _hold_test(self, target: GraspTarget) -> HoldTest | None:
        check = self.config.physics_check
        if check == "none" or target.hulls is None:
            return None
        if check == "lift" and target.in_registry:
            return None
        return HoldTest(target.hulls, mass_kg=target.mass_kg, friction=target.friction)

    def _physics(self, target: GraspTarget, kept: list, hold: HoldTest | None, offset: int):
        """Keep the candidates that pass the physics check (lift, hold or none)."""
        cfg = self.config
        if not kept:
            return []
        if cfg.physics_check == "lift" and target.in_registry:
            grasps = [
                ReferenceGrasp(id=f"candidate-{offset + k}", object=target.name, **params)
                for k, params, _ in kept
            ]
            from semgrasp_env.envs.physics import PhysicsConfig

            physics = PhysicsConfig(cone=cfg.lift_cone, impratio=cfg.lift_impratio)
            check = LiftCheck(seed=offset, object_mass=target.mass_kg, physics=physics)
            outcomes = check(grasps)
            return [
                (k, params, report._replace(physics="lift", physics_slide_m=o.max_slide_m))
                for (k, params, report), o in zip(kept, outcomes, strict=True)
                if o.success
            ]
        if hold is None:
            return kept
        out = []
        for k, params, report in kept:
            result = hold(
                params["global_orient"],
                params["transl"],
                params["hand_pose"],
                seconds=cfg.hold_seconds,
                max_slide_m=cfg.hold_max_slide_m,
            )
            if result.held:
                out.append(
                    (k, params, report._replace(physics="hold", physics_slide_m=result.max_slide_m))
                )
        return out

    # -----------------------------------------------------------------------------------
    def _initial(self, target: GraspTarget, hull_pts, hull_n, rng, p_power: float = 0.5) -> dict:
        """Initial hands: palm facing the object at random convex-hull points.

        Power candidates put the distal palm (below the middle knuckle) on the surface with
        the fingers half open; precision candidates put the point between the thumb and
        the index/middle fingertips just inside the surface, palm clear of the object.
        """
        cfg = self.config
        B = cfg.batch
        pick = rng.choice(len(hull_pts), size=B, replace=False)
        normals = hull_n[pick]
        # Tilt the approach by up to 20 degrees for variety.
        tilt = Rotation.from_rotvec(_random_tangent(normals, rng) * rng.uniform(0, 20, (B, 1))
                                    * _DEG)  # fmt: skip
        normals = tilt.apply(normals)
        roll = rng.uniform(0.0, 2.0 * np.pi, B)
        # Half the candidates wrap their fingers around the object's long axis.
        aligned = rng.random(B) < 0.5
        roll_jitter = rng.normal(0.0, 15 * _DEG, B) + np.pi * (rng.random(B) < 0.5)
        power = rng.random(B) < p_power
        axis = _long_axis(target.mesh)

        q = np.where(power[:, None, None], _PRESHAPE_POWER, _PRESHAPE_PRECISION)
        q = q + rng.normal(0.0, 3 * _DEG, q.shape)
        lo, hi = JOINT_RANGES[..., 0] + _RANGE_MARGIN, JOINT_RANGES[..., 1] - _RANGE_MARGIN
        q = np.clip(q, lo, hi)
        # Anchors in the palm frame (hand at the origin, identity rotation): the distal palm
        # for power grasps, the point between thumb and fingertips for precision grasps.
        kp = mano_keypoints(np.zeros((B, 3)), -REST_JOINTS[0], euler_to_rotvec(q).reshape(B, 45))
        middle_knuckle = kp[:, 9]
        power_anchor = middle_knuckle + 0.35 * (kp[:, 0] - middle_knuckle)
        power_anchor[:, 1] = self.palm_center_local[1]
        pinch_anchor = 0.5 * kp[:, 4] + 0.25 * (kp[:, 8] + kp[:, 12])
        anchor = np.where(power[:, None], power_anchor, pinch_anchor)
        # Start clear of the object; the approach stage moves in until the first touch.
        offset = np.full(B, _APPROACH_START_M)

        rots = np.empty((B, 3, 3))
        for k in range(B):
            n = normals[k]
            t1 = _perpendicular(n)
            t2 = np.cross(n, t1)
            u = np.cos(roll[k]) * t1 + np.sin(roll[k]) * t2  # finger direction
            across = np.cross(axis, n)
            if aligned[k] and np.linalg.norm(across) > 0.3:
                across /= np.linalg.norm(across)
                u = Rotation.from_rotvec(n * roll_jitter[k]).apply(across)
            ex, ey = -u, n
            rots[k] = np.stack([ex, ey, np.cross(ex, ey)], axis=1)
        anchor_world = hull_pts[pick] + normals * offset[:, None]
        wrist = anchor_world - np.einsum("bij,bj->bi", rots, anchor)
        attract = np.ones((B, 6))
        attract[:, PALM] = np.where(power, 0.5, 0.0)
        weak = rng.random((B, 2)) < np.where(power, 0.1, 0.6)[:, None]
        attract[:, 3:5] = np.where(weak, 0.1, 1.0)
        return {"rot": rots, "wrist": wrist, "q": q, "attract": attract, "power": power}

    # -----------------------------------------------------------------------------------
    def _close(self, target: GraspTarget, init: dict) -> dict:
        """Approach along the palm normal until contact, then close the digits.

        GraspIt-style auto-grasp: every hinge of a digit flexes along a closing synergy in
        small steps; when a phalanx capsule presses ``target_depth_m`` into the object,
        the hinges proximal to it (its own included) stop and the distal ones go on, so
        digits wrap around the object. Works on the batch at once (torch, no gradients).
        """
        import torch

        cfg = self.config
        geo = self.geometry
        dt = torch.float64
        B = cfg.batch
        with torch.no_grad():
            rot0 = torch.tensor(init["rot"], dtype=dt)
            wrist = torch.tensor(init["wrist"], dtype=dt)
            q = torch.tensor(init["q"], dtype=dt)
            sb = torch.tensor(geo.sample_body)
            local = torch.tensor(geo.sample_local, dtype=dt)
            radius = torch.tensor(geo.sample_radius, dtype=dt)
            fidx = torch.tensor(np.flatnonzero(geo.sample_capsule >= 0))
            fcaps = torch.tensor(geo.sample_capsule[geo.sample_capsule >= 0])

            def distances(wr, qq):
                rot, pos = fk_torch(rot0, wr, qq)
                P = pos[:, sb] + torch.einsum("bpij,pj->bpi", rot[:, sb], local)
                return target.sdf.torch(P) - radius  # (B, P)

            # Approach: slide along the palm normal until the first touch.
            normal = -rot0[:, :, 1]  # palm normal, pointing into the object
            travel = torch.zeros(B, dtype=dt)
            moving = torch.ones(B, dtype=torch.bool)
            for _ in range(int(_APPROACH_MAX_M / _APPROACH_STEP_M)):
                d = distances(wrist + travel[:, None] * normal, q).amin(1)
                moving &= d > 0.0
                if not moving.any():
                    break
                travel = travel + moving.to(dt) * _APPROACH_STEP_M
            wrist = wrist + travel[:, None] * normal

            # Close: joints flex along the synergy until their distal capsules press.
            lo = torch.tensor(JOINT_RANGES[..., 0] + _RANGE_MARGIN, dtype=dt)
            hi = torch.tensor(JOINT_RANGES[..., 1] - _RANGE_MARGIN, dtype=dt)
            syn = torch.tensor(_CLOSE_SYNERGY, dtype=dt)
            active = torch.ones(B, 15, dtype=torch.bool)
            # chain[c, j]: hinge j (MANO joint j + 1) is proximal to or drives capsule c.
            chain = torch.tensor(_capsule_chains(geo.capsule_body))
            press = -cfg.target_depth_m
            for _ in range(_CLOSE_STEPS):
                d = distances(wrist, q)
                cap_d = torch.full((B, 15), np.inf, dtype=dt).scatter_reduce(
                    1, fcaps.expand(B, -1), d[:, fidx], reduce="amin", include_self=True
                )
                hit = cap_d < press  # (B, 15)
                blocked = (hit.to(dt) @ chain.to(dt)) > 0  # (B, 15)
                active &= ~blocked
                if not active.any():
                    break
                step = syn * _CLOSE_STEP_RAD * active[..., None].to(dt)
                q = torch.minimum(torch.maximum(q + step, lo), hi)
        out = dict(init)
        out["wrist"] = wrist.numpy()
        out["q"] = q.numpy()
        return out

    # -----------------------------------------------------------------------------------
    def _optimise(self, target: GraspTarget, init: dict) -> dict:
        import torch

        cfg = self.config
        w = cfg.weights
        geo = self.geometry
        dt = torch.float64
        B = cfg.batch
        R_init = torch.tensor(init["rot"], dtype=dt)
        omega = torch.zeros(B, 3, dtype=dt, requires_grad=True)
        wrist = torch.tensor(init["wrist"], dtype=dt, requires_grad=True)
        q = torch.tensor(init["q"], dtype=dt, requires_grad=True)
        lam = torch.zeros(B, 16, dtype=dt, requires_grad=True)
        grav = torch.zeros(B, 16, dtype=dt, requires_grad=True)
        attract = torch.tensor(init["attract"], dtype=dt)
        lo = torch.tensor(JOINT_RANGES[..., 0] + _RANGE_MARGIN, dtype=dt)
        hi = torch.tensor(JOINT_RANGES[..., 1] - _RANGE_MARGIN, dtype=dt)
        q_nat = torch.tensor(np.array(RELAXED_POSE_EULER), dtype=dt)
        prior_w = torch.tensor(_PRIOR_W, dtype=dt)

        sb = torch.tensor(geo.sample_body)
        local = torch.tensor(geo.sample_local, dtype=dt)
        radius = torch.tensor(geo.sample_radius, dtype=dt)
        group = geo.sample_group
        masks = [torch.tensor(np.flatnonzero(group == g)) for g in range(6)]
        # Attraction acts on the two distal phalanges of each digit (pads), and the palm.
        distal = np.isin(geo.sample_body, _DISTAL_BODIES) | (group == PALM)
        pull = [torch.tensor(np.flatnonzero((group == g) & distal)) for g in range(6)]
        cb = torch.tensor(geo.capsule_body)
        ca = torch.tensor(geo.capsule_a, dtype=dt)
        cbv = torch.tensor(geo.capsule_b, dtype=dt)
        cr = torch.tensor(geo.capsule_radius, dtype=dt)
        planes = torch.tensor(geo.palm_planes, dtype=dt)
        obj_pts = torch.tensor(_subsample(target.surface_points, 0.005), dtype=dt)
        com = torch.tensor(target.center_of_mass, dtype=dt)
        half = 0.5 * np.linalg.norm(geo.capsule_b - geo.capsule_a, axis=1)
        reach = torch.tensor(half + geo.capsule_radius + 0.002, dtype=dt)
        palm_c_local = torch.tensor(
            0.5 * (geo.palm_vertices.min(0) + geo.palm_vertices.max(0)), dtype=dt
        )
        palm_reach = float(np.max(np.linalg.norm(
            geo.palm_vertices - 0.5 * (geo.palm_vertices.min(0) + geo.palm_vertices.max(0)),
            axis=1))) + 0.002  # fmt: skip
        scale = float(max(0.03, np.max(target.mesh.extents) / 2))
        finger_pts = torch.tensor(np.flatnonzero(group != PALM))
        finger_group = torch.tensor(group[group != PALM])
        # Contact sites: the 15 capsules, then the palm; their bodies and pad directions.
        sites = [torch.tensor(np.flatnonzero(geo.sample_capsule == c)) for c in range(15)]
        sites.append(masks[PALM])
        site_body = torch.tensor([*geo.capsule_body.tolist(), 0])
        site_pad = torch.tensor(
            np.stack([_PAD_THUMB if b >= 13 else _PAD_FINGER for b in geo.capsule_body]
                     + [np.array([0.0, -1.0, 0.0])]),
            dtype=dt,
        )  # fmt: skip
        h = target.sdf.voxel
        fd = torch.tensor(np.concatenate([np.eye(3), -np.eye(3)]) * h, dtype=dt)
        mm = 1000.0
        tol = cfg.penetration_tolerance_m
        palm_tol = cfg.palm_penetration_tolerance_m
        depth = cfg.target_depth_m
        # Fingers press into the surface (the position controller then squeezes); the palm
        # only touches (pressing would push the object out of the hand).
        depth_g = torch.tensor([depth * mm] * 5 + [0.0], dtype=dt)
        tol_p = torch.where(torch.tensor(group == PALM), palm_tol * mm, tol * mm).to(dt)
        thr = cfg.contact_threshold_m

        def energy(step_frac: float):
            R0 = rotvec_matrix(omega) @ R_init
            rot, pos = fk_torch(R0, wrist, q)
            P = pos[:, sb] + torch.einsum("bpij,pj->bpi", rot[:, sb], local)
            sd = target.sdf.torch(P) - radius  # (B, P)
            # Soft minimum (0.25 mm temperature) of each group's signed distance, mm.
            d = torch.stack(
                [-0.25 * torch.logsumexp(-sd[:, m] * mm / 0.25, dim=1) for m in pull], dim=1
            )  # (B, 6)
            e_contact = torch.sum(attract * torch.sqrt((d + depth_g) ** 2 + 1.0), dim=1)
            e_pen = torch.sum(torch.relu(-sd * mm - tol_p) ** 2, dim=1)

            # Object surface points inside the hand (only point-capsule pairs within reach).
            A = pos[:, cb] + torch.einsum("bsij,sj->bsi", rot[:, cb], ca)
            Bv = pos[:, cb] + torch.einsum("bsij,sj->bsi", rot[:, cb], cbv)
            with torch.no_grad():
                centre = 0.5 * (A + Bv)
                dist_c = torch.cdist(centre, obj_pts[None].expand(B, -1, -1))  # (B, S, N)
                bi, si, ni = torch.nonzero(dist_c < reach[None, :, None], as_tuple=True)
            a_, ab_ = A[bi, si], Bv[bi, si] - A[bi, si]
            rel = obj_pts[ni] - a_
            t = torch.clamp(torch.sum(rel * ab_, -1) / torch.sum(ab_ * ab_, -1), 0.0, 1.0)
            seg = torch.linalg.norm(rel - t[:, None] * ab_, dim=-1) - cr[si]
            e_obj = torch.zeros(B, dtype=dt).index_add(0, bi, torch.relu(-seg * mm - tol * mm) ** 2)
            with torch.no_grad():
                palm_c = wrist + torch.einsum("bij,j->bi", R0, palm_c_local)
                bi, ni = torch.nonzero(
                    torch.cdist(palm_c[:, None], obj_pts[None].expand(B, -1, -1))[:, 0]
                    < palm_reach,
                    as_tuple=True,
                )
            loc = torch.einsum("nk,nkj->nj", obj_pts[ni] - wrist[bi], R0[bi])
            palm_sd = torch.amax(loc @ planes[:, :3].T - planes[:, 3], dim=-1)
            e_obj = e_obj.index_add(0, bi, torch.relu(-palm_sd * mm - palm_tol * mm) ** 2)

            # Contact sites: the nearest sample of each capsule and of the palm.
            site_d, site_i = [], []
            for m in sites:
                x = sd[:, m].detach()
                site_d.append(x.min(dim=1).values)
                site_i.append(m[torch.argmin(x, dim=1)])
            sd_site = torch.stack(site_d, dim=1) * mm  # (B, 16)
            cpts = torch.gather(P, 1, torch.stack(site_i, dim=1)[..., None].expand(-1, -1, 3))
            # Object normals at the sites (central differences of the distance field).
            val = target.sdf.torch(cpts[:, :, None, :] + fd)
            grad = (val[..., :3] - val[..., 3:]) / (2 * h)
            n = grad / (torch.linalg.norm(grad, dim=-1, keepdim=True) + 1e-9)
            s = torch.sigmoid((thr * mm - sd_site) / 1.0)
            arm = torch.cross(cpts - com, n, dim=-1) / scale
            # Squeeze balance: a convex combination of contact normals that cancels.
            lam_w = torch.softmax(lam + torch.log(s + 1e-6), dim=1)
            e_fc = torch.sum(torch.sum(lam_w[..., None] * n, 1) ** 2, -1) + torch.sum(
                torch.sum(lam_w[..., None] * arm, 1) ** 2, -1
            )
            # Gravity: in the lift test the object hangs along the palm normal; frictionless
            # contact forces (-lambda n) must carry it without net torque.
            palm_n = R0[:, :, 1] * -1.0
            lam_g = torch.nn.functional.softplus(grav) * s
            e_grav = torch.sum((torch.sum(lam_g[..., None] * n, 1) - palm_n) ** 2, -1) + torch.sum(
                torch.sum(lam_g[..., None] * arm, 1) ** 2, -1
            )

            # Cage: if the object moved out of the palm along the palm normal (gravity in
            # the lift test) by delta, how deep would each digit dig into it? Digits that
            # would block that motion hold the object without relying on friction.
            fp = P[:, finger_pts]  # (B, F, 3)
            dig = []
            for delta in _CAGE_SHIFTS_M:
                shifted = target.sdf.torch(fp - delta * palm_n[:, None]) - radius[finger_pts]
                dig.append(torch.clamp(-shifted * mm, min=0.0, max=delta * mm))
            dig = torch.stack(dig, dim=0).amax(0)  # (B, F) deepest over shifts, mm
            block = torch.stack(
                [dig[:, finger_group == g].amax(1) for g in range(5)], dim=1
            )  # (B, 5)
            e_cage = torch.sum(attract[:, :5] * torch.relu(_CAGE_GOAL_MM - block), 1) / 10.0

            pad_dir = torch.einsum("bgij,gj->bgi", rot[:, site_body], site_pad)
            e_pad = torch.sum(s * torch.relu(torch.sum(n * pad_dir, -1) + 0.5) ** 2, dim=1)

            e_self = torch.zeros(B, dtype=dt)
            for g1, g2 in _SELF_PAIRS:
                m1, m2 = masks[g1], masks[g2]
                dist = torch.cdist(P[:, m1], P[:, m2])
                overlap = radius[m1][:, None] + radius[m2][None] - dist
                e_self = e_self + torch.sum(torch.relu(overlap * mm) ** 2, dim=(1, 2))

            e_prior = torch.sum(prior_w * (q - q_nat) ** 2, dim=(1, 2))
            terms = {
                "contact": e_contact,
                "penetration": e_pen,
                "object_in_hand": e_obj,
                "force_closure": e_fc,
                "pad": e_pad,
                "self_collision": e_self,
                "pose_prior": e_prior,
                "gravity": e_grav,
                "cage": e_cage,
            }
            # Early on, contact attraction dominates; collision terms ramp up.
            ramp = min(1.0, 0.2 + step_frac * 1.6)
            total = (
                w.contact * e_contact
                + ramp * (w.penetration * e_pen + w.object_in_hand * e_obj)
                + w.force_closure * e_fc
                + w.pad * e_pad
                + w.self_collision * e_self
                + w.pose_prior * e_prior
                + w.gravity * e_grav
                + w.cage * e_cage
            )
            return total, terms

        opt = torch.optim.Adam(
            [
                {"params": [omega], "lr": cfg.lr_rotation},
                {"params": [wrist], "lr": cfg.lr_translation},
                {"params": [q], "lr": cfg.lr_joints},
                {"params": [lam, grav], "lr": 0.1},
            ]
        )
        base_lr = [g["lr"] for g in opt.param_groups]
        iters = cfg.iterations
        for it in range(iters):
            frac = it / max(1, iters - 1)
            for g, lr in zip(opt.param_groups, base_lr, strict=True):
                g["lr"] = lr * (0.1 + 0.9 * 0.5 * (1 + np.cos(np.pi * frac)))
            total, _ = energy(frac)
            opt.zero_grad()
            total.sum().backward()
            opt.step()
            with torch.no_grad():
                q.copy_(torch.minimum(torch.maximum(q, lo), hi))
        with torch.no_grad():
            total, terms = energy(1.0)
            R0 = (rotvec_matrix(omega) @ R_init).numpy()
        euler = q.detach().numpy().copy()
        go = Rotation.from_matrix(R0).as_rotvec()
        hand_pose = euler_to_rotvec(euler).reshape(B, 45)
        transl = wrist.detach().numpy() - REST_JOINTS[0]
        return {
            "params": {"global_orient": go, "transl": transl, "hand_pose": hand_pose},
            "energy": total.numpy(),
            "terms": {k: v.numpy() for k, v in terms.items()},
        }

    # -----------------------------------------------------------------------------------
    def _check(self, target: GraspTarget, params: dict, energy: float) -> CandidateReport | None:
        """Geometric acceptance: penetration, fingers in contact, gravity wrench."""
        cfg = self.config
        a = analyze_contacts(
            target,
            params["global_orient"],
            params["transl"],
            params["hand_pose"],
            threshold_m=cfg.contact_threshold_m,
            geometry=self.geometry,
        )
        fingers = a.fingers_in_contact
        if a.penetration_m > cfg.max_penetration_m or len(fingers) < cfg.min_fingers:
            return None
        if cfg.require_thumb and "thumb" not in fingers:
            return None
        residual = gravity_residual(a, target.center_of_mass, friction=cfg.friction)
        if residual > cfg.max_gravity_residual:
            return None
        return CandidateReport(
            energy, a.penetration_m, fingers, "palm" in a.in_contact, residual, "none",
            float("nan"), a,
        )  # fmt: skip

    def _diverse(self, accepted, n: int) -> list:
        """Greedy pick keeping palm directions/positions apart (then relaxing).

        Candidates are grouped by contact signature (palm contact, fingers in contact) and
        taken round-robin over the groups, each group best energy first, so the picks mix
        grasp types (and hence instructions) where the object allows.
        """
        groups: dict[tuple, list[int]] = {}
        for i in sorted(range(len(accepted)), key=lambda i: accepted[i][0]):
            report = accepted[i][2]
            groups.setdefault((report.palm_contact, report.fingers_in_contact), []).append(i)
        ranked = sorted(groups.values(), key=lambda members: accepted[members[0]][0])
        order = [
            members[r]
            for r in range(max((len(m) for m in ranked), default=0))
            for members in ranked
            if r < len(members)
        ]
        chosen: list[int] = []
        sep = self.config.min_separation_rad
        for factor in (1.0, 0.5, 0.0):
            for i in order:
                if len(chosen) >= n:
                    break
                if i in chosen:
                    continue
                a = accepted[i][2].analysis
                ok = True
                for j in chosen:
                    b = accepted[j][2].analysis
                    angle = np.arccos(np.clip(np.dot(a.palm_normal, b.palm_normal), -1, 1))
                    moved = np.linalg.norm(
                        np.asarray(accepted[i][1]["transl"]) - accepted[j][1]["transl"]
                    )
                    if angle < factor * sep and moved < factor * 0.03:
                        ok = False
                        break
                if ok:
                    chosen.append(i)
        return [accepted[i] for i in chosen[:n]]


# ---------------------------------------------------------------------------------------
def _hull_samples(mesh: trimesh.Trimesh, rng) -> tuple[NDArray, NDArray]:
    hull = mesh.convex_hull
    pts, face = trimesh.sample.sample_surface(hull, 4000, seed=int(rng.integers(2**31)))
    return np.asarray(pts), np.asarray(hull.face_normals[face])


def _long_axis(mesh: trimesh.Trimesh) -> NDArray:
    """Unit direction of the largest extent of the mesh (principal axis of its hull)."""
    v = np.asarray(mesh.convex_hull.vertices)
    v = v - v.mean(axis=0)
    _, _, vt = np.linalg.svd(v, full_matrices=False)
    return vt[0]


def _handle_samples(target: GraspTarget) -> tuple[NDArray, NDArray]:
    """Surface samples (and outward normals) of the target's "handle" part, if it has one."""
    if target.part_at is None:
        return np.zeros((0, 3)), np.zeros((0, 3))
    pts = _subsample(target.surface_points, 0.004)
    normals = _subsample_like(target.surface_points, target.surface_normals, 0.004)
    labels = np.array([p == "handle" for p in target.parts(pts)], dtype=bool)
    return pts[labels], normals[labels]


def _subsample_like(points: NDArray, values: NDArray, spacing: float) -> NDArray:
    _, keep = np.unique(np.floor(points / spacing), axis=0, return_index=True)
    return values[np.sort(keep)]


def _perpendicular(n: NDArray) -> NDArray:
    t = np.cross(n, [0.0, 0.0, 1.0])
    if np.linalg.norm(t) < 0.1:
        t = np.cross(n, [1.0, 0.0, 0.0])
    return t / np.linalg.norm(t)


def _random_tangent(normals: NDArray, rng) -> NDArray:
    v = rng.normal(size=normals.shape)
    v -= np.sum(v * normals, axis=1, keepdims=True) * normals
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


def _subsample(points: NDArray, spacing: float) -> NDArray:
    _, keep = np.unique(np.floor(points / spacing), axis=0, return_index=True)
    return points[np.sort(keep)]
