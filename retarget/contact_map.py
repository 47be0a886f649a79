"""Which MANO parts touch the object, and which Shadow links stand for them.

The contact stage (:mod:`retarget.solver`) puts the Shadow links whose MANO counterpart
touches the object on its surface and keeps the others clear of it. The 16 contact parts,
in this order:

==================  =============================  ====================================
part                MANO (keypoints, radius)       Shadow bodies
==================  =============================  ====================================
palm                the palm hull of the           ``robot0:palm``,
                    MANO-like hand (rigid on the   ``robot0:lfmetacarpal``
                    wrist and the five knuckles)
thumb_proximal      thumb1 -> thumb2, 12.5 mm      ``robot0:thproximal``
thumb_middle        thumb2 -> thumb3, 10.5 mm      ``robot0:thmiddle``
thumb_distal        thumb3 -> tip, 9.0 mm          ``robot0:thdistal``
<f>_proximal        <f>1 -> <f>2                   ``robot0:<ff|mf|rf|lf>proximal``
<f>_middle          <f>2 -> <f>3                   ``robot0:<..>middle``
<f>_distal          <f>3 -> tip                    ``robot0:<..>distal``
==================  =============================  ====================================

for the fingers index, middle, ring and pinky, with the MANO-like hand's phalanx radii
(:data:`semgrasp_env.mano.model.PHALANX_RADII_M`); a distal capsule ends one radius
before the tip keypoint, as in the MANO-like hand. A MANO part is in contact when its
surface is within ``threshold_m`` of the object (3 mm by default, the lift test's
reference-contact distance): :func:`mano_part_gaps` measures each part's gap from the
keypoints alone (the palm's rotation is recovered from the wrist and the knuckles, which
MANO moves rigidly), so keypoint-only grasps get contacts too.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull
from semgrasp_env.retarget.errors import RetargetInputError
from semgrasp_env.retarget.geometry import SignedDistance

from semgrasp_env.mano.constants import REST_JOINTS
from semgrasp_env.mano.model import PHALANX_RADII_M, palm_hull_vertices

__all__ = [
    "CONTACT_PARTS",
    "CONTACT_THRESHOLD_M",
    "ContactPart",
    "mano_contacts",
    "mano_part_gaps",
]

#: A MANO part within this distance of the object is in contact, metres.
CONTACT_THRESHOLD_M = 0.003


class ContactPart(NamedTuple):
    """One MANO part and the Shadow links that stand for it."""

    name: str
    """Part name (``palm``, ``thumb_distal``, ...)."""
    shadow_bodies: tuple[str, ...]
    """Shadow bodies whose collision geoms make the part."""
    mano_segment: tuple[int, int] | None
    """Keypoint indices (from, to) of the MANO capsule's axis; None for the palm."""
    mano_radius_m: float
    """Radius of the MANO capsule, metres (0 for the palm)."""


def _parts() -> tuple[ContactPart, ...]:
    parts = [ContactPart("palm", ("robot0:palm", "robot0:lfmetacarpal"), None, 0.0)]
    # finger, first keypoint, MANO joint name prefix, Shadow prefix
    for finger, k, mano, shadow in (
        ("thumb", 1, "thumb", "th"),
        ("index", 5, "index", "ff"),
        ("middle", 9, "middle", "mf"),
        ("ring", 13, "ring", "rf"),
        ("pinky", 17, "pinky", "lf"),
    ):
        for level, name in enumerate(("proximal", "middle", "distal")):
            parts.append(
                ContactPart(
                    f"{finger}_{name}",
                    (f"robot0:{shadow}{name}",),
                    (k + level, k + level + 1),
                    PHALANX_RADII_M[f"{mano}{level + 1}"],
                )
            )
    return tuple(parts)


#: The 16 contact parts, in the order of every per-part array.
CONTACT_PARTS = _parts()

# Keypoints of the palm's rigid frame (index, middle, pinky, ring, thumb knuckles) and
# the MANO joints they are: the palm turns with the wrist and carries them.
_PALM_KEYPOINTS = (5, 9, 17, 13, 1)
_PALM_JOINTS = (1, 4, 7, 10, 13)
_AXIS_SAMPLES = 9
_AXIS_STEPS = np.linspace(0.0, 1.0, _AXIS_SAMPLES)
# The 15 digit parts' capsules: keypoint segments, radii, whether the segment ends at a tip.
_SEGMENTS = np.array([p.mano_segment for p in CONTACT_PARTS[1:]])
_RADII = np.array([p.mano_radius_m for p in CONTACT_PARTS[1:]])
_TIP_SEGMENT = np.isin(_SEGMENTS[:, 1], (4, 8, 12, 16, 20))


def _palm_surface(subdivisions: int = 5) -> NDArray[np.float64]:
    """Points on the MANO-like palm hull's surface (palm frame), 2-3 mm apart."""
    verts = palm_hull_vertices()
    hull = ConvexHull(verts)
    points = [verts]
    steps = np.arange(subdivisions + 1) / subdivisions
    bary = np.array([(a, b, 1 - a - b) for a in steps for b in steps if a + b <= 1 + 1e-9])
    for tri in hull.simplices:
        points.append(bary @ verts[tri])
    return np.unique(np.round(np.concatenate(points), 9), axis=0)


_PALM_SURFACE = _palm_surface()


def _palm_pose(keypoints: NDArray) -> tuple[NDArray, NDArray]:
    """Rotation and origin of the MANO palm frame from the wrist and knuckle keypoints."""
    rest = REST_JOINTS[list(_PALM_JOINTS)] - REST_JOINTS[0]
    seen = keypoints[list(_PALM_KEYPOINTS)] - keypoints[0]
    u, _, vt = np.linalg.svd(seen.T @ rest)
    d = np.sign(np.linalg.det(u @ vt))
    r = u @ np.diag([1.0, 1.0, d]) @ vt
    return r, keypoints[0]


def mano_part_gaps(keypoints: ArrayLike, sdf: SignedDistance) -> NDArray[np.float64]:
    """Gap between each MANO part's surface and the object, metres (16,), negative inside.

    Args:
        keypoints: (21, 3) MANO keypoints in the object frame, metres.
        sdf: The object's signed distance in the object frame.
    """
    kp = np.asarray(keypoints, dtype=float)
    if kp.shape != (21, 3) or not np.isfinite(kp).all():
        raise RetargetInputError(f"keypoints must be a finite (21, 3) array, got {kp.shape}")
    r, o = _palm_pose(kp)
    a, b = kp[_SEGMENTS[:, 0]], kp[_SEGMENTS[:, 1]]  # (15, 3): the digits' capsule axes
    length = np.linalg.norm(b - a, axis=1)
    cut = _TIP_SEGMENT & (length > _RADII)  # a distal capsule's cap touches the tip keypoint
    b[cut] = a[cut] + (b[cut] - a[cut]) * (1.0 - _RADII[cut] / length[cut])[:, None]
    axes = a[:, None, :] + _AXIS_STEPS[None, :, None] * (b - a)[:, None, :]
    palm = _PALM_SURFACE @ r.T + o
    dist, _ = sdf(np.concatenate([palm, axes.reshape(-1, 3)]))
    digits = dist[len(palm) :].reshape(len(_SEGMENTS), _AXIS_SAMPLES).min(axis=1) - _RADII
    return np.concatenate([[dist[: len(palm)].min()], digits])


def mano_contacts(
    keypoints: ArrayLike, sdf: SignedDistance, threshold_m: float = CONTACT_THRESHOLD_M
) -> NDArray[np.bool_]:
    """Which of the 16 MANO parts are within ``threshold_m`` of the object (16,) bool."""
    return mano_part_gaps(keypoints, sdf) < threshold_m
