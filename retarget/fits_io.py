"""The fitted-Shadow-grasps file: what ``semgrasp-env retarget`` writes.

Format (``.npz``, no pickled objects; N = number of grasps):

==========================  ============  =============================================
array                       shape, dtype  meaning
==========================  ============  =============================================
``format``                  (), str       ``"semgrasp-env/shadow-fits"``
``version``                 (), int       2
``joint_names``             (28,), str    qpos layout (``semgrasp_env.shadow.JOINT_NAMES``)
``keypoint_names``          (21,), str    keypoint order of ``residuals``/``keypoints``
``id``                      (N,), str     grasp ids (index when the input had none)
``object``                  (N,), str     object names ("" when unknown)
``qpos``                    (N, 28) f8    Shadow configuration, wrist pose in the grasp's
                                          object frame (see ``shadow.qpos_in_world``)
``keypoints``               (N, 21, 3) f8 the MANO keypoints fitted (object frame, m)
``residuals``               (N, 21) f8    keypoint-site distance to its target, m
``max_limit_violation``     (N,) f8       rad (0 = every joint inside its range)
``coupling_violation``      (N,) f8       m of coupling-tendon length outside its range
``penetration``             (N,) f8       deepest hand-object penetration, m (0: no object)
``iterations``              (N,) i8       mink iterations used
``contacts``                (N, 16) bool  MANO parts touching the object
                                          (``retarget.contact_map.CONTACT_PARTS``;
                                          all False without an object)
``contact_gaps``            (N, 16) f8    each part's Shadow links' distance to the
                                          object at the fit, m (NaN: no object)
``unreachable``             (N,) bool     a fingertip residual exceeded the tolerance
``config``                  (), str       the RetargetConfig used, as JSON
==========================  ============  =============================================

:func:`load_fits` reads it back into :class:`retarget.ShadowFit` objects (validated); the
Shadow lift environment takes those.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from semgrasp_env.retarget.config import RetargetConfig
from semgrasp_env.retarget.contact_map import CONTACT_PARTS
from semgrasp_env.retarget.errors import FitsFileError
from semgrasp_env.retarget.fit import ShadowFit

from semgrasp_env.mano.constants import KEYPOINT_NAMES
from semgrasp_env.shadow.constants import JOINT_NAMES, NQ

__all__ = ["FITS_FORMAT", "FITS_VERSION", "load_fits", "save_fits"]

FITS_FORMAT = "semgrasp-env/shadow-fits"
FITS_VERSION = 2

_PER_GRASP = {
    "qpos": ((NQ,), np.float64),
    "keypoints": ((21, 3), np.float64),
    "residuals": ((21,), np.float64),
    "max_limit_violation": ((), np.float64),
    "coupling_violation": ((), np.float64),
    "penetration": ((), np.float64),
    "iterations": ((), np.int64),
    "unreachable": ((), np.bool_),
    "contacts": ((len(CONTACT_PARTS),), np.bool_),
    "contact_gaps": ((len(CONTACT_PARTS),), np.float64),
}


def save_fits(
    path: str | os.PathLike, fits: Iterable[ShadowFit], *, config: RetargetConfig | None = None
) -> Path:
    """Write fits to a ``.npz`` file (atomically; format in the module docstring).

    Args:
        path: Destination; must end in ``.npz``.
        fits: The fits. Missing ids become their index; missing keypoints are NaN.
        config: The configuration that produced them (stored as JSON).

    Returns:
        The path written.

    Raises:
        FitsFileError: If the suffix is not ``.npz``.
    """
    path = Path(path)
    if path.suffix.lower() != ".npz":
        raise FitsFileError(f"{path}: fitted Shadow grasps are written as .npz; name it *.npz")
    fits = list(fits)
    n = len(fits)
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FITS_FORMAT),
        "version": np.array(FITS_VERSION),
        "joint_names": np.array(JOINT_NAMES, dtype=str),
        "keypoint_names": np.array(KEYPOINT_NAMES, dtype=str),
        "id": np.array([str(i) if f.id is None else f.id for i, f in enumerate(fits)], dtype=str)
        if n
        else np.zeros(0, dtype=str),
        "object": np.array([f.object or "" for f in fits], dtype=str)
        if n
        else np.zeros(0, dtype=str),
        "config": np.array(json.dumps(dataclasses.asdict(config or RetargetConfig()))),
    }
    for name, (shape, dtype) in _PER_GRASP.items():
        rows = []
        for f in fits:
            value = getattr(f, name)
            if value is None:
                value = np.zeros(shape, dtype) if dtype is np.bool_ else np.full(shape, np.nan)
            rows.append(np.asarray(value))
        arrays[name] = np.array(rows, dtype=dtype).reshape((n, *shape))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    os.replace(tmp, path)
    return path


def load_fits(path: str | os.PathLike) -> list[ShadowFit]:
    """Read a fitted-Shadow-grasps file written by :func:`save_fits` / the CLI.

    Raises:
        FitsFileError: If the file is missing, not such a file, of another version, made
            for another Shadow joint layout, or has a missing or malformed array.
    """
    path = Path(path)
    if not path.is_file():
        raise FitsFileError(f"{path}: no such fits file (write one with `semgrasp-env retarget`)")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError) as exc:
        raise FitsFileError(f"{path}: not a readable .npz fits file ({exc})") from None
    if str(arrays.get("format", "")) != FITS_FORMAT:
        raise FitsFileError(
            f"{path}: not a fitted-Shadow-grasps file (no format marker {FITS_FORMAT!r}); "
            "is it a grasp file? retarget it with `semgrasp-env retarget`"
        )
    if int(arrays.get("version", -1)) != FITS_VERSION:
        raise FitsFileError(
            f"{path}: fits file version {arrays.get('version')} is not {FITS_VERSION}; "
            "re-run `semgrasp-env retarget` with this semgrasp-env"
        )
    if tuple(str(j) for j in arrays.get("joint_names", ())) != JOINT_NAMES:
        raise FitsFileError(
            f"{path}: written for another Shadow joint layout; re-run `semgrasp-env retarget`"
        )
    for name in ("id", "object"):
        if name not in arrays or arrays[name].ndim != 1:
            raise FitsFileError(f"{path}: array {name!r} is missing or not 1-D")
    n = arrays["id"].shape[0]
    for name, (shape, _) in _PER_GRASP.items():
        arr = arrays.get(name)
        if arr is None or arr.shape != (n, *shape):
            got = None if arr is None else arr.shape
            raise FitsFileError(f"{path}: array {name!r} has shape {got}, expected {(n, *shape)}")
    if not np.all(np.isfinite(arrays["qpos"])):
        bad = int(np.argmax(~np.isfinite(arrays["qpos"]).all(axis=1)))
        raise FitsFileError(f"{path}: qpos of fit {arrays['id'][bad]!r} holds NaN or inf")
    fits = []
    for i in range(n):
        kp = arrays["keypoints"][i]
        gaps = arrays["contact_gaps"][i]
        no_object = bool(np.isnan(gaps).all())
        fits.append(
            ShadowFit(
                qpos=arrays["qpos"][i].copy(),
                residuals=arrays["residuals"][i].copy(),
                max_limit_violation=float(arrays["max_limit_violation"][i]),
                coupling_violation=float(arrays["coupling_violation"][i]),
                iterations=int(arrays["iterations"][i]),
                unreachable=bool(arrays["unreachable"][i]),
                penetration=float(arrays["penetration"][i]),
                id=str(arrays["id"][i]),
                object=str(arrays["object"][i]) or None,
                keypoints=None if np.isnan(kp).all() else kp.copy(),
                contacts=None if no_object else arrays["contacts"][i].copy(),
                contact_gaps=None if no_object else gaps.copy(),
            )
        )
    return fits
