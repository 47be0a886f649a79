"""Convex decomposition of object meshes with CoACD, cached on disk.

MuJoCo collides meshes through their convex hulls, so a concave object (a mug, a bowl) needs
a set of convex pieces. :func:`decompose` runs CoACD (approximate convex decomposition,
Wei et al. 2022) with :class:`DecompositionConfig` and keeps the result in
``cache_dir("hulls")/<key>.npz``, where the key hashes the mesh content (vertices and faces
as loaded, before any ``scale``: CoACD normalises its input, so the hulls of a scaled mesh
are the scaled hulls) and every parameter. A cached load takes a few milliseconds.

Default parameters, measured on the 12 bundled objects with ``benchmarks/objects.py
--thresholds 0.02,0.03,0.05,0.08`` (caps 64 hulls x 128 vertices; means over the objects;
IoU: exact volume IoU of the union of hulls with the solid; excess: hull volume outside the
solid in % of its volume; dev95: 95th-percentile distance by which the collision surface
stands out of the object's surface, worst object in brackets; CoACD seconds for all 12 on a
loaded 2-core machine)::

    threshold  hulls (mug/pitcher/bowl)  IoU mean (worst)  excess %  dev95 mm (worst)   CoACD s
    0.02       20.6  (55/63/64)          0.967 (0.782)     3.4       0.34 (2.40 bowl)   71
    0.03       16.0  (40/43/64)          0.958 (0.780)     4.3       0.44 (2.37 bowl)   93
    0.05       12.0  (25/27/62)          0.928 (0.759)     8.0       0.88 (2.91 pitcher) 63
    0.08        8.0  (16/22/33)          0.859 (0.651)    18.6       2.21 (7.64 spatula) 31

0.03 keeps the collision surface within half a millimetre of the object (p95, mean over the
set) like 0.02 but with a fifth fewer hulls (0.02 puts the mug and pitcher close to the cap);
0.05 doubles the surface error and fills a third of the pitcher's handle opening and spout.
The bowl (a 5 mm curved shell) hits the 64-hull cap at every threshold up to 0.05; its
pieces stand out of the shell by at most ~2.4 mm (p95). Single convex objects (ball, box,
can, pen) are one or two hulls; the 128-vertex cap shrinks the ball by ~1.4 mm (p95).

Caps: at most :data:`MAX_HULLS` hulls per object (CoACD merges the closest pieces beyond
that) and :data:`MAX_HULL_VERTICES` vertices per hull (CoACD decimates each hull); both
keep MuJoCo's convex collision (GJK/EPA on hull vertices) fast.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import tempfile
import threading
import time
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh

from semgrasp_env.errors import ConfigError, DecompositionError
from semgrasp_env.paths import cache_dir

__all__ = [
    "DEFAULT_THRESHOLD",
    "MAX_HULLS",
    "MAX_HULL_VERTICES",
    "DecompositionConfig",
    "HullSet",
    "decompose",
    "hull_cache_path",
    "load_hulls",
    "mesh_hash",
    "save_hulls",
]

#: CoACD concavity threshold used unless told otherwise (chosen by measurement, see above).
DEFAULT_THRESHOLD = 0.03
#: Most convex hulls per object.
MAX_HULLS = 64
#: Most vertices per convex hull.
MAX_HULL_VERTICES = 128
#: Version of the ``.npz`` hull file layout (part of every cache key).
HULL_FORMAT = 1


@dataclass(frozen=True)
class DecompositionConfig:
    """CoACD parameters (validated). Every field is part of the cache key.

    Attributes:
        threshold: Concavity threshold in (0, 1]: the largest allowed distance between a
            piece and its convex hull, relative to the object's bounding-box size. Smaller
            is more faithful and gives more hulls.
        max_hulls: Most hulls; CoACD merges pieces beyond it (>= 1).
        max_hull_vertices: Most vertices per hull; CoACD decimates beyond it (>= 8).
        resolution: CoACD surface sampling resolution for the concavity metric.
        preprocess_resolution: Voxel resolution of CoACD's manifold pre-processing (used
            only when the mesh is not a 2-manifold, ``preprocess_mode="auto"``).
        mcts_iterations: Monte-Carlo tree search iterations per cut.
        mcts_depth: Search depth (cuts looked ahead).
        mcts_nodes: Child nodes per search node.
        seed: Random seed (CoACD is deterministic for a fixed seed).
    """

    threshold: float = DEFAULT_THRESHOLD
    max_hulls: int = MAX_HULLS
    max_hull_vertices: int = MAX_HULL_VERTICES
    resolution: int = 2000
    preprocess_resolution: int = 50
    mcts_iterations: int = 150
    mcts_depth: int = 3
    mcts_nodes: int = 20
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 < float(self.threshold) <= 1.0:
            raise ConfigError(f"threshold must be in (0, 1], got {self.threshold!r}")
        if int(self.max_hulls) < 1:
            raise ConfigError(f"max_hulls must be >= 1, got {self.max_hulls!r}")
        if int(self.max_hull_vertices) < 8:
            raise ConfigError(f"max_hull_vertices must be >= 8, got {self.max_hull_vertices!r}")
        for name in ("resolution", "preprocess_resolution", "mcts_iterations", "mcts_depth",
                     "mcts_nodes"):  # fmt: skip
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)!r}")

    def params(self) -> dict:
        """The parameters as a plain dict (what cache keys and hull files record)."""
        return asdict(self)


class HullSet(NamedTuple):
    """Convex hulls of one mesh, in the mesh's frame and units.

    Attributes:
        hulls: Convex pieces (closed, outward normals).
        params: The :class:`DecompositionConfig` parameters that made them.
        mesh_hash: :func:`mesh_hash` of the mesh they were computed from.
        seconds: Wall time of the CoACD run that made them (s; 0 when read from disk).
        origin: "computed" (this call ran CoACD), "cache" or "file" (loaded from disk).
    """

    hulls: tuple[trimesh.Trimesh, ...]
    params: dict
    mesh_hash: str
    seconds: float
    origin: str

    def scaled(self, scale: float) -> HullSet:
        """The same hulls scaled about the origin."""
        if scale == 1.0:
            return self
        hulls = tuple(
            trimesh.Trimesh(h.vertices * scale, h.faces, process=False) for h in self.hulls
        )
        return self._replace(hulls=hulls)


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    """SHA-256 of a mesh's vertices (float64) and faces (int64), hex."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype="<i8").tobytes())
    return digest.hexdigest()


def hull_cache_path(digest: str, config: DecompositionConfig) -> Path:
    """Where the hulls of the mesh with ``digest`` under ``config`` are cached."""
    key = json.dumps({"mesh": digest, "params": config.params(), "format": HULL_FORMAT},
                     sort_keys=True)  # fmt: skip
    return cache_dir("hulls") / f"{hashlib.sha256(key.encode()).hexdigest()[:32]}.npz"


def decompose(
    mesh: trimesh.Trimesh,
    config: DecompositionConfig | None = None,
    *,
    cache: bool = True,
    progress: bool = True,
    label: str | None = None,
) -> HullSet:
    """Convex hulls of a closed mesh: from the cache, else by running CoACD.

    Args:
        mesh: A validated closed mesh (see :func:`semgrasp_env.objects.read_mesh`).
        config: CoACD parameters (default :class:`DecompositionConfig()`).
        cache: Read and write ``cache_dir("hulls")``; False always runs CoACD.
        progress: Show a tqdm progress line (on stderr) while CoACD runs.
        label: Name shown on the progress line (default: the mesh's source file).

    Returns:
        The hulls, in the mesh's frame.

    Raises:
        DecompositionError: CoACD failed or returned no usable hull.
    """
    config = config or DecompositionConfig()
    digest = mesh_hash(mesh)
    path = hull_cache_path(digest, config)
    if cache and path.is_file():
        with contextlib.suppress(DecompositionError):  # a corrupt entry is recomputed
            hulls = load_hulls(path, origin="cache")
            if hulls.mesh_hash == digest and hulls.params == config.params():
                return hulls
    label = label or Path(str(mesh.metadata.get("source", "mesh"))).name
    start = time.perf_counter()
    parts = _run_with_progress(lambda: _coacd(mesh, config), label, config, progress)
    seconds = time.perf_counter() - start
    hulls = _clean_hulls(parts, label)
    result = HullSet(tuple(hulls), config.params(), digest, seconds, "computed")
    if cache:
        save_hulls(path, result)
    return result


def save_hulls(path: str | Path, hulls: HullSet) -> None:
    """Write hulls to a compact ``.npz`` (float32 vertices, int32 faces), atomically.

    The file is byte-for-byte deterministic (fixed zip timestamps, no timings), so
    regenerating the bundled hulls leaves git clean.
    """
    path = Path(path)
    meta = {"format": HULL_FORMAT, "mesh_hash": hulls.mesh_hash, "params": hulls.params,
            "coacd": _coacd_version()}  # fmt: skip
    arrays = {
        "vertices": np.vstack([h.vertices for h in hulls.hulls]).astype(np.float32),
        "faces": np.vstack([h.faces for h in hulls.hulls]).astype(np.int32),
        "vertex_counts": np.array([len(h.vertices) for h in hulls.hulls], dtype=np.int32),
        "face_counts": np.array([len(h.faces) for h in hulls.hulls], dtype=np.int32),
        "meta": np.array(json.dumps(meta, sort_keys=True)),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
    try:
        with (
            os.fdopen(fd, "wb") as handle,
            zipfile.ZipFile(handle, "w", compression=zipfile.ZIP_DEFLATED) as archive,
        ):
            for key, value in arrays.items():
                info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, value, allow_pickle=False)
                archive.writestr(info, buffer.getvalue())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def load_hulls(path: str | Path, *, origin: str = "file") -> HullSet:
    """Read hulls written by :func:`save_hulls`.

    Raises:
        DecompositionError: The file is missing, unreadable or not a hull file.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            vertices = data["vertices"].astype(np.float64)
            faces = data["faces"].astype(np.int64)
            vertex_counts = data["vertex_counts"]
            face_counts = data["face_counts"]
            meta = json.loads(str(data["meta"]))
    except Exception as exc:
        raise DecompositionError(
            f"{path}: not a readable hull file ({type(exc).__name__}: {exc}); delete it and "
            "it is recomputed"
        ) from None
    if meta.get("format") != HULL_FORMAT:
        raise DecompositionError(f"{path}: hull file format {meta.get('format')!r}, expected "
                                 f"{HULL_FORMAT}; delete it and it is recomputed")  # fmt: skip
    hulls = []
    v_ends, f_ends = np.cumsum(vertex_counts), np.cumsum(face_counts)
    for v1, f1, nv, nf in zip(v_ends, f_ends, vertex_counts, face_counts, strict=True):
        hulls.append(trimesh.Trimesh(vertices[v1 - nv : v1], faces[f1 - nf : f1], process=False))
    return HullSet(tuple(hulls), meta["params"], meta["mesh_hash"], 0.0, origin)


# ----------------------------------------------------------------------------- internals
def _coacd_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("coacd")
    except PackageNotFoundError:  # pragma: no cover
        return "unknown"


def _coacd(mesh: trimesh.Trimesh, config: DecompositionConfig) -> list:
    import coacd

    coacd.set_log_level("error")
    return coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices, dtype=np.float64),
                   np.asarray(mesh.faces, dtype=np.int32)),
        threshold=float(config.threshold),
        max_convex_hull=int(config.max_hulls),
        preprocess_mode="auto",
        preprocess_resolution=int(config.preprocess_resolution),
        resolution=int(config.resolution),
        mcts_nodes=int(config.mcts_nodes),
        mcts_iterations=int(config.mcts_iterations),
        mcts_max_depth=int(config.mcts_depth),
        merge=True,
        decimate=True,
        max_ch_vertex=int(config.max_hull_vertices),
        seed=int(config.seed),
    )  # fmt: skip


def _run_with_progress(fn, label: str, config: DecompositionConfig, progress: bool):
    """Run ``fn`` in a worker thread (CoACD releases the GIL) under a tqdm elapsed-time line."""
    from tqdm.auto import tqdm

    box: dict = {}

    def work() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:  # re-raised in the caller's thread
            box["error"] = exc

    thread = threading.Thread(target=work, name="coacd", daemon=True)
    desc = f"CoACD {label} (threshold {config.threshold:g})"
    with tqdm(desc=desc, total=None, bar_format="{desc}: {elapsed}", disable=not progress,
              leave=False, mininterval=1.0) as bar:  # fmt: skip
        thread.start()
        while thread.is_alive():
            thread.join(0.25)
            bar.update(0)
    if "error" in box:
        exc = box["error"]
        raise DecompositionError(f"{label}: CoACD failed ({type(exc).__name__}: {exc})") from exc
    return box["value"]


def _clean_hulls(parts: list, label: str) -> list[trimesh.Trimesh]:
    hulls = []
    for vertices, _faces in parts:
        vertices = np.asarray(vertices, dtype=np.float64)
        if len(vertices) < 4 or not np.isfinite(vertices).all():
            continue
        try:
            hull = trimesh.convex.convex_hull(vertices)
        except Exception:  # a flat piece: qhull refuses it
            continue
        if hull.volume > 0:
            hulls.append(hull)
    if not hulls:
        raise DecompositionError(
            f"{label}: CoACD returned no convex piece with a volume; check the mesh is a solid"
        )
    return hulls
