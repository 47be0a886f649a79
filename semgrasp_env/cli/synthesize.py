"""``semgrasp-env synthesize OBJECT_OR_MESH --n 8 --out FILE``: reference grasps for any object."""

from __future__ import annotations

import argparse

from semgrasp_env.cli._common import add_no_progress, handler

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``synthesize`` subcommand."""
    parser = subparsers.add_parser(
        "synthesize",
        help="synthesise reference grasps of an object or mesh with the MANO-like hand",
        description=(
            "Optimise N diverse grasps of OBJECT_OR_MESH (a bundled/registered object name or "
            "a mesh file in metres) for the MANO-like hand: approach and close, then gradient "
            "refinement of contact, penetration, force closure and pose terms; keep grasps "
            "that penetrate at most 5 mm, touch with >= 3 fingers including the thumb and "
            "pass the physics check (by default the MANO lift environment's scripted lift). "
            "Each grasp gets a CapGrasp-style instruction text. Deterministic for a seed."
        ),
    )
    parser.add_argument("object", metavar="OBJECT_OR_MESH", help="object name or mesh path")
    parser.add_argument("--n", type=int, default=8, help="number of grasps (default 8)")
    parser.add_argument("--out", required=True, help="grasp file to write (.npz/.json/.jsonl)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--physics",
        choices=("lift", "hold", "none"),
        default="lift",
        help="physics check of candidates (default: lift, the MANO lift env's scripted lift)",
    )
    parser.add_argument(
        "--max-rounds",
        type=int,
        default=None,
        help="rounds of candidates before giving up (default: the config's, 8)",
    )
    parser.add_argument("--batch", type=int, default=None, help="candidates per round (default 32)")
    parser.add_argument(
        "--iterations", type=int, default=None, help="optimiser steps per round (default 300)"
    )
    add_no_progress(parser)
    parser.set_defaults(run=handler(run, parser))


def run(args: argparse.Namespace) -> int:
    import dataclasses
    from pathlib import Path

    from semgrasp_env.errors import SemGraspError
    from semgrasp_env.grasp_io import GRASP_SUFFIXES, save_grasps
    from semgrasp_env.synthesis import SynthesisConfig, synthesize

    out = Path(args.out)
    if out.suffix.lower() not in GRASP_SUFFIXES:
        raise SemGraspError(f"--out {args.out!r}: use a {', '.join(GRASP_SUFFIXES)} file name")
    if args.n < 1:
        raise SemGraspError(f"--n must be at least 1, got {args.n}")
    overrides = {
        k: v
        for k, v in (
            ("max_rounds", args.max_rounds),
            ("batch", args.batch),
            ("iterations", args.iterations),
        )
        if v is not None
    }
    config = dataclasses.replace(SynthesisConfig(physics_check=args.physics), **overrides)
    result = synthesize(
        args.object, n=args.n, seed=args.seed, config=config, progress=not args.no_progress
    )
    save_grasps(out, result.grasps)
    for grasp, report in zip(result.grasps, result.reports, strict=True):
        print(
            f"{grasp.id:<20} pen {1000 * report.penetration_m:4.1f} mm  "
            f"{report.physics} slide {1000 * report.physics_slide_m:5.1f} mm  {grasp.text}"
        )
    print(
        f"wrote {len(result.grasps)} grasps to {out} ({result.accepted} of "
        f"{result.candidates} candidates passed; {result.seconds:.1f} s, "
        f"{result.seconds / len(result.grasps):.1f} s per grasp)"
    )
    return 0
