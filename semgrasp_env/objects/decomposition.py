"""Convex decomposition of object meshes with CoACD, cached on disk.

MuJoCo collides meshes through their convex hulls, so a concave object (a mug, a bowl) needs
a set of convex pieces. :func:`decompose` runs CoACD (approximate convex decomposition,
Wei et al. 2022) with :class:`DecompositionConfig` and keeps the result in
``cache_dir("hulls")/<key>.npz``, where the key hashes the mesh content (vertices and faces
as loaded, before any ``scale``: CoACD normalises its input, so the hulls of a scaled mesh
are the scaled hulls) and every parameter. A cached load takes a few milliseconds.

Threshold, measured on the 12 bundled objects with ``benchmarks/objects.py
--thresholds 0.02,0.03,0.05,0.08`` under the previous settings (150 MCTS iterations; caps 64
hulls x 128 vertices; means over the objects; IoU: exact volume IoU of the union of hulls
with the solid; excess: hull volume outside the solid in % of its volume; dev95:
95th-percentile distance by which the collision surface stands out of the object's surface,
worst object in brackets; CoACD seconds for all 12 on a loaded 2-core machine)::

    threshold  hulls (mug/pitcher/bowl)  IoU mean (worst)  excess %  dev95 mm (worst)   CoACD s
    0.02       20.6  (55/63/64)          0.967 (0.782)     3.4       0.34 (2.40 bowl)   71
    0.03       16.0  (40/43/64)          0.958 (0.780)     4.3       0.44 (2.37 bowl)   93
    0.05       12.0  (25/27/62)          0.928 (0.759)     8.0       0.88 (2.91 pitcher) 63
    0.08        8.0  (16/22/33)          0.859 (0.651)    18.6       2.21 (7.64 spatula) 31

0.03 keeps the collision surface within half a millimetre of the object (p95, mean over the
set) like 0.02 but with a fifth fewer hulls (0.02 puts the mug and pitcher close to the cap);
0.05 doubles the surface error and fills a third of the pitcher's handle opening and spout.
The bowl (a 5 mm curved shell) hit the 64-hull cap (the cap then) at every threshold up to
0.05; its pieces stood out of the shell by at most ~2.4 mm (p95). Single convex objects (ball, box,
can, pen) are one or two hulls; the 128-vertex cap shrinks the ball by ~1.4 mm (p95).

Real scanned meshes. On the 20 YCB meshes of D-Grasp (1,000-1,600 triangles, closed) the
previous settings took 9 s to more than 15 minutes per mesh (master chef can 136 s, tomato
soup can 923 s, mug 811 s; loaded machine). Two causes, found with CoACD's own log:

1. 10 of the 20 have self-intersecting triangles (common in scans). CoACD's manifold check
   then voxel-re-meshes them (``preprocess_mode="auto"``, resolution 50) into 14,000 to
   108,000 triangles, and every cut and merge works on that. ``read_mesh`` already
   guarantees a closed, edge-manifold, consistently wound surface, and CoACD cuts the
   scan as it is: ``preprocess_mode="off"`` is now the default (the bundled meshes pass
   CoACD's check, so for them nothing changes). Without the re-meshing the can takes 7 s
   instead of 136 s and its IoU rises from 0.942 to 0.984.
2. Surface noise. The threshold is relative (0.03 x half the largest extent, 1.3-1.7 mm
   here), and the scans' dents exceed it, so CoACD cuts on until 85-200 pieces (a
   synthetic can needs 2) and then merges them down to the (then) 64-hull cap in O(pieces^2)
   cost evaluations. Each cut costs ``mcts_iterations`` tree-search evaluations: 50
   instead of 150 makes the mug's cuts 2.4x cheaper (62 -> 26 CPU s for ~190 pieces, union
   IoU of those pieces 0.895 vs 0.898). Measured and not taken: Taubin smoothing (the tuna
   can's pieces 97 -> 23, but it rounds the sharp bundled objects), threshold 0.05 (the
   mug's pieces 189 -> 83 but their IoU 0.90 -> 0.83), 100 iterations (tomato can 52 CPU s
   against 34 at 50), sampling resolution 1000 (-30 % on the cuts only).

At 50 iterations the bundled set keeps its quality (IoU mean 0.954 vs 0.958, worst the bowl
0.781 vs 0.780); the pitcher's union IoU moves with the iteration count (0.859 at 50, 0.924
at 100, 0.908 at 150). The bundled ``hulls.npz`` were regenerated with
``assets/objects/generate.py`` (their meta.json records the new parameters; meshes
unchanged), rather than keeping old files valid through a versioned params scheme: the
new iteration count changes the hulls, so old files could not stand for the new default.

Hull cap: 256, up from 64. A scan that CoACD cuts into more pieces than the cap is merged
back down to it, pair by pair, and those merges cost time and fidelity: on the YCB meshes
(``benchmarks/objects.py --ycb``, the 64 cap beside it as ``--old cap64``; quiet 2-core
machine) the 8 meshes that reached 64 now keep 72-172 hulls, take 4-26 % less time (the mug
14.8 s instead of 20.1 s, 25 instead of 31 CPU s) and follow the object more closely (the
mug's union IoU 0.752 -> 0.888, dev95 2.45 -> 0.88 mm; the clamp 0.728 -> 0.773; the bowl
0.361 -> 0.448); the other 12 get the same hulls. All 20: at most 18.2 s (27.7 CPU s, the
tomato soup can), IoU mean 0.933 (0.918 under the 64 cap), dev95 mean 0.80 mm (0.97). Of the
bundled objects only the bowl reached the cap (64 -> 114 hulls, IoU 0.781 -> 0.863; its
bundled grasps lift exactly as before). More hulls cost MuJoCo little: scripted episodes on
the DexYCB labels of the changed objects took +1 to +6 % per step, +18 % for the mug's 172
(ad hoc timing, one process). Thin walls stay hard for any setting: the YCB bowl is a 0.9 mm
shell (volume/area) that convex pieces follow only with a flat cap a few mm deep over each
patch of the wall (IoU 0.45), and the clamp and scissors stay below 0.9 (0.77, 0.87); 16 of
the 20 YCB meshes reach IoU 0.9 under either cap. Whether the hulls are what drops the real
grasps on these objects: the DexYCB labels of the bowl, clamp, mug and scissors lift
about the same with hulls whose surface error is half or less (threshold 0.02 and the 256
cap: 32 of 74 labels against 34 of 74), so they are not.

Bounds: a mesh above :data:`MAX_FACES` triangles (``max_faces``) is simplified to that
budget before CoACD (:func:`simplify_to_faces`; a 327,680-triangle sphere, more than 600 s
of CoACD as it was, now takes ~5 s in all), and CoACD runs in a child process that is
stopped after ``time_limit`` seconds (:data:`DEFAULT_TIME_LIMIT`) with a
:class:`~semgrasp_env.errors.DecompositionError` naming the mesh and the settings to change.

Caps: at most :data:`MAX_HULLS` hulls per object (CoACD merges the closest pieces beyond
that) and :data:`MAX_HULL_VERTICES` vertices per hull (CoACD decimates each hull); both
keep MuJoCo's convex collision (GJK/EPA on hull vertices) fast. An object registered under
an earlier cap keeps its ``hulls.npz``; loading it decomposes it again under today's
parameters in each fresh cache until ``semgrasp-env objects refresh``
(:func:`~semgrasp_env.objects.registry.refresh_object`) rewrites them.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import subprocess
import sys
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
    "DEFAULT_TIME_LIMIT",
    "MAX_FACES",
    "MAX_HULLS",
    "MAX_HULL_VERTICES",
    "DecompositionConfig",
    "HullSet",
    "decompose",
    "hull_cache_path",
    "load_hulls",
    "mesh_hash",
    "save_hulls",
    "simplify_to_faces",
]

#: CoACD concavity threshold used unless told otherwise (chosen by measurement, see above).
DEFAULT_THRESHOLD = 0.03
#: Most convex hulls per object.
MAX_HULLS = 256
#: Most vertices per convex hull.
MAX_HULL_VERTICES = 128
#: Face budget: a mesh with more triangles is simplified to at most this many before CoACD.
MAX_FACES = 5000
#: Seconds one CoACD run may take before :func:`decompose` stops it (DecompositionError).
DEFAULT_TIME_LIMIT = 300.0
#: CoACD's manifold pre-processing modes (see :class:`DecompositionConfig`).
PREPROCESS_MODES = ("off", "auto", "on")
#: Version of the ``.npz`` hull file layout (part of every cache key).
HULL_FORMAT = 1


@dataclass(frozen=True)
class DecompositionConfig:
    """CoACD parameters (validated). Every field but ``time_limit`` is part of the cache key.

    Attributes:
        threshold: Concavity threshold in (0, 1]: the largest allowed distance between a
            piece and its convex hull, relative to half the object's largest extent.
            Smaller is more faithful and gives more hulls.
        max_hulls: Most hulls; CoACD merges pieces beyond it (>= 1).
        max_hull_vertices: Most vertices per hull; CoACD decimates beyond it (>= 8).
        resolution: CoACD surface sampling resolution for the concavity metric.
        preprocess_resolution: Voxel resolution of CoACD's manifold pre-processing (used
            only when ``preprocess_mode`` runs it).
        mcts_iterations: Monte-Carlo tree search iterations per cut.
        mcts_depth: Search depth (cuts looked ahead).
        mcts_nodes: Child nodes per search node.
        seed: Random seed (CoACD is deterministic for a fixed seed).
        max_faces: Face budget (>= 100): a mesh with more triangles is simplified
            (:func:`simplify_to_faces`) to at most this many before CoACD runs.
        preprocess_mode: CoACD's voxel re-meshing of its input: "off" (default: the mesh
            as :func:`~semgrasp_env.objects.read_mesh` validated it, closed and
            edge-manifold), "auto" (CoACD's default: re-mesh when its check finds
            self-intersecting triangles, which scanned meshes often have; the re-meshed
            input has 15-110 thousand triangles and made CoACD 10-100x slower) or "on".
        time_limit: Seconds a CoACD run may take (> 0); beyond it :func:`decompose` stops
            it and raises :class:`~semgrasp_env.errors.DecompositionError`. Not part of
            the cache key or of :meth:`params`: it never changes the hulls.
    """

    threshold: float = DEFAULT_THRESHOLD
    max_hulls: int = MAX_HULLS
    max_hull_vertices: int = MAX_HULL_VERTICES
    resolution: int = 2000
    preprocess_resolution: int = 50
    mcts_iterations: int = 50
    mcts_depth: int = 3
    mcts_nodes: int = 20
    seed: int = 0
    max_faces: int = MAX_FACES
    preprocess_mode: str = "off"
    time_limit: float = DEFAULT_TIME_LIMIT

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
        if int(self.max_faces) < 100:
            raise ConfigError(f"max_faces must be >= 100, got {self.max_faces!r}")
        if self.preprocess_mode not in PREPROCESS_MODES:
            raise ConfigError(f"preprocess_mode must be one of {', '.join(PREPROCESS_MODES)}, "
                              f"got {self.preprocess_mode!r}")  # fmt: skip
        limit = float(self.time_limit)
        if not (math.isfinite(limit) and limit > 0):
            raise ConfigError(f"time_limit must be a positive number of seconds, got "
                              f"{self.time_limit!r}")  # fmt: skip

    def params(self) -> dict:
        """The parameters that shape the hulls, as a plain dict (cache keys, hull files)."""
        params = asdict(self)
        del params["time_limit"]
        return params


class HullSet(NamedTuple):
    """Convex hulls of one mesh, in the mesh's frame and units.

    Attributes:
        hulls: Convex pieces (closed, outward normals).
        params: The :class:`DecompositionConfig` parameters that made them.
        mesh_hash: :func:`mesh_hash` of the mesh they were computed from.
        seconds: Wall time of the run that made them (simplification and CoACD; s; 0 when
            read from disk).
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

    A mesh with more than ``config.max_faces`` triangles is first simplified to that budget
    (:func:`simplify_to_faces`); CoACD then runs in a child process that is stopped after
    ``config.time_limit`` seconds. The hulls are sorted (by centroid), so the same mesh and
    parameters give the same file.

    Args:
        mesh: A validated closed mesh (see :func:`semgrasp_env.objects.read_mesh`).
        config: CoACD parameters (default :class:`DecompositionConfig()`).
        cache: Read and write ``cache_dir("hulls")``; False always runs CoACD.
        progress: Show a tqdm progress line (on stderr) while CoACD runs.
        label: Name shown on the progress line and in errors (default: the mesh's file).

    Returns:
        The hulls, in the mesh's frame.

    Raises:
        DecompositionError: CoACD failed, ran past ``config.time_limit``, or returned no
            usable hull; or the mesh could not be simplified to the face budget.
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
    source = simplify_to_faces(mesh, int(config.max_faces), label=label)
    parts = _run_with_progress(lambda: _coacd(source, config), label, config, progress,
                               len(source.faces))  # fmt: skip
    seconds = time.perf_counter() - start
    hulls = _clean_hulls(parts, label)
    result = HullSet(tuple(hulls), config.params(), digest, seconds, "computed")
    if cache:
        save_hulls(path, result)
    return result


def simplify_to_faces(
    mesh: trimesh.Trimesh, max_faces: int = MAX_FACES, *, label: str = "mesh"
) -> trimesh.Trimesh:
    """The mesh itself if it has at most ``max_faces`` triangles, else a simplified copy.

    Simplification is manifold3d's edge collapse (``Manifold.simplify``): the result keeps
    a subset of the vertices and every surface point moves by less than the tolerance.
    The tolerance starts at 1e-4 of the largest extent and doubles, each pass simplifying
    the previous result, until the budget is met (total movement < twice the last
    tolerance); deterministic. 327,680 triangles -> 5,000 take ~3 s.

    Raises:
        DecompositionError: The mesh is not a manifold solid manifold3d accepts, or even a
            tolerance of 5 % of its size leaves more than ``max_faces`` triangles.
    """
    if len(mesh.faces) <= max_faces:
        return mesh
    import manifold3d as m3d

    solid = m3d.Manifold(m3d.Mesh64(
        vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float64),
        tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint32),
    ))  # fmt: skip
    fix = (f"simplify the mesh to at most {max_faces} triangles (MeshLab 'Quadric Edge "
           "Collapse Decimation', Blender 'Decimate') or raise "
           "DecompositionConfig(max_faces=...)")  # fmt: skip
    if solid.status() != m3d.Error.NoError or solid.num_tri() == 0:
        raise DecompositionError(
            f"{label}: {len(mesh.faces)} triangles is above the {max_faces}-face budget and "
            f"the mesh is not a solid manifold3d can simplify ({solid.status()}); {fix}"
        )
    extent = float(mesh.extents.max())
    tolerance = 1e-4 * extent
    while solid.num_tri() > max_faces:
        if tolerance > 0.05 * extent:
            raise DecompositionError(
                f"{label}: {len(mesh.faces)} triangles could not be simplified to the "
                f"{max_faces}-face budget within 5 % of its size; {fix}"
            )
        solid = solid.simplify(tolerance)
        tolerance *= 2
    out = solid.to_mesh64()
    small = trimesh.Trimesh(np.asarray(out.vert_properties[:, :3], dtype=np.float64),
                            np.asarray(out.tri_verts, dtype=np.int64), process=False)  # fmt: skip
    small.metadata.update(mesh.metadata)
    return small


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


# CoACD runs in a child process (so a run past its time limit can be stopped): it reads the
# mesh from an .npz, calls coacd.run_coacd with the JSON keyword arguments and writes the
# pieces to another .npz.
_WORKER = """
import json, sys
import numpy as np
import coacd
kwargs = json.loads(sys.argv[1])
with np.load(sys.argv[2]) as data:
    mesh = coacd.Mesh(data["vertices"], data["faces"])
coacd.set_log_level("error")
parts = coacd.run_coacd(mesh, **kwargs)
vs = [np.asarray(v, dtype=np.float64).reshape(-1, 3) for v, _ in parts]
fs = [np.asarray(f, dtype=np.int64).reshape(-1, 3) for _, f in parts]
np.savez(sys.argv[3], counts=np.array([[len(v), len(f)] for v, f in zip(vs, fs)]).reshape(-1, 2),
         vertices=np.vstack(vs + [np.zeros((0, 3))]),
         faces=np.vstack(fs + [np.zeros((0, 3), dtype=np.int64)]))
"""

# Child processes of CoACD runs in progress, by the thread that waits for them.
_CHILDREN: dict[int, subprocess.Popen] = {}


class _TimeLimit(Exception):
    """CoACD ran past its time limit (the child was stopped)."""


def _coacd_kwargs(config: DecompositionConfig) -> dict:
    return {
        "threshold": float(config.threshold),
        "max_convex_hull": int(config.max_hulls),
        "preprocess_mode": str(config.preprocess_mode),
        "preprocess_resolution": int(config.preprocess_resolution),
        "resolution": int(config.resolution),
        "mcts_nodes": int(config.mcts_nodes),
        "mcts_iterations": int(config.mcts_iterations),
        "mcts_max_depth": int(config.mcts_depth),
        "merge": True,
        "decimate": True,
        "max_ch_vertex": int(config.max_hull_vertices),
        "seed": int(config.seed),
    }


def _coacd(mesh: trimesh.Trimesh, config: DecompositionConfig) -> list:
    """CoACD's pieces [(vertices, faces), ...] of ``mesh``, run in a child process.

    Raises:
        _TimeLimit: The run took longer than ``config.time_limit`` (the child is killed).
        RuntimeError: The child failed (its exit status and the end of its output).
    """
    with tempfile.TemporaryDirectory(prefix="semgrasp-coacd-") as folder:
        src, dst = os.path.join(folder, "mesh.npz"), os.path.join(folder, "parts.npz")
        np.savez(src, vertices=np.asarray(mesh.vertices, dtype=np.float64),
                 faces=np.asarray(mesh.faces, dtype=np.int32))  # fmt: skip
        command = [sys.executable, "-c", _WORKER, json.dumps(_coacd_kwargs(config)), src, dst]
        with open(os.path.join(folder, "log"), "w+b") as log:
            child = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log,
                                     stderr=subprocess.STDOUT)  # fmt: skip
            _CHILDREN[threading.get_ident()] = child
            try:
                child.wait(timeout=float(config.time_limit))
            except subprocess.TimeoutExpired:
                raise _TimeLimit() from None
            finally:
                if child.poll() is None:
                    child.kill()
                    child.wait()
                _CHILDREN.pop(threading.get_ident(), None)
            if child.returncode != 0 or not os.path.isfile(dst):
                log.seek(0)
                tail = log.read()[-2000:].decode(errors="replace").strip().splitlines()
                raise RuntimeError(f"CoACD exited with status {child.returncode}"
                                   + (f": {tail[-1]}" if tail else ""))  # fmt: skip
        with np.load(dst) as data:
            counts, vertices, faces = data["counts"], data["vertices"], data["faces"]
    parts, v0, f0 = [], 0, 0
    for nv, nf in counts:
        parts.append((vertices[v0 : v0 + nv], faces[f0 : f0 + nf]))
        v0, f0 = v0 + nv, f0 + nf
    return parts


def _run_with_progress(
    fn, label: str, config: DecompositionConfig, progress: bool, faces: int | None = None
):
    """Run ``fn`` in a worker thread under a tqdm elapsed-time line; errors re-raised here."""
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
        try:
            while thread.is_alive():
                thread.join(0.25)
                bar.update(0)
        except BaseException:  # KeyboardInterrupt: do not leave CoACD running
            child = _CHILDREN.get(thread.ident or -1)
            if child is not None and child.poll() is None:
                child.kill()
            raise
    if "error" in box:
        exc = box["error"]
        if isinstance(exc, _TimeLimit):
            size = f" ({faces} triangles)" if faces is not None else ""
            raise DecompositionError(
                f"{label}: CoACD did not finish within the {config.time_limit:g} s time "
                f"limit{size} and was stopped; raise it with DecompositionConfig(time_limit="
                f"...), decompose more coarsely (a larger threshold, e.g. `semgrasp-env "
                f"objects add --threshold 0.05`), or simplify the mesh (fewer triangles: "
                f"DecompositionConfig(max_faces=...), now {config.max_faces})"
            ) from None
        raise DecompositionError(f"{label}: CoACD failed ({type(exc).__name__}: {exc})") from exc
    return box["value"]


def _clean_hulls(parts: list, label: str) -> list[trimesh.Trimesh]:
    """Closed convex hulls of CoACD's pieces (flat or empty ones dropped), in a fixed order.

    CoACD finishes its pieces in whatever order its threads do; sorting by centroid (then
    volume) makes the hull list, and so the hull file, the same on every run.
    """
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
    keys = [(*np.round(h.centroid, 9).tolist(), round(float(h.volume), 15)) for h in hulls]
    return [hulls[i] for i in sorted(range(len(hulls)), key=lambda i: keys[i])]
