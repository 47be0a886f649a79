"""``semgrasp-env annotate GRASPS``: which fingers touch, which part, and an instruction."""

from __future__ import annotations

import argparse

from semgrasp_env.cli._common import (
    GRASPS_HELP,
    HelpFormatter,
    add_no_progress,
    exit_codes_epilog,
    handler,
)

__all__ = ["EXIT_CODES", "register", "run"]

#: Exit codes of ``semgrasp-env annotate``.
EXIT_CODES = {
    0: "every grasp of the file was annotated",
    1: "some entries were rejected (invalid, or not in the MANO form; listed with their "
    "reasons); the others were annotated and written",
    2: "bad usage or input: unreadable grasp file, no valid grasp",
    130: "interrupted (Ctrl-C); nothing is written",
}


def register(subparsers) -> None:
    """Add the ``annotate`` subcommand."""
    parser = subparsers.add_parser(
        "annotate",
        help="annotate grasps: fingers in contact (< 3 mm), parts touched, instruction text",
        description=(
            "CapGrasp-style low-level annotation of each MANO-form grasp in GRASPS: the "
            "fingers closer than 3 mm to the object (measured with the simulated hand's "
            "capsules and palm), the parts they touch (objects with part labels), the "
            "penetration depth and an instruction built from them. Prints a table; --out "
            "writes the annotations as JSON lines; --grasps-out writes the grasps with the "
            "instruction as their text. Entries that fail validation, and keypoint-form "
            "grasps (contacts need the hand pose), are listed with their reasons and left "
            "out. The first annotation of an object builds its distance field (seconds; "
            "cached after)."
        ),
        epilog=exit_codes_epilog(EXIT_CODES),
        formatter_class=HelpFormatter,
    )
    parser.add_argument("grasps", metavar="GRASPS", help=GRASPS_HELP)
    parser.add_argument("--out", default=None, help="write annotations to this .jsonl file")
    parser.add_argument(
        "--grasps-out", default=None, help="write the grasps with the generated text here"
    )
    parser.add_argument(
        "--keep-text",
        action="store_true",
        help="with --grasps-out: keep texts the grasps already have",
    )
    parser.add_argument(
        "--threshold-mm", type=float, default=3.0, help="contact distance (default 3 mm)"
    )
    add_no_progress(parser)
    parser.set_defaults(run=handler(run, parser))


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from tqdm.auto import tqdm

    from semgrasp_env.cli._common import EXIT_PARTIAL, load_valid_grasps, report_rejected
    from semgrasp_env.errors import SemGraspError
    from semgrasp_env.grasp_io import RejectedEntry, save_grasps
    from semgrasp_env.synthesis import annotate, load_target

    if not 0 < args.threshold_mm < 50:
        raise SemGraspError(f"--threshold-mm must be in (0, 50), got {args.threshold_mm}")
    loaded = load_valid_grasps(args.grasps)
    rejected = list(loaded.rejected)
    total = len(loaded.grasps) + len(rejected)
    grasps = []
    for g in loaded.grasps:
        if g.form == "mano":
            grasps.append(g)
        else:  # the loader keeps no entry index for valid grasps: the id names it
            reason = (
                f"grasp {g.id!r} is in the {g.form} form; annotation needs the MANO form "
                "(global_orient, transl, hand_pose): contacts are measured with the hand pose"
            )
            rejected.append(RejectedEntry(None, g.id, reason, None))
    if not grasps:
        raise SemGraspError(
            f"GRASPS {args.grasps}: no grasp to annotate ({len(rejected)} rejected; "
            "annotation needs MANO-form grasps)"
        )
    targets = {}
    rows = []
    bar = tqdm(grasps, desc="annotating", unit="grasp", disable=args.no_progress, leave=False)
    bar.write(f"{'grasp':<22} {'fingers':<30} {'palm':<5} {'part':<8} {'pen mm':>6}  text")
    for g in bar:
        if g.object not in targets:
            bar.set_postfix_str(f"{g.object}: distance field (cached after)")
            targets[g.object] = load_target(g.object)
            bar.set_postfix_str(g.object)
        a = annotate(g, targets[g.object], threshold_m=args.threshold_mm / 1000.0)
        rows.append(a)
        fingers = ",".join(a.fingers) or "-"
        part = a.parts[0] if a.parts else "-"
        bar.write(
            f"{a.id:<22} {fingers:<30} {'yes' if a.palm else 'no':<5} {part:<8} "
            f"{1000 * a.penetration_m:6.1f}  {a.text}"
        )
    bar.close()
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "w", encoding="utf-8") as fh:
            for a in rows:
                fh.write(json.dumps(a._asdict()) + "\n")
        print(f"wrote {len(rows)} annotations to {out}")
    if args.grasps_out:
        annotated = [
            g if (args.keep_text and g.text) else g.replace(text=a.text)
            for g, a in zip(grasps, rows, strict=True)
        ]
        save_grasps(args.grasps_out, annotated)
        print(f"wrote {len(annotated)} grasps with texts to {args.grasps_out}")
    report_rejected(rejected, total)
    return EXIT_PARTIAL if rejected else 0
