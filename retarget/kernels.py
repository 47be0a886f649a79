"""Compiled kernels of the contact stage: hull distances, probe centres and Jacobians.

The contact stage evaluates the object's distance at ~200 probe spheres of the Shadow hand
on every iteration, each probe near a few of the object's tens of hulls, and the Jacobians
of the probes that touch or penetrate. In numpy that is a loop over hulls of small array
operations (half the time of a fit with the object, ``benchmarks/retargeting.py
--dexycb``) and one ``mj_jac`` call per probe; compiled with numba (cached: compiled
once per machine, a few seconds, then loaded from numba's cache), each is one pass giving
the same numbers.

Hull arrays (all C-contiguous): ``spheres`` (H, 4) a bounding sphere (x, y, z, radius) per
hull; ``planes`` (F, 4) every hull's facets ``n . x + d <= 0`` (unit outward normal,
offset), hull after hull; ``starts``, ``counts`` (H,) where hull ``h``'s facets are the
``counts[h]`` rows from ``starts[h]``.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["hull_distances", "near_hull_mask", "normal_jacobians", "probe_centres"]


def _compiled(func):
    """``numba.njit`` with numba's on-disk cache, or without it where numba finds no
    writable place for one (neither beside this file nor in the user's cache directory,
    e.g. a read-only install run with no home): then each process compiles anew."""
    try:
        return numba.njit(cache=True)(func)
    except RuntimeError as exc:
        if "cannot cache" not in str(exc):
            raise
        return numba.njit(func)


@_compiled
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
            square = dx * dx + dy * dy + dz * dz
            near = spheres[h, 3] + exact_within_m
            # Squares first: most hulls are neither near nor the nearest far one so far,
            # and for those no square root is taken.
            if near > 0.0 and square < near * near:
                value, top = -np.inf, starts[h]
                for f in range(starts[h], starts[h] + counts[h]):
                    v = planes[f, 0] * x + planes[f, 1] * y + planes[f, 2] * z + planes[f, 3]
                    if v > value:
                        value, top = v, f
                if value < best:
                    best, face = value, top
            elif far == np.inf or square < (far + spheres[h, 3]) ** 2:
                reach = np.sqrt(square)
                bound = reach - spheres[h, 3]
                if bound < far:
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


@_compiled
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


@_compiled
def probe_centres(geom_xpos, geom_xmat, geom_ids, local):
    """World positions (P, 3) of points ``local`` (P, 3) fixed in geoms ``geom_ids`` (P,),
    from MuJoCo's ``geom_xpos`` (G, 3) and ``geom_xmat`` (G, 9)."""
    out = np.empty((geom_ids.size, 3))
    for i in range(geom_ids.size):
        g = geom_ids[i]
        lx, ly, lz = local[i, 0], local[i, 1], local[i, 2]
        for k in range(3):
            m = 3 * k
            out[i, k] = geom_xpos[g, k] + (
                geom_xmat[g, m] * lx + geom_xmat[g, m + 1] * ly + geom_xmat[g, m + 2] * lz
            )
    return out


@_compiled
def normal_jacobians(rows, pos, normal, moves, dof_joint, dof_hinge, xanchor, xaxis):
    """``n^T J_p`` of points ``pos[rows]`` along ``normal[rows]``: how each one's distance
    along its normal changes with the joints, (len(rows), nv).

    A hinge dof at anchor a about axis u moves a point p at ``u x (p - a)``, so its column
    is ``u . ((p - a) x n)``; a slide dof along u gives ``n . u``. ``moves`` (P, nv) says
    which dofs move each point (those of its body and of its ancestors); ``dof_joint``,
    ``dof_hinge`` (nv,) each dof's joint and type; ``xanchor``, ``xaxis`` (njnt, 3) MuJoCo's
    joint anchors and axes. What ``mj_jac`` gives one point at a time.
    """
    nv = dof_joint.size
    out = np.zeros((rows.size, nv))
    for r in range(rows.size):
        i = rows[r]
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
        for j in range(nv):
            if not moves[i, j]:
                continue
            jn = dof_joint[j]
            ux, uy, uz = xaxis[jn, 0], xaxis[jn, 1], xaxis[jn, 2]
            if dof_hinge[j]:
                rx, ry, rz = px - xanchor[jn, 0], py - xanchor[jn, 1], pz - xanchor[jn, 2]
                out[r, j] = (
                    ux * (ry * nz - rz * ny) + uy * (rz * nx - rx * nz) + uz * (rx * ny - ry * nx)
                )
            else:
                out[r, j] = nx * ux + ny * uy + nz * uz
    return out
