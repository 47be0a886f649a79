"""``semgrasp-env import dgrasp``: grasp data sets -> a grasp file and registered objects."""

from __future__ import annotations

import argparse

from semgrasp_env.cli._common import add_no_progress, handler

__all__ = ["register"]


def register(subparsers) -> None:
    """Add the ``import`` subcommand."""
    parser = subparsers.add_parser(
        "import",
        help="import a grasp data set (D-Grasp's DexYCB labels) as a grasp file",
        description="Import grasps recorded elsewhere into a grasp file this package scores.",
    )
    parser.set_defaults(run=lambda args: _usage(parser))
    sub = parser.add_subparsers(dest="source", metavar="SOURCE")

    dgrasp = sub.add_parser(
        "dgrasp",
        help="D-Grasp's DexYCB label pickles (real human grasps of YCB objects)",
        description=(
            "Convert D-Grasp's dexycb_*_labels.pkl (joblib pickles of MANO fits to DexYCB "
            "recordings: real people grasping YCB objects) into MANO grasps in the object "
            "frame, and register the YCB objects they use as ycb_<name> (e.g. ycb_mug) from "
            "MESHES/<ycb name>/textured_meshlab.obj. Objects already registered from the "
            "same mesh are kept. The labels are CC BY-NC 4.0, the YCB models CC BY 4.0."
        ),
    )
    dgrasp.add_argument("labels", metavar="LABELS.pkl", help="a D-Grasp dexycb_*_labels.pkl")
    dgrasp.add_argument(
        "--meshes",
        required=True,
        metavar="DIR",
        help="folder of the YCB meshes, one sub-folder per model (D-Grasp's rsc/meshes_simplified)",
    )
    dgrasp.add_argument(
        "--out", required=True, metavar="FILE", help="grasp file to write (.npz, .json, .jsonl)"
    )
    dgrasp.add_argument(
        "--mass",
        default="real",
        metavar="real|KG",
        help="object masses: 'real' (the labels' YCB masses; default) or one mass in kg "
        "for every object (the SemGrasp lift test uses 0.3)",
    )
    dgrasp.add_argument("--force", action="store_true", help="replace FILE if it exists")
    add_no_progress(dgrasp)
    dgrasp.set_defaults(run=handler(_dgrasp, dgrasp))


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def _dgrasp(args: argparse.Namespace) -> int:
    from semgrasp_env.importers import import_dgrasp

    result = import_dgrasp(
        args.labels,
        args.meshes,
        args.out,
        mass=args.mass,
        progress=not args.no_progress,
        overwrite=args.force,
    )
    objects = ", ".join(f"{name} {kg:.3g} kg" for name, kg in sorted(result.objects.items()))
    print(
        f"imported {len(result.grasps)} grasp(s) of {len(result.objects)} object(s) -> {result.out}"
    )
    print(f"objects: {objects}")
    if result.registered:
        print(f"registered or updated: {', '.join(result.registered)}")
    return 0
