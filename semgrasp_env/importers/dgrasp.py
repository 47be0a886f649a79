"""Import D-Grasp's DexYCB label files: real human grasps of YCB objects, as MANO grasps.

D-Grasp (Christen et al. 2022) ships its DexYCB training and test labels as joblib
pickles (``raisimGymTorch/raisimGymTorch/data/dexycb_*_labels.pkl``): a dict keyed by an
integer, each value a dict of arrays over one object's grasps. The fields read here:

- ``final_qpos`` (n, 51): the generalised coordinates of D-Grasp's mean-shape MANO URDF in
  the world frame. ``[0:3]`` the wrist joint J_0 (= MANO ``transl`` + the rest J_0);
  ``[3:6]`` the global rotation as intrinsic XYZ Euler angles; ``[6:51]`` 15 finger joints
  x intrinsic XYZ Euler angles, finger blocks in the order index, middle, **ring, little**,
  thumb (MANO's own order is index, middle, pinky, ring, thumb: D-Grasp swaps the two
  middle blocks). Zero is the flat mean-shape hand, as ``flat_hand_mean=True``.
- ``final_obj_pos`` (n, 7): object position and quaternion (w, x, y, z), world frame; the
  object frame is the YCB mesh's own coordinates.
- ``obj_idx_stacked`` (n,): index into :data:`DGRASP_OBJECTS`; ``obj_w_stacked`` (n,): the
  object's real mass (kg).

The conversion is exact: the 16 MANO joints of the imported grasps equal D-Grasp's own
joint positions (``final_ee``) to about 1e-7 m (tested on the real file).

Why joblib: D-Grasp wrote these files with ``joblib.dump``, which stores each numpy array's
bytes *after* its pickled header, outside the pickle stream, so a plain ``pickle.load``
cannot read them; joblib is the format's own reader. Pickles can run code, so the reader
here is joblib's unpickler restricted to the few classes such a file holds (numpy arrays,
dtypes, scalars, joblib's array wrapper); anything else is refused.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from semgrasp_env.errors import GraspFileError, SemGraspError
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.mano.constants import REST_JOINTS

__all__ = [
    "DGRASP_OBJECTS",
    "DGraspImport",
    "convert_dgrasp_labels",
    "import_dgrasp",
    "object_name",
    "read_dgrasp_labels",
]

#: D-Grasp's object list (``obj_idx_stacked`` indexes it): YCB model names.
DGRASP_OBJECTS = (
    "002_master_chef_can", "003_cracker_box", "004_sugar_box", "005_tomato_soup_can",
    "006_mustard_bottle", "007_tuna_fish_can", "008_pudding_box", "009_gelatin_box",
    "010_potted_meat_can", "011_banana", "019_pitcher_base", "021_bleach_cleanser",
    "024_bowl", "025_mug", "035_power_drill", "036_wood_block", "037_scissors",
    "040_large_marker", "051_large_clamp", "052_extra_large_clamp", "061_foam_brick",
)  # fmt: skip

#: The label fields this importer needs, with their per-grasp shapes.
REQUIRED_FIELDS = {
    "final_qpos": (51,),
    "final_obj_pos": (7,),
    "obj_idx_stacked": (),
    "obj_w_stacked": (),
}

#: The mesh D-Grasp draws (and this importer decomposes) in ``<meshes>/<ycb name>/``.
MESH_FILE = "textured_meshlab.obj"

# D-Grasp's finger blocks (index, middle, ring, little, thumb) -> MANO order
# (index, middle, pinky, ring, thumb).
_BLOCKS_TO_MANO = (0, 1, 3, 2, 4)

_ALLOWED_GLOBALS = {
    ("joblib.numpy_pickle", "NumpyArrayWrapper"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.numeric", "_frombuffer"),
    ("_codecs", "encode"),  # bytes in protocol-2 pickles
    ("builtins", "dict"),
    ("builtins", "list"),
    ("builtins", "tuple"),
    ("collections", "OrderedDict"),
}


def object_name(ycb_name: str) -> str:
    """The registry name of a YCB model: ``"025_mug"`` -> ``"ycb_mug"``."""
    stem = ycb_name.split("_", 1)[1] if ycb_name[:3].isdigit() else ycb_name
    return f"ycb_{stem}"


def read_dgrasp_labels(path: str | Path) -> dict[str, NDArray]:
    """Read a D-Grasp label file into flat arrays over all its grasps.

    Args:
        path: A ``dexycb_*_labels.pkl`` joblib pickle.

    Returns:
        ``{field: array (N, ...)}`` for every field of :data:`REQUIRED_FIELDS` (and the
        others that every object block has), plus ``key`` (N,): the dict key each grasp
        came from, ``index`` (N,): its position within that block. Blocks in key order.

    Raises:
        GraspFileError: Missing or unreadable file, not a joblib pickle, a class a label
            file never holds, a missing field or a wrong shape (the message says which).
    """
    path = Path(path)
    raw = _restricted_joblib_load(path)
    if not isinstance(raw, Mapping) or not raw:
        raise GraspFileError(
            f"{path}: not a D-Grasp label file (expected a dict of per-object dicts, got "
            f"{type(raw).__name__})"
        )
    blocks = []
    for key in sorted(raw, key=_key_order):
        block = raw[key]
        if not isinstance(block, Mapping):
            raise GraspFileError(f"{path}: entry {key!r} is {type(block).__name__}, not a dict")
        missing = [f for f in REQUIRED_FIELDS if f not in block]
        if missing:
            raise GraspFileError(
                f"{path}: entry {key!r} lacks {', '.join(missing)}; a D-Grasp label file has "
                f"{', '.join(REQUIRED_FIELDS)}"
            )
        arrays = {
            f: np.asarray(v) for f, v in block.items() if isinstance(v, (np.ndarray, list, tuple))
        }
        n = len(arrays["final_qpos"])
        for field, shape in REQUIRED_FIELDS.items():
            if arrays[field].shape != (n, *shape):
                raise GraspFileError(
                    f"{path}: entry {key!r}, field {field!r} has shape "
                    f"{arrays[field].shape}, expected {(n, *shape)}"
                )
        arrays["key"] = np.full(n, int(key) if isinstance(key, (int, np.integer)) else -1)
        arrays["index"] = np.arange(n)
        blocks.append(arrays)
    common = set.intersection(*(set(b) for b in blocks))
    out = {}
    for field in sorted(common):
        try:
            out[field] = np.concatenate([b[field] for b in blocks])
        except ValueError:  # shapes differ between objects: not needed here
            continue
    return out


def _key_order(key) -> tuple[int, int, str]:
    if isinstance(key, (int, np.integer)):
        return (0, int(key), "")
    return (1, 0, str(key))


def convert_dgrasp_labels(
    labels: Mapping[str, NDArray],
    *,
    id_prefix: str = "dexycb",
    object_names: Callable[[str], str] = object_name,
) -> list[ReferenceGrasp]:
    """D-Grasp labels (from :func:`read_dgrasp_labels`) -> MANO grasps in the object frame.

    Args:
        labels: Flat label arrays.
        id_prefix: Grasp ids are ``<prefix>-<object>-<key>-<index>``.
        object_names: YCB model name -> the object name written into each grasp.

    Returns:
        One :class:`ReferenceGrasp` per label, in file order.

    Raises:
        SemGraspError: Non-finite values, an object index outside D-Grasp's list, or an
            object quaternion that is not a rotation.
    """
    qpos = np.asarray(labels["final_qpos"], dtype=float)
    obj_pose = np.asarray(labels["final_obj_pos"], dtype=float)
    obj_idx = np.asarray(labels["obj_idx_stacked"]).astype(int)
    n = len(qpos)
    bad = ~np.isfinite(qpos).all(axis=1) | ~np.isfinite(obj_pose).all(axis=1)
    if bad.any():
        raise SemGraspError(f"labels {np.flatnonzero(bad)[:5].tolist()} hold NaN or inf values")
    if obj_idx.min(initial=0) < 0 or obj_idx.max(initial=0) >= len(DGRASP_OBJECTS):
        raise SemGraspError(
            f"obj_idx_stacked must index D-Grasp's {len(DGRASP_OBJECTS)} objects, got values "
            f"{obj_idx.min()}..{obj_idx.max()}"
        )
    quat = obj_pose[:, 3:]
    norms = np.linalg.norm(quat, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-3):
        raise SemGraspError("final_obj_pos quaternions must have unit length (w, x, y, z)")
    R_obj = Rotation.from_quat(quat[:, [1, 2, 3, 0]]).as_matrix()  # (n, 3, 3), world
    R_wrist = Rotation.from_euler("XYZ", qpos[:, 3:6]).as_matrix()
    fingers = qpos[:, 6:].reshape(n, 5, 3, 3)[:, list(_BLOCKS_TO_MANO)].reshape(n * 15, 3)
    hand_pose = Rotation.from_euler("XYZ", fingers).as_rotvec().reshape(n, 45)
    # Object frame: x_obj = R_obj^T (x_world - p_obj).
    go = Rotation.from_matrix(np.einsum("nji,njk->nik", R_obj, R_wrist)).as_rotvec()
    j0 = np.einsum("nji,nj->ni", R_obj, qpos[:, :3] - obj_pose[:, :3])
    transl = j0 - REST_JOINTS[0]
    keys = np.asarray(labels.get("key", np.zeros(n)), dtype=int)
    index = np.asarray(labels.get("index", np.arange(n)), dtype=int)
    grasps = []
    for i in range(n):
        obj = object_names(DGRASP_OBJECTS[obj_idx[i]])
        grasps.append(
            ReferenceGrasp(
                id=f"{id_prefix}-{obj.removeprefix('ycb_')}-{keys[i]:02d}-{index[i]:02d}",
                object=obj,
                global_orient=go[i],
                transl=transl[i],
                hand_pose=hand_pose[i],
            )
        )
    return grasps


class DGraspImport(NamedTuple):
    """What :func:`import_dgrasp` did.

    Attributes:
        grasps: The imported grasps (also written to ``out``).
        objects: Registry name -> mass (kg) of every object the grasps use.
        registered: Names registered (or re-registered) by this call.
        out: The grasp file written.
    """

    grasps: list[ReferenceGrasp]
    objects: dict[str, float]
    registered: list[str]
    out: Path


def import_dgrasp(
    labels_path: str | Path,
    meshes: str | Path,
    out: str | Path,
    *,
    mass: str | float = "real",
    progress: bool = True,
    overwrite: bool = False,
) -> DGraspImport:
    """Import a D-Grasp label file: write its grasps and register the YCB objects they use.

    Each YCB model ``<meshes>/<ycb name>/textured_meshlab.obj`` is registered as
    ``ycb_<name>`` (e.g. ``ycb_mug``) unless an object of that name is registered already
    from the same mesh; of a registered one whose mass differs only the mass is rewritten
    (:func:`~semgrasp_env.objects.registry.ensure_registered`).

    Args:
        labels_path: The ``dexycb_*_labels.pkl`` file.
        meshes: Folder with one sub-folder per YCB model (D-Grasp's ``rsc/meshes_simplified``).
        out: Grasp file to write (``.npz``, ``.json`` or ``.jsonl``).
        mass: ``"real"``: each object's mass from the labels; a number: that mass (kg) for
            every object.
        progress: Show progress while meshes are decomposed.
        overwrite: Replace ``out`` if it exists.

    Returns:
        A :class:`DGraspImport`.

    Raises:
        GraspFileError: Unreadable labels; ``out`` exists and ``overwrite`` is False.
        AssetError: A mesh is missing or cannot be used.
        SemGraspError: Bad ``mass`` or label values.
    """
    from semgrasp_env.grasp_io import GRASP_SUFFIXES, save_grasps
    from semgrasp_env.objects.registry import ensure_registered

    out = Path(out)
    if out.suffix.lower() not in GRASP_SUFFIXES:
        raise GraspFileError(
            f"{out}: unknown grasp file type {out.suffix!r}; use one of {', '.join(GRASP_SUFFIXES)}"
        )
    if out.exists() and not overwrite:
        raise GraspFileError(f"{out} exists; choose another --out or pass --force to replace it")
    masses_given = _check_mass(mass)
    labels = read_dgrasp_labels(labels_path)
    grasps = convert_dgrasp_labels(labels)
    meshes = Path(meshes)
    obj_idx = np.asarray(labels["obj_idx_stacked"]).astype(int)
    weights = np.asarray(labels["obj_w_stacked"], dtype=float)
    objects: dict[str, float] = {}
    registered = []
    for idx in sorted(set(obj_idx.tolist())):
        ycb = DGRASP_OBJECTS[idx]
        name = object_name(ycb)
        kg = masses_given if masses_given is not None else float(np.median(weights[obj_idx == idx]))
        if not (np.isfinite(kg) and kg > 0):
            raise SemGraspError(f"labels give {ycb} a mass of {kg!r} kg; pass --mass KG")
        mesh = meshes / ycb / MESH_FILE
        if ensure_registered(mesh, name, mass=kg, category="ycb", progress=progress):
            registered.append(name)
        objects[name] = kg
    save_grasps(out, grasps)
    return DGraspImport(grasps, objects, registered, out)


def _check_mass(mass: str | float) -> float | None:
    if isinstance(mass, str):
        if mass == "real":
            return None
        try:
            mass = float(mass)
        except ValueError:
            raise SemGraspError(f"mass must be 'real' or a number of kg, got {mass!r}") from None
    if isinstance(mass, bool) or not (np.isfinite(mass) and mass > 0):
        raise SemGraspError(f"mass must be 'real' or a positive number of kg, got {mass!r}")
    return float(mass)


def _restricted_joblib_load(path: Path) -> Any:
    """``joblib.load`` with an unpickler that only builds numpy data and containers."""
    from joblib import numpy_pickle

    class _Unpickler(numpy_pickle.NumpyUnpickler):
        def find_class(self, module: str, name: str):
            if (module, name) not in _ALLOWED_GLOBALS:
                raise pickle.UnpicklingError(
                    f"{module}.{name} is not something a D-Grasp label file holds"
                )
            return super().find_class(module, name)

        def load_build(self):
            # joblib's own BUILD, except that an array of Python objects is refused before
            # its bytes are read: joblib reads those with a plain, unrestricted pickle.
            pickle._Unpickler.load_build(self)
            top = self.stack[-1]
            if isinstance(top, numpy_pickle.NumpyArrayWrapper):
                if np.dtype(top.dtype).hasobject:
                    raise pickle.UnpicklingError(
                        "an array of Python objects is not something a D-Grasp label file holds"
                    )
                self.stack.append(self.stack.pop().read(self, self.ensure_native_byte_order))
            elif isinstance(top, numpy_pickle.NDArrayWrapper):
                raise pickle.UnpicklingError("a joblib file older than joblib 0.10")

        dispatch: ClassVar[dict] = dict(numpy_pickle.NumpyUnpickler.dispatch)
        dispatch[pickle.BUILD[0]] = load_build

    if not path.is_file():
        raise GraspFileError(f"{path}: no such file (a D-Grasp dexycb_*_labels.pkl)")
    try:
        with (
            open(path, "rb") as handle,
            numpy_pickle._validate_fileobject_and_memmap(handle, str(path), None) as (fobj, _),
        ):
            if isinstance(fobj, str):
                raise GraspFileError(f"{path}: a joblib file older than joblib 0.10; re-save it")
            return _Unpickler(str(path), fobj, ensure_native_byte_order=True).load()
    except GraspFileError:
        raise
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, OSError, KeyError,
            AttributeError, IndexError, ImportError) as exc:  # fmt: skip
        raise GraspFileError(
            f"{path}: not a readable D-Grasp label file (a joblib pickle): "
            f"{type(exc).__name__}: {exc}"
        ) from None
