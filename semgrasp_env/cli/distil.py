"""``semgrasp-env distil``: a variant selector from a per-reference search (policies.selector)."""

from __future__ import annotations

import argparse
import os

from semgrasp_env.cli._common import add_no_progress, handler

__all__ = ["register"]


def register(subparsers) -> None:
    """Add the ``distil`` subcommand."""
    parser = subparsers.add_parser(
        "distil",
        help="search-then-distil: learn which scripted variant lifts each reference",
        description=(
            "Run each of 15 scripted variants (squeeze x the wrist 1 cm back, at or deeper "
            "along the palm normal, as residual actions) on every training and validation "
            "reference, then fit a small network that picks a variant from the episode's "
            "first observation; its epoch is chosen on the validation references. Writes "
            "OUT/selector.pt (score with --policy OUT/selector.pt), OUT/selector.json and "
            "the search under OUT/search (rerun to resume)."
        ),
    )
    parser.add_argument(
        "--hand", choices=("mano", "shadow"), required=True, help="the hand it drives"
    )
    parser.add_argument("--grasps", required=True, help="training references (a grasp file)")
    parser.add_argument(
        "--eval-grasps", required=True, help="validation references: choose the epoch"
    )
    parser.add_argument("--out", required=True, help="output folder (reused on a rerun)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the fit (default 0)")
    parser.add_argument("--epochs", type=int, default=300, help="passes of the fit (300)")
    parser.add_argument(
        "--workers",
        type=int,
        default=len(os.sched_getaffinity(0)),
        help="processes for the search (default: the CPUs)",
    )
    add_no_progress(parser)
    parser.set_defaults(run=handler(_run, parser))


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from semgrasp_env.errors import SemGraspError
    from semgrasp_env.policies.selector import RECORD_FILE, SELECTOR_FILE, distil

    for flag, path in (("--grasps", args.grasps), ("--eval-grasps", args.eval_grasps)):
        if not Path(path).is_file():
            raise SemGraspError(f"{flag} {path}: no such file; pass a grasp file")
    if args.workers < 1 or args.epochs < 5:
        raise SemGraspError("--workers must be at least 1 and --epochs at least 5")
    fit = distil(args.hand, args.grasps, args.eval_grasps, args.out, seed=args.seed,
                 epochs=args.epochs, workers=args.workers,
                 progress=not args.no_progress)  # fmt: skip
    rates = fit.selector.metadata["validation"]
    print(
        "validation success: "
        + ", ".join(f"{k.replace('_', ' ')} {100 * v:.1f} %" for k, v in rates.items())
    )
    out = Path(args.out)
    print(f"wrote {out / SELECTOR_FILE} and {out / RECORD_FILE} (epoch {fit.best_epoch})")
    return 0
