"""Objects: CoACD decomposition time, hull count and fidelity per bundled object; cached load time.

Usage (from the repository root)::

    .venv/bin/python benchmarks/objects.py                       # default threshold
    .venv/bin/python benchmarks/objects.py --thresholds 0.02,0.05,0.1
    .venv/bin/python benchmarks/objects.py --objects mug,bowl --repeat 50
    .venv/bin/python benchmarks/objects.py --ycb                 # real scanned YCB meshes
    .venv/bin/python benchmarks/objects.py --ycb DIR --objects 025_mug --old scan

``--ycb [DIR]`` decomposes every ``DIR/<name>/textured_meshlab.obj`` (default
``../shared/data/dgrasp-dexycb/meshes`` beside the repository; skipped with a note when
absent) with the package default and with an earlier default side by side (``--old``, one of
:data:`OLD_DEFAULTS`: ``cap64``, the default until the hull cap went from 64 to 256; ``scan``,
the one before the scan speed-ups: CoACD's voxel re-meshing on, 150 MCTS iterations, no face
budget): wall seconds, CPU seconds of the CoACD process, hulls, volume IoU and dev95 (the
95th-percentile distance by which the collision surface stands out of the object). The
earlier default is stopped after ``--old-time-limit`` seconds (``scan`` ran for up to 15
minutes on these meshes); ``--no-old`` skips it.

For each threshold and object it runs CoACD afresh (never from the cache; the cache is a
temporary folder, so nothing of yours is touched) and prints wall time, hull count, the
largest hull's vertex count, and the exact volume IoU / excess / missing fractions of the
union of hulls against the solid (``semgrasp_env.objects.fidelity``). Then it times a cached
``load_object`` (hulls read from ``cache_dir("hulls")`` or the bundled ``hulls.npz``):
median and worst of ``--repeat`` loads.

Timings depend on the machine and its load; CoACD is single-threaded here.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

#: The YCB meshes of the shared D-Grasp data, beside the repository.
YCB_DIR = Path(__file__).resolve().parents[1].parent / "shared/data/dgrasp-dexycb/meshes"
#: Earlier decomposition defaults, as changes to today's: ``cap64``, before the hull cap went
#: from 64 to 256; ``scan``, before the face budget and the scan speed-ups (and the new cap).
OLD_DEFAULTS = {
    "cap64": {"max_hulls": 64},
    "scan": {
        "mcts_iterations": 150,
        "preprocess_mode": "auto",
        "max_faces": 10**9,
        "max_hulls": 64,
    },
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--thresholds",
        default=None,
        help="comma-separated CoACD thresholds (default: the package default)",
    )
    parser.add_argument(
        "--max-hulls", type=int, default=None, help="hull cap (default: the package default)"
    )
    parser.add_argument(
        "--max-hull-vertices",
        type=int,
        default=None,
        help="vertex cap per hull (default: the package default)",
    )
    parser.add_argument("--objects", default=None, help="comma-separated names (default: all)")
    parser.add_argument("--repeat", type=int, default=20, help="cached loads to time")
    parser.add_argument("--no-decompose", action="store_true",
                        help="only time cached loads")  # fmt: skip
    parser.add_argument("--ycb", nargs="?", const=str(YCB_DIR), default=None, metavar="DIR",
                        help="real YCB meshes instead of the bundled set "
                             f"(default {YCB_DIR})")  # fmt: skip
    parser.add_argument("--old", choices=sorted(OLD_DEFAULTS), default="cap64",
                        help="--ycb: the earlier default to compare with")  # fmt: skip
    parser.add_argument("--old-time-limit", type=float, default=300.0,
                        help="seconds before the earlier default is stopped (--ycb)")  # fmt: skip
    parser.add_argument("--no-old", action="store_true",
                        help="--ycb: only the current default")  # fmt: skip
    args = parser.parse_args(argv)
    os.environ.setdefault("SEMGRASP_ENV_CACHE", tempfile.mkdtemp(prefix="semgrasp-bench-"))
    if args.ycb is not None:
        return ycb(Path(args.ycb), args)

    from semgrasp_env.objects import DecompositionConfig, decompose, load_object
    from semgrasp_env.objects.decomposition import DEFAULT_THRESHOLD
    from semgrasp_env.objects.fidelity import hull_fidelity
    from semgrasp_env.objects.mesh_io import read_mesh
    from semgrasp_env.objects.registry import bundled_names, object_info

    names = args.objects.split(",") if args.objects else bundled_names()
    thresholds = (
        [float(t) for t in args.thresholds.split(",")] if args.thresholds else [DEFAULT_THRESHOLD]
    )
    if not args.no_decompose:
        print(f"{'threshold':>9} {'object':>8} {'faces':>5} {'sec':>6} {'hulls':>5} "
              f"{'maxvert':>7} {'IoU':>6} {'excess%':>7} {'missing%':>8} {'dev_mm':>6} "
              f"{'dev95mm':>7} {'cov95mm':>7}")  # fmt: skip
        for threshold in thresholds:
            caps = {"max_hulls": args.max_hulls, "max_hull_vertices": args.max_hull_vertices}
            config = DecompositionConfig(
                threshold=threshold, **{k: v for k, v in caps.items() if v is not None}
            )
            rows = []
            for name in names:
                info = object_info(name)
                mesh = read_mesh(f"{info['folder']}/{info.get('mesh', 'mesh.obj')}")
                start = time.perf_counter()
                result = decompose(mesh, config, cache=False, progress=False)
                seconds = time.perf_counter() - start
                fid = hull_fidelity(mesh, result.hulls)
                maxvert = max(len(h.vertices) for h in result.hulls)
                rows.append((seconds, len(result.hulls), fid))
                print(f"{threshold:9.3f} {name:>8} {len(mesh.faces):5d} {seconds:6.1f} "
                      f"{len(result.hulls):5d} {maxvert:7d} {fid.iou:6.3f} "
                      f"{100 * fid.excess:7.2f} {100 * fid.missing:8.2f} "
                      f"{1000 * fid.surface_mean:6.2f} {1000 * fid.surface_p95:7.2f} "
                      f"{1000 * fid.coverage_p95:7.2f}", flush=True)  # fmt: skip
            secs, counts, fids = zip(*rows, strict=True)
            print(f"{threshold:9.3f} {'ALL':>8} {'':5} {sum(secs):6.1f} "
                  f"{statistics.mean(counts):5.1f} {'':7} "
                  f"{statistics.mean(f.iou for f in fids):6.3f} "
                  f"{100 * statistics.mean(f.excess for f in fids):7.2f} "
                  f"{100 * statistics.mean(f.missing for f in fids):8.2f} "
                  f"{1000 * statistics.mean(f.surface_mean for f in fids):6.2f} "
                  f"{1000 * statistics.mean(f.surface_p95 for f in fids):7.2f} "
                  f"{1000 * statistics.mean(f.coverage_p95 for f in fids):7.2f}   "
                  f"(worst IoU {min(f.iou for f in fids):.3f}, worst dev95 "
                  f"{1000 * max(f.surface_p95 for f in fids):.2f} mm, max hulls {max(counts)})",
                  flush=True)  # fmt: skip

    print(f"\ncached load_object ({args.repeat} loads each; first load warms the OS cache)")
    print(f"{'object':>8} {'hulls':>5} {'median ms':>9} {'worst ms':>8}")
    for name in names:
        load_object(name)
        times = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            asset = load_object(name)
            times.append(1000 * (time.perf_counter() - start))
        print(f"{name:>8} {len(asset.hulls):5d} {statistics.median(times):9.2f} "
              f"{max(times):8.2f}")  # fmt: skip
    return 0


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def ycb(folder: Path, args: argparse.Namespace) -> int:
    """Per YCB mesh: CoACD seconds, hulls, IoU, dev95 under the default and an earlier one."""
    if not folder.is_dir():
        print(f"--ycb: {folder} is absent (the shared D-Grasp/DexYCB data); nothing to measure")
        return 0
    from semgrasp_env.errors import DecompositionError
    from semgrasp_env.objects import DecompositionConfig, decompose
    from semgrasp_env.objects.fidelity import hull_fidelity
    from semgrasp_env.objects.mesh_io import read_mesh

    paths = sorted(folder.glob("*/textured_meshlab.obj"))
    if args.objects:
        wanted = set(args.objects.split(","))
        paths = [p for p in paths if p.parent.name in wanted]
    configs = {"new": DecompositionConfig()}
    if not args.no_old:
        configs[args.old] = DecompositionConfig(**OLD_DEFAULTS[args.old],
                                                time_limit=args.old_time_limit)  # fmt: skip
    head = " | ".join(f"{k + ' sec':>8} {'cpu':>6} {'hulls':>5} {'IoU':>5} {'dev95mm':>7}"
                      for k in configs)  # fmt: skip
    print(f"{'mesh':<22} {'faces':>5} | {head}")
    rows: dict[str, list] = {k: [] for k in configs}
    for path in paths:
        mesh = read_mesh(path)
        cells = []
        for key, config in configs.items():
            cpu, start = _children_cpu(), time.perf_counter()
            try:
                result = decompose(
                    mesh, config, cache=False, progress=False, label=path.parent.name
                )
            except DecompositionError:
                seconds = time.perf_counter() - start
                cells.append(f"{'>' + format(seconds, '.0f'):>8} {'':>6} {'stopped':>19}")
                rows[key].append((seconds, None, None))
                continue
            seconds, cpu = time.perf_counter() - start, _children_cpu() - cpu
            fid = hull_fidelity(mesh, result.hulls)
            cells.append(f"{seconds:8.1f} {cpu:6.1f} {len(result.hulls):5d} {fid.iou:5.3f} "
                         f"{1000 * fid.surface_p95:7.2f}")  # fmt: skip
            rows[key].append((seconds, len(result.hulls), fid))
        print(f"{path.parent.name:<22} {len(mesh.faces):5d} | {' | '.join(cells)}", flush=True)
    for key, row in rows.items():
        done = [r for r in row if r[2] is not None]
        if not row:
            continue
        line = (f"{key}: worst {max(r[0] for r in row):.1f} s, total {sum(r[0] for r in row):.0f}"
                f" s, {len(row) - len(done)} stopped")  # fmt: skip
        if done:
            line += (f"; IoU mean {statistics.mean(r[2].iou for r in done):.3f} (worst "
                     f"{min(r[2].iou for r in done):.3f}), dev95 mean "
                     f"{1000 * statistics.mean(r[2].surface_p95 for r in done):.2f} mm, "
                     f"{sum(r[2].iou >= 0.9 for r in done)}/{len(done)} at IoU >= 0.9")  # fmt: skip
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
