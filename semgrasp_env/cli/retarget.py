"""``semgrasp-env retarget GRASPS --out FILE``: fit the Shadow hand to MANO grasps.

Reads a grasp file (``.npz``/``.json``/``.jsonl``) or a bundled set by name, retargets
every valid grasp as the Shadow lift environment does
(:func:`semgrasp_env.envs.hands.retarget_grasps`: from the keypoints alone, or with
``--object`` the contact stage on each grasp's object, as ``fit_with_object=True``) and
writes the fits to
``FILE`` (``.npz``; format in :mod:`semgrasp_env.retarget.fits_io`, read back with
:func:`semgrasp_env.retarget.load_fits`). Invalid entries are listed with their reasons and
left out, as ``score`` does. Prints a summary: fingertip residuals, unreachable grasps,
limit and coupling violations, time per grasp.
"""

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

#: Exit codes of ``semgrasp-env retarget``.
EXIT_CODES = {
    0: "every grasp of the file was retargeted",
    1: "some entries were rejected (listed with their reasons); the others were "
    "retargeted and written",
    2: "bad usage or input: unreadable grasp file, no valid grasp, an --out that is not .npz",
    130: "interrupted (Ctrl-C); nothing is written",
}


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "retarget",
        help="fit the Shadow hand to MANO grasps (keypoint retargeting) and save the fits",
        description=(
            "Retarget each grasp of GRASPS to the Shadow hand by fitting its keypoint sites "
            "to the MANO keypoints (mink IK with joint-limit and coupling losses), and write "
            "the Shadow qpos, residuals and flags to FILE (.npz, read by retarget.load_fits "
            "and the Shadow lift environment). The fit is the Shadow lift environment's: "
            "from the keypoints alone by default, or with --object a contact stage on each "
            "grasp's object (as ShadowLiftEnv(fit_with_object=True)). Entries of GRASPS "
            "that fail validation are listed with their reasons and left out; the others "
            "are retargeted."
        ),
        epilog=exit_codes_epilog(EXIT_CODES),
        formatter_class=HelpFormatter,
    )
    parser.add_argument("grasps", metavar="GRASPS", help=GRASPS_HELP)
    parser.add_argument("--out", required=True, metavar="FILE", help="output fits file (.npz)")
    parser.add_argument(
        "--max-iterations",
        type=int,
        default=None,
        metavar="N",
        help="mink iterations per grasp (default: RetargetConfig's, 8)",
    )
    parser.add_argument(
        "--object",
        action="store_true",
        help="add the contact stage: the Shadow links standing for the MANO parts within 3 mm "
        "of the object end on its convex hulls, the others clear of it "
        "(needs the grasps' objects registered or bundled)",
    )
    add_no_progress(parser)
    parser.set_defaults(run=handler(run, parser))


def run(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    import numpy as np

    from semgrasp_env import retarget
    from semgrasp_env.cli._common import EXIT_PARTIAL, load_valid_grasps, report_rejected

    out = Path(args.out)
    if out.suffix.lower() != ".npz":
        raise retarget.FitsFileError(f"--out {out}: the fits file must end in .npz")
    loaded = load_valid_grasps(args.grasps)
    grasps = loaded.grasps
    from semgrasp_env.envs.hands import retarget_grasps

    overrides = {} if args.max_iterations is None else {"max_iterations": args.max_iterations}
    config = retarget.RetargetConfig(**overrides)
    start = time.perf_counter()
    fits = retarget_grasps(
        grasps, with_object=args.object, config=config, progress=not args.no_progress
    )
    seconds = time.perf_counter() - start
    retarget.save_fits(out, fits, config=config)
    n = len(fits)
    print(f"retargeted {n} grasp(s) to the Shadow hand -> {out}")
    if n:
        tips = np.array([f.tip_residuals for f in fits]) * 1000
        unreachable = [f.id for f in fits if f.unreachable]
        print(
            f"fingertip residual: median {np.median(tips):.1f} mm, "
            f"95th percentile {np.percentile(tips, 95):.1f} mm, max {tips.max():.1f} mm"
        )
        print(
            f"largest joint-limit violation {max(f.max_limit_violation for f in fits):.1e} rad, "
            f"coupling violation {max(f.coupling_violation for f in fits):.1e} m"
        )
        shown = ", ".join(unreachable[:5]) + (" ..." if len(unreachable) > 5 else "")
        print(
            f"unreachable (a fingertip off by > {1000 * config.unreachable_tip_m:.0f} mm): "
            f"{len(unreachable)}" + (f" ({shown})" if unreachable else "")
        )
        if args.object:
            gaps = np.concatenate([f.contact_gaps[f.contacts] for f in fits]) * 1000
            pen = np.array([f.penetration for f in fits]) * 1000
            if gaps.size:
                print(
                    f"contact stage: {gaps.size} MANO contacts, their Shadow links within 1 mm "
                    f"of the surface for {100 * np.mean(np.abs(gaps) <= 1.0):.1f} %; "
                    f"penetration median {np.median(pen):.1f} mm, max {pen.max():.1f} mm"
                )
        print(f"{1000 * seconds / n:.2f} ms per grasp")
    report_rejected(loaded.rejected, n + len(loaded.rejected))
    return EXIT_PARTIAL if loaded.rejected else 0
