"""``retarget.to_shadow``: MANO grasps or keypoints in, Shadow fits out."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np
from semgrasp_env.retarget.config import RetargetConfig
from semgrasp_env.retarget.errors import RetargetInputError
from semgrasp_env.retarget.fit import ShadowFit
from semgrasp_env.retarget.geometry import as_signed_distance
from semgrasp_env.retarget.solver import Retargeter, check_keypoints

__all__ = ["retargeter", "to_shadow", "to_shadow_sequence"]


@lru_cache(maxsize=4)
def retargeter(config: RetargetConfig | None = None) -> Retargeter:
    """Return a cached :class:`Retargeter` for a configuration (default: the defaults).

    Building one compiles the Shadow model (tens of ms); fitting reuses it. A Retargeter
    is stateful: do not share one between threads.
    """
    return (config or RetargetConfig()).build()


def _keypoints_of(grasps: Any) -> tuple[np.ndarray, list[str | None], list[str | None]]:
    if isinstance(grasps, np.ndarray) or (
        isinstance(grasps, (list, tuple))
        and grasps
        and isinstance(grasps[0], (np.ndarray, list, tuple, float, int))
    ):
        kp = check_keypoints(grasps, batched=np.ndim(grasps) != 2)
        kp = kp.reshape(-1, 21, 3)
        return kp, [None] * len(kp), [None] * len(kp)
    if hasattr(grasps, "keypoints"):  # a single grasp
        grasps = [grasps]
    if not isinstance(grasps, Sequence) or isinstance(grasps, (str, bytes)):
        raise RetargetInputError(
            "to_shadow takes keypoints (N, 21, 3) or (21, 3), or a sequence of grasps "
            f"with a keypoints() method; got {type(grasps).__name__}"
        )
    rows, ids, objects = [], [], []
    for i, g in enumerate(grasps):
        if not callable(getattr(g, "keypoints", None)):
            raise RetargetInputError(
                f"grasp {i} ({type(g).__name__}) has no keypoints() method; pass "
                "ReferenceGrasp objects or a keypoint array (N, 21, 3)"
            )
        k = np.asarray(g.keypoints(), dtype=float)
        if k.shape != (21, 3):
            raise RetargetInputError(
                f"grasp {i}: keypoints() returned shape {k.shape}, expected (21, 3)"
            )
        rows.append(k)
        gid = getattr(g, "id", None)
        ids.append(None if gid is None else str(gid))
        obj = getattr(g, "object", None)
        objects.append(None if obj is None else str(obj))
    if not rows:
        return np.zeros((0, 21, 3)), [], []
    return check_keypoints(np.stack(rows), batched=True), ids, objects


def to_shadow(
    grasps: Any,
    *,
    config: RetargetConfig | None = None,
    object: Any = None,
    progress: bool = False,
) -> list[ShadowFit]:
    """Retarget MANO grasps to the Shadow hand.

    Args:
        grasps: 21 MANO keypoints per grasp in the object frame, as an array (N, 21, 3)
            or (21, 3) (metres, DESIGN.md order), or a sequence of grasps with a
            ``keypoints()`` method returning (21, 3) (e.g. ``ReferenceGrasp``; their ``id``
            and ``object`` are copied into the fits).
        config: The retargeting configuration (default ``RetargetConfig()``).
        object: Optional object geometry for the contact stage, in the object frame:
            one geometry for all grasps (a signed-distance callable, hull vertices (V, 3),
            a sequence of hulls; see :func:`retarget.geometry.as_signed_distance`), or a
            mapping from object name to geometry, looked up with each grasp's ``object``.
            (Per-grasp geometries: :meth:`Retargeter.fit_many`.)
        progress: Show a tqdm progress bar on stderr.

    Returns:
        One :class:`ShadowFit` per grasp, in order. Unreachable targets do not raise: the
        fit reports its residuals and ``unreachable=True``.

    Raises:
        RetargetInputError: For malformed keypoints, grasps or geometry.
    """
    kp, ids, objects = _keypoints_of(grasps)
    n = len(kp)
    if isinstance(object, Mapping):
        sdfs, built = [], {}
        for i, name in enumerate(objects):
            if name not in object:
                raise RetargetInputError(
                    f"grasp {ids[i] or i}: no geometry for object {name!r} in the mapping "
                    f"(it has {sorted(object)})"
                )
            if name not in built:  # one signed distance per object, shared by its grasps
                built[name] = as_signed_distance(object[name])
            sdfs.append(built[name])
    else:
        sdf = as_signed_distance(object)
        sdfs = [sdf] * n
    if n == 0:
        return []
    return retargeter(config).fit_many(kp, sdfs, ids=ids, objects=objects, progress=progress)


def to_shadow_sequence(
    keypoints: Any,
    *,
    config: RetargetConfig | None = None,
    object: Any = None,
    progress: bool = False,
) -> list[ShadowFit]:
    """Retarget a motion: each frame warm-starts from the last, joint changes regularised.

    Args:
        keypoints: (T, 21, 3) MANO keypoints per frame, metres, one fixed frame (DESIGN.md
            keypoint order).
        config: The retargeting configuration (``velocity_weight`` sets the smoothing).
        object: Optional object geometry in that frame (as for :func:`to_shadow`) for
            the contact stage of every frame.
        progress: Show a tqdm progress bar on stderr.

    Returns:
        One :class:`ShadowFit` per frame (``id`` the frame index); see
        :meth:`Retargeter.fit_sequence`.

    Raises:
        RetargetInputError: For malformed keypoints or geometry.
    """
    kp = check_keypoints(keypoints, batched=True)
    return retargeter(config).fit_sequence(kp, as_signed_distance(object), progress=progress)
