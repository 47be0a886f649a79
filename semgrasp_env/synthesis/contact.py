"""Hand-object contact analysis of a MANO pose, with the MANO-like hand's exact geometry.

Distances are measured between the object and the hand's collision geometry (capsules and
palm hull read from the MuJoCo hand, see :mod:`semgrasp_env.synthesis.hand`):

- from dense object surface samples to each capsule (exact segment distance minus radius)
  and to the palm hull (signed distance to its facets), which finds contacts to within a
  fraction of a millimetre; and
- from the capsule axes and palm surface samples to the object's signed distance field,
  which catches hand parts buried deep inside the object.

A finger touches the object when its closest capsule is nearer than the threshold
(3 mm, the CapGrasp annotation threshold); penetration is the deepest overlap.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import nnls

from semgrasp_env.mano.constants import FINGERS
from semgrasp_env.mano.kinematics import joint_frames
from semgrasp_env.synthesis.hand import PALM, HandGeometry, hand_geometry
from semgrasp_env.synthesis.target import GraspTarget

__all__ = [
    "CONTACT_THRESHOLD_M",
    "GROUPS",
    "ContactAnalysis",
    "analyze_contacts",
    "gravity_residual",
]

#: Contact threshold of the CapGrasp annotations (metres).
CONTACT_THRESHOLD_M = 0.003

#: Names of the contact groups: the five fingers, then the palm.
GROUPS = (*FINGERS, "palm")

_PALM_CONTACTS = 4


class ContactAnalysis(NamedTuple):
    """Contacts of one hand pose with one object (object frame, metres).

    Attributes:
        distance_m: Signed distance of each group (``GROUPS``: thumb..pinky, palm) to the
            object (6,); negative when it penetrates.
        capsule_distance_m: Signed distance of each of the 15 phalanx capsules (15,).
        penetration_m: Deepest penetration of the hand into the object (>= 0).
        in_contact: Names of the groups closer than the threshold, in ``GROUPS`` order.
        contact_points: Object surface point closest to each group (6, 3).
        contact_normals: Outward object normal at those points (6, 3).
        contact_parts: Object part at each group's contact point, or None (6,).
        wrench_points: Object points of every capsule/palm contact (K, 3), for wrench tests.
        wrench_normals: Outward object normals at ``wrench_points`` (K, 3).
        palm_normal: Unit direction the palm faces, object frame (3,).
    """

    distance_m: NDArray[np.float64]
    capsule_distance_m: NDArray[np.float64]
    penetration_m: float
    in_contact: tuple[str, ...]
    contact_points: NDArray[np.float64]
    contact_normals: NDArray[np.float64]
    contact_parts: tuple[str | None, ...]
    wrench_points: NDArray[np.float64]
    wrench_normals: NDArray[np.float64]
    palm_normal: NDArray[np.float64]

    @property
    def fingers_in_contact(self) -> tuple[str, ...]:
        """The fingers (not the palm) in contact."""
        return tuple(g for g in self.in_contact if g != "palm")


def _segment_distance(x: NDArray, a: NDArray, b: NDArray) -> NDArray:
    """Distances of points x (N, 3) to segments a-b (S, 3) -> (N, S)."""
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
    t = np.clip(np.einsum("nsk,sk->ns", x[:, None, :] - a[None], ab) / denom, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(x[:, None, :] - closest, axis=-1)


def analyze_contacts(
    target: GraspTarget,
    global_orient: ArrayLike,
    transl: ArrayLike,
    hand_pose: ArrayLike,
    *,
    threshold_m: float = CONTACT_THRESHOLD_M,
    geometry: HandGeometry | None = None,
) -> ContactAnalysis:
    """Measure the contacts of one MANO pose with an object.

    Args:
        target: The object.
        global_orient: Wrist axis-angle (3,), radians.
        transl: MANO translation (3,), metres.
        hand_pose: Finger axis-angles (45,), radians.
        threshold_m: Contact distance threshold, metres.
        geometry: Hand geometry (default: :func:`hand_geometry`).
    """
    geo = geometry or hand_geometry()
    rot, pos = joint_frames(global_orient, transl, hand_pose)
    cb = geo.capsule_body
    seg_a = pos[cb] + np.einsum("sij,sj->si", rot[cb], geo.capsule_a)
    seg_b = pos[cb] + np.einsum("sij,sj->si", rot[cb], geo.capsule_b)

    x = target.surface_points
    xn = target.surface_normals
    # Object samples near the hand only (cheap bound: 6 cm around the hand's bounding box).
    lo = np.minimum(seg_a.min(0), seg_b.min(0)) - 0.06
    hi = np.maximum(seg_a.max(0), seg_b.max(0)) + 0.06
    near = np.all((x >= lo) & (x <= hi), axis=1)
    idx = np.flatnonzero(near)
    if len(idx) == 0:
        idx = np.arange(len(x))
    xs, xns = x[idx], xn[idx]
    caps = _segment_distance(xs, seg_a, seg_b) - geo.capsule_radius[None]  # (N, 15)
    local = (xs - pos[0]) @ rot[0]
    planes = geo.palm_planes
    palm = np.max(local @ planes[:, :3].T - planes[:, 3], axis=1)  # (N,)

    # Distance-field view: capsule axes and palm surface samples inside the object.
    sb = geo.sample_body
    pts = pos[sb] + np.einsum("pij,pj->pi", rot[sb], geo.sample_local)
    sd = target.sdf(pts) - geo.sample_radius

    cap_dist = caps.min(axis=0)
    cap_arg = caps.argmin(axis=0)
    for c in range(15):
        m = geo.sample_capsule == c
        cap_dist[c] = min(cap_dist[c], float(sd[m].min()))

    groups = np.array([geo.sample_group[geo.sample_capsule == c][0] for c in range(15)])
    dist = np.empty(6)
    points = np.empty((6, 3))
    normals = np.empty((6, 3))
    for g in range(6):
        if g == PALM:
            k = int(np.argmin(palm))
            dist[g] = min(float(palm[k]), float(sd[geo.sample_group == PALM].min()))
        else:
            mine = np.flatnonzero(groups == g)
            best = mine[int(np.argmin(cap_dist[mine]))]
            dist[g] = cap_dist[best]
            k = int(cap_arg[best])
        points[g], normals[g] = xs[k], xns[k]
    in_contact = tuple(GROUPS[g] for g in range(6) if dist[g] < threshold_m)
    parts = target.parts(points)

    # Wrench contacts: every capsule in contact, plus spread palm contacts.
    wp, wn = [], []
    for c in range(15):
        if cap_dist[c] < threshold_m:
            wp.append(xs[cap_arg[c]])
            wn.append(xns[cap_arg[c]])
    palm_hits = np.flatnonzero(palm < threshold_m)
    if len(palm_hits):
        chosen = _spread(xs[palm_hits], _PALM_CONTACTS)
        wp.extend(xs[palm_hits][chosen])
        wn.extend(xns[palm_hits][chosen])
    pn = rot[0] @ np.array([0.0, -1.0, 0.0])
    return ContactAnalysis(
        distance_m=dist,
        capsule_distance_m=cap_dist,
        penetration_m=float(max(0.0, -min(dist.min(), cap_dist.min()))),
        in_contact=in_contact,
        contact_points=points,
        contact_normals=normals,
        contact_parts=tuple(parts),
        wrench_points=np.array(wp).reshape(-1, 3),
        wrench_normals=np.array(wn).reshape(-1, 3),
        palm_normal=pn,
    )


def _spread(points: NDArray, k: int) -> list[int]:
    """Indices of up to k mutually far points (farthest-point sampling, deterministic)."""
    chosen = [0]
    d = np.linalg.norm(points - points[0], axis=1)
    while len(chosen) < min(k, len(points)):
        nxt = int(np.argmax(d))
        if d[nxt] <= 1e-9:
            break
        chosen.append(nxt)
        d = np.minimum(d, np.linalg.norm(points - points[nxt], axis=1))
    return chosen


def gravity_residual(
    analysis: ContactAnalysis,
    center_of_mass: ArrayLike,
    *,
    friction: float = 0.5,
    gravity_dir: ArrayLike | None = None,
    length_scale_m: float = 0.05,
) -> float:
    """Fraction of the gravity wrench the grasp's contacts cannot balance (0 = held).

    Each contact pushes along the inward normal within a friction pyramid (8 edges,
    coefficient ``friction``); non-negative contact forces are fitted (NNLS) to cancel
    gravity's force and torque (about the centre of mass, torques divided by
    ``length_scale_m``). The residual norm relative to the gravity wrench is returned.

    Args:
        analysis: Contacts from :func:`analyze_contacts`.
        center_of_mass: Object centre of mass (3,), object frame.
        friction: Friction coefficient.
        gravity_dir: Direction gravity pulls the object, object frame; defaults to the
            palm normal (the lift test turns the palm towards the table, so the object
            hangs below the palm).
        length_scale_m: Torque normalisation length.
    """
    g = np.asarray(analysis.palm_normal if gravity_dir is None else gravity_dir, dtype=float)
    g = g / np.linalg.norm(g)
    if len(analysis.wrench_points) == 0:
        return 1.0
    com = np.asarray(center_of_mass, dtype=float)
    cols = []
    angles = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    for p, n in zip(analysis.wrench_points, analysis.wrench_normals, strict=True):
        inward = -n / max(np.linalg.norm(n), 1e-12)
        t1 = np.cross(inward, [1.0, 0.0, 0.0])
        if np.linalg.norm(t1) < 0.1:
            t1 = np.cross(inward, [0.0, 1.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(inward, t1)
        for a in angles:
            f = inward + friction * (np.cos(a) * t1 + np.sin(a) * t2)
            cols.append(np.concatenate([f, np.cross(p - com, f) / length_scale_m]))
    W = np.array(cols).T
    target = -np.concatenate([g, np.zeros(3)])
    _, residual = nnls(W, target, maxiter=50 * W.shape[1])
    return float(residual / np.linalg.norm(target))
