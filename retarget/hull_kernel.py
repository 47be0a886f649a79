"""Compiled kernels of :class:`retarget.HullSDF`: distances of points to a union of hulls.

The contact stage evaluates the object's distance at ~200 probe spheres of the Shadow hand
on every iteration, and each probe is near a few of the object's tens of hulls. In numpy
that is a loop over hulls of small array operations, and it was half the time of a fit
with the object (``benchmarks/retargeting.py --dexycb``); these loops, compiled with numba
(``cache=True``: compiled once per machine, about 1 s, then loaded from numba's cache),
give the same numbers from one pass over the (point, hull) pairs.

Arrays (all C-contiguous): ``points`` (K, 3); ``spheres`` (H, 4) a bounding sphere
(x, y, z, radius) per hull; ``planes`` (F, 4) every hull's facets ``n . x + d <= 0``
(unit outward normal, offset), hull after hull; ``starts``, ``counts`` (H,) where hull
``h``'s facets are the ``counts[h]`` rows from ``starts[h]``.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["hull_distances", "near_hull_mask"]


@numba.njit(cache=True)
def hull_distances(points, spheres, planes, starts, counts, exact_within_m):
    """Signed distance and outward normal of each point, ``(d (K,), n (K, 3))``.

    Per point: a hull whose bounding sphere is nearer than ``exact_within_m`` gives
    ``max`` over its facets of ``n . x + d`` (the facet of the first maximum gives the
    normal); the union's distance is the least of those, unless a farther hull's sphere
    distance is no greater (then that, with the direction from the sphere's centre).
    Ties go to the lowest hull index.
    """
    k = points.shape[0]
    distance = np.empty(k)
    normal = np.zeros((k, 3))
    for i in range(k):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        best, face = np.inf, -1  # nearest near hull: its distance, its facet
        far, far_hull, far_reach = np.inf, -1, 1.0  # nearest far hull's sphere
        for h in range(spheres.shape[0]):
            dx, dy, dz = x - spheres[h, 0], y - spheres[h, 1], z - spheres[h, 2]
            reach = np.sqrt(dx * dx + dy * dy + dz * dz)
            bound = reach - spheres[h, 3]
            if bound < exact_within_m:
                value, top = -np.inf, starts[h]
                for f in range(starts[h], starts[h] + counts[h]):
                    v = planes[f, 0] * x + planes[f, 1] * y + planes[f, 2] * z + planes[f, 3]
                    if v > value:
                        value, top = v, f
                if value < best:
                    best, face = value, top
            elif bound < far:
                far, far_hull, far_reach = bound, h, reach
        if best < far:
            distance[i] = best
            normal[i, 0], normal[i, 1], normal[i, 2] = (
                planes[face, 0],
                planes[face, 1],
                planes[face, 2],
            )
        else:
            distance[i] = far
            if far_hull >= 0:
                normal[i, 0] = (x - spheres[far_hull, 0]) / far_reach
                normal[i, 1] = (y - spheres[far_hull, 1]) / far_reach
                normal[i, 2] = (z - spheres[far_hull, 2]) / far_reach
    return distance, normal


@numba.njit(cache=True)
def near_hull_mask(points, spheres, within_m):
    """Which hulls (H,) have their bounding sphere within ``within_m`` of any point."""
    near = np.zeros(spheres.shape[0], dtype=np.bool_)
    for h in range(spheres.shape[0]):
        for i in range(points.shape[0]):
            dx = points[i, 0] - spheres[h, 0]
            dy = points[i, 1] - spheres[h, 1]
            dz = points[i, 2] - spheres[h, 2]
            if np.sqrt(dx * dx + dy * dy + dz * dz) - spheres[h, 3] < within_m:
                near[h] = True
                break
    return near
