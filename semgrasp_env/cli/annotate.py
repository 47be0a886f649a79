"""``semgrasp-env annotate GRASPS``: which fingers touch, which part, and an instruction."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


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
            "instruction as their text."
        ),
    )
    parser.add_argument("grasps", metavar="GRASPS", help="grasp file (.npz/.json/.jsonl)")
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
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from semgrasp_env.errors import SemGraspError
    from semgrasp_env.grasp_io import load_grasps, save_grasps
    from semgrasp_env.synthesis import annotate, load_target

    if not 0 < args.threshold_mm < 50:
        raise SemGraspError(f"--threshold-mm must be in (0, 50), got {args.threshold_mm}")
    grasps = load_grasps(args.grasps)
    targets = {}
    rows = []
    print(f"{'grasp':<22} {'fingers':<30} {'palm':<5} {'part':<8} {'pen mm':>6}  text")
    for g in grasps:
        if g.object not in targets:
            targets[g.object] = load_target(g.object)
        a = annotate(g, targets[g.object], threshold_m=args.threshold_mm / 1000.0)
        rows.append(a)
        fingers = ",".join(a.fingers) or "-"
        part = a.parts[0] if a.parts else "-"
        print(
            f"{a.id:<22} {fingers:<30} {'yes' if a.palm else 'no':<5} {part:<8} "
            f"{1000 * a.penetration_m:6.1f}  {a.text}"
        )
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
    return 0
