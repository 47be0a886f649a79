"""Object geometry for the penetration loss: signed distances of convex hulls.

The retargeter does not depend on how objects are stored: it takes any
:class:`SignedDistance` (a callable ``points (K, 3) -> (distance (K,), normal (K, 3))``,
negative inside, ``normal`` the unit outward gradient) or convex-hull vertices, which
:class:`HullSDF` turns into one (a union of convex pieces, e.g. a CoACD decomposition).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError
from semgrasp_env.retarget.errors import RetargetInputError

__all__ = ["HullSDF", "SignedDistance", "as_signed_distance", "transformed"]


@runtime_checkable
class SignedDistance(Protocol):
    """Signed distance to an object's surface, in the object frame."""

    def __call__(
        self, points: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return ``(distance (K,), normal (K, 3))`` for points (K, 3): distance in metres,
        negative inside; normal the unit outward direction of increasing distance."""
        ...


class HullSDF:
    """Signed distance of a union of convex hulls.

    Each hull is the intersection of its facets' half-spaces ``n . x + d <= 0``; its
    distance is ``max_i (n_i . x + d_i)``: exact inside and across faces, a lower bound
    near edges and corners outside (which only makes the loss act a little early).
    The union's distance is the minimum over hulls. Points farther than ``exact_within_m``
    from a hull's bounding sphere get the distance to that sphere instead (a lower bound,
    with the sphere's normal): the planes of far hulls are not evaluated.

    Attributes:
        equations: One (F, 4) array per hull: unit outward normals and offsets.
        spheres: One bounding sphere (x, y, z, radius) per hull, (H, 4).
        exact_within_m: Beyond this distance from a hull's bounding sphere its planes are
            skipped, metres.
    """

    exact_within_m = 0.02

    def __init__(
        self, hulls: Sequence[ArrayLike] | None = None, *, equations=None, spheres=None
    ) -> None:
        """Build from hull vertices (each (V, 3), V >= 4, metres) or ready equations and
        bounding spheres.

        Raises:
            RetargetInputError: If a hull is malformed or flat.
        """
        if equations is not None:
            self.equations = [np.asarray(e, dtype=float) for e in equations]
            if spheres is None:
                raise RetargetInputError("HullSDF(equations=...) needs their bounding spheres")
            self.spheres = np.asarray(spheres, dtype=float).reshape(len(self.equations), 4)
            return
        if hulls is None or len(hulls) == 0:
            raise RetargetInputError("HullSDF needs at least one convex hull (V, 3) of vertices")
        eqs, spheres = [], []
        for i, verts in enumerate(hulls):
            v = np.asarray(verts, dtype=float)
            if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 4 or not np.isfinite(v).all():
                raise RetargetInputError(
                    f"object hull {i} must be a finite (V, 3) vertex array with V >= 4, "
                    f"got shape {v.shape}"
                )
            try:
                eqs.append(ConvexHull(v).equations.copy())
            except QhullError as exc:
                raise RetargetInputError(f"object hull {i} is flat or degenerate: {exc}") from exc
            centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
            spheres.append([*centre, float(np.linalg.norm(v - centre, axis=1).max())])
        self.equations = eqs
        self.spheres = np.asarray(spheres)

    def __call__(self, points: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        p = np.asarray(points, dtype=float)
        rows = np.arange(p.shape[0])
        offset = p[:, None, :] - self.spheres[None, :, :3]
        reach = np.linalg.norm(offset, axis=2)
        bound = reach - self.spheres[None, :, 3]  # (K, H): distance to each bounding sphere
        near = bound < self.exact_within_m
        # Far hulls: the nearest bounding sphere; near hulls: their planes, where closer.
        far = np.where(near, np.inf, bound)
        h = np.argmin(far, axis=1)
        best_d = far[rows, h]
        best_n = np.zeros((p.shape[0], 3))
        some = np.isfinite(best_d)  # a hull outside exact_within_m, beyond its sphere
        best_n[some] = offset[rows[some], h[some]] / reach[rows[some], h[some], None]
        for hull in np.flatnonzero(near.any(axis=0)):
            eq = self.equations[hull]
            idx = np.flatnonzero(near[:, hull])
            vals = p[idx] @ eq[:, :3].T + eq[:, 3]
            face = np.argmax(vals, axis=1)
            d = vals[np.arange(idx.size), face]
            closer = d < best_d[idx]
            best_d[idx[closer]] = d[closer]
            best_n[idx[closer]] = eq[face[closer], :3]
        return best_d, best_n

    def near_hulls(self, points: ArrayLike, within_m: float) -> NDArray[np.int_]:
        """Indices of the hulls whose bounding sphere lies within ``within_m`` of any of
        ``points`` (K, 3)."""
        p = np.asarray(points, dtype=float)
        gap = np.linalg.norm(p[:, None, :] - self.spheres[None, :, :3], axis=2)
        return np.flatnonzero((gap - self.spheres[None, :, 3] < within_m).any(axis=0))

    def subset(self, hulls: ArrayLike) -> HullSDF:
        """The union of some of the hulls (indices into :attr:`equations`).

        Wherever the points whose distance is wanted have only these hulls within
        :attr:`exact_within_m`, the subset gives the same distances below that as the whole.
        """
        idx = np.asarray(hulls, dtype=int).ravel()
        if idx.size == 0:
            raise RetargetInputError("HullSDF.subset needs at least one hull")
        return HullSDF(equations=[self.equations[h] for h in idx], spheres=self.spheres[idx])

    def transformed(self, rotation: ArrayLike, translation: ArrayLike) -> HullSDF:
        """The same hulls seen from a frame F where ``x_object = R x_F + t``."""
        r = np.asarray(rotation, dtype=float)
        t = np.asarray(translation, dtype=float)
        out = []
        for eq in self.equations:
            n = eq[:, :3]
            out.append(np.column_stack([n @ r, n @ t + eq[:, 3]]))
        centres = (self.spheres[:, :3] - t) @ r  # x_F = R^T (x_object - t)
        return HullSDF(equations=out, spheres=np.column_stack([centres, self.spheres[:, 3]]))


class _TransformedSDF:
    def __init__(self, sdf: SignedDistance, rotation: NDArray, translation: NDArray) -> None:
        self._sdf, self._r, self._t = sdf, rotation, translation

    def __call__(self, points: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        d, n = self._sdf(points @ self._r.T + self._t)
        return np.asarray(d, dtype=float), np.asarray(n, dtype=float) @ self._r


def transformed(sdf: SignedDistance, rotation: ArrayLike, translation: ArrayLike):
    """Express ``sdf`` in a frame F where ``x_object = R x_F + t``."""
    r = np.asarray(rotation, dtype=float)
    t = np.asarray(translation, dtype=float)
    if isinstance(sdf, HullSDF):
        return sdf.transformed(r, t)
    return _TransformedSDF(sdf, r, t)


def as_signed_distance(geometry: object) -> SignedDistance | None:
    """Turn object geometry into a :class:`SignedDistance`.

    Accepts None (no object), a signed-distance callable, one hull's vertices (V, 3), a
    sequence of hulls' vertices, or objects with a ``vertices`` attribute (e.g. trimesh
    meshes, whose convex hull is used), alone or in a sequence.

    Raises:
        RetargetInputError: If the geometry is none of these.
    """
    if geometry is None:
        return None
    if isinstance(geometry, HullSDF) or callable(geometry):
        return geometry  # type: ignore[return-value]
    if hasattr(geometry, "vertices"):
        return HullSDF([np.asarray(geometry.vertices)])
    if isinstance(geometry, np.ndarray) and geometry.ndim == 2:
        return HullSDF([geometry])
    if isinstance(geometry, (list, tuple)):
        return HullSDF([np.asarray(getattr(g, "vertices", g)) for g in geometry])
    raise RetargetInputError(
        "object geometry must be None, a signed-distance callable, hull vertices (V, 3), "
        f"or a sequence of hulls; got {type(geometry).__name__}"
    )
