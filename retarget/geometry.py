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

    The facets of all hulls are kept in one array, and a call is one compiled pass over
    the (point, hull) pairs (:mod:`retarget.kernels`).

    Attributes:
        planes: The facets of every hull, hull after hull, (F, 4): unit outward normals
            and offsets.
        counts: Facets per hull (H,); hull ``h``'s are the ``counts[h]`` rows of
            :attr:`planes` from ``starts[h]``.
        starts: First row of each hull in :attr:`planes` (H,).
        spheres: One bounding sphere (x, y, z, radius) per hull, (H, 4).
        exact_within_m: Beyond this distance from a hull's bounding sphere its planes are
            skipped, metres.
    """

    exact_within_m = 0.02

    def __init__(
        self, hulls: Sequence[ArrayLike] | None = None, *, equations=None, spheres=None
    ) -> None:
        """Build from hull vertices (each (V, 3), V >= 4, metres) or ready equations (one
        (F, 4) array per hull) and bounding spheres.

        Raises:
            RetargetInputError: If a hull is malformed or flat.
        """
        if equations is not None:
            if spheres is None:
                raise RetargetInputError("HullSDF(equations=...) needs their bounding spheres")
            eqs = [np.asarray(e, dtype=float).reshape(-1, 4) for e in equations]
            if not eqs or min(len(e) for e in eqs) == 0:
                raise RetargetInputError("HullSDF(equations=...) needs facets for every hull")
            self._set(np.concatenate(eqs), [len(e) for e in eqs], np.reshape(spheres, (-1, 4)))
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
        self._set(np.concatenate(eqs), [len(e) for e in eqs], spheres)

    def _set(self, planes: ArrayLike, counts: ArrayLike, spheres: ArrayLike) -> None:
        """Store the facets, hull sizes and spheres as the compiled kernels take them."""
        self.planes = np.ascontiguousarray(planes, dtype=float)
        self.counts = np.ascontiguousarray(counts, dtype=np.int64)
        self.starts = _firsts(self.counts)
        self.spheres = np.ascontiguousarray(spheres, dtype=float)
        if self.spheres.shape != (self.counts.size, 4):
            raise RetargetInputError(
                f"HullSDF needs one bounding sphere (x, y, z, r) per hull: {self.counts.size} "
                f"hulls, spheres of shape {self.spheres.shape}"
            )

    @classmethod
    def _from_planes(cls, planes: NDArray, counts: NDArray, spheres: NDArray) -> HullSDF:
        sdf = cls.__new__(cls)
        sdf._set(planes, counts, spheres)
        return sdf

    @property
    def equations(self) -> list[NDArray[np.float64]]:
        """One (F, 4) array of facets per hull (views into :attr:`planes`)."""
        return np.split(self.planes, self.starts[1:])

    def _rows(self, hulls: NDArray[np.int_]) -> NDArray[np.int_]:
        """The rows of :attr:`planes` of ``hulls``, hull after hull."""
        counts = self.counts[hulls]
        return np.repeat(self.starts[hulls] - _firsts(counts), counts) + np.arange(counts.sum())

    def __call__(self, points: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        # Imported here: numba takes 0.3 s to import, which fits without an object never pay.
        from semgrasp_env.retarget.kernels import hull_distances

        p = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        return hull_distances(
            p, self.spheres, self.planes, self.starts, self.counts, self.exact_within_m
        )

    def near_hulls(self, points: ArrayLike, within_m: float) -> NDArray[np.int_]:
        """Indices of the hulls whose bounding sphere lies within ``within_m`` of any of
        ``points`` (K, 3)."""
        from semgrasp_env.retarget.kernels import near_hull_mask

        p = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        return np.flatnonzero(near_hull_mask(p, self.spheres, float(within_m)))

    def subset(self, hulls: ArrayLike) -> HullSDF:
        """The union of some of the hulls (indices into :attr:`spheres`).

        Wherever the points whose distance is wanted have only these hulls within
        :attr:`exact_within_m`, the subset gives the same distances below that as the whole.
        """
        idx = np.asarray(hulls, dtype=int).ravel()
        if idx.size == 0:
            raise RetargetInputError("HullSDF.subset needs at least one hull")
        return HullSDF._from_planes(
            self.planes[self._rows(idx)], self.counts[idx], self.spheres[idx]
        )

    def transformed(self, rotation: ArrayLike, translation: ArrayLike) -> HullSDF:
        """The same hulls seen from a frame F where ``x_object = R x_F + t``."""
        r = np.asarray(rotation, dtype=float)
        t = np.asarray(translation, dtype=float)
        n = self.planes[:, :3]
        # Products spelled out row by row (not a matrix product, whose rounding depends on
        # the number of rows): a subset's hulls transform exactly as they do in the whole.
        planes = np.column_stack(
            [_rowwise(n, r), _rowwise(n, t[:, None])[:, 0] + self.planes[:, 3]]
        )
        centres = _rowwise(self.spheres[:, :3] - t, r)  # x_F = R^T (x_object - t)
        return HullSDF._from_planes(
            planes, self.counts, np.column_stack([centres, self.spheres[:, 3]])
        )


def _firsts(counts: NDArray[np.int_]) -> NDArray[np.int_]:
    """Where each of consecutive blocks of ``counts`` rows starts (an exclusive cumsum)."""
    return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)


def _rowwise(a: NDArray, m: NDArray) -> NDArray:
    """``a @ m`` for ``a`` (N, 3), ``m`` (3, C), each row computed on its own."""
    return a[:, 0:1] * m[0] + a[:, 1:2] * m[1] + a[:, 2:3] * m[2]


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
