"""``semgrasp-env score``: the lift success of a file of generated grasps, with a report."""

from __future__ import annotations

import argparse
import sys

from semgrasp_env.cli._common import GRASPS_HELP, add_no_progress

__all__ = ["EXIT_CODES", "register", "run"]

#: Exit codes of ``semgrasp-env score``.
EXIT_CODES = {
    0: "every entry was scored (whatever the success rate)",
    1: "scored, but some entries were rejected (malformed, unknown object) or hit an "
    "error; each is a line of results.jsonl with its reason",
    2: "bad usage or input: unreadable or corrupt grasp file, no valid grasp, unknown hand "
    "or policy, a missing or unreadable policy file, a negative seed; or an output folder "
    "that holds another run, is in use by another run (it is named), or cannot be written "
    "(read-only, disk full: results written before are kept; rerun to resume)",
    130: "interrupted (Ctrl-C); results so far are kept: rerun the same command to resume",
}

_EPILOG = "exit codes:\n" + "\n".join(f"  {k:<4} {v}" for k, v in EXIT_CODES.items())


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "score",
        help="score a file of generated grasps by lift success (results, summary, report)",
        description=(
            "Put each grasp of GRASPS into MuJoCo with the chosen hand, let the policy take "
            "it and lift the object 10 cm, and judge it (held: slid <= 4 cm relative to the "
            "hand). Writes DIR/results.jsonl (one line per grasp, hand and trial, as they "
            "finish; rerunning with the same DIR resumes), DIR/summary.json (success rate, "
            "Wilson 95 % interval, by object and instruction, physical metrics) and "
            "DIR/report.md (which grasps held and why not) with plots and pictures, beside "
            "DIR/grasps.csv (every episode). One run at a time may use DIR; a rerun retries "
            "episodes that ended in an error (up to 3 attempts)."
        ),
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("grasps", metavar="GRASPS", help=GRASPS_HELP)
    parser.add_argument(
        "--hand", choices=("mano", "shadow", "both"), default="mano", help="hand (default mano)"
    )
    parser.add_argument(
        "--policy",
        default="scripted",
        metavar="{scripted,mano,shadow,trained,PATH}",
        help="scripted controller (default), a shipped PPO policy (mano, shadow; trained: "
        "each hand's own), the path of a stable-baselines3 PPO .zip (vecnormalize.pkl "
        "beside it is used), or a variant selector .pt (semgrasp-env distil)",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--trials", type=int, default=1, metavar="K", help="episodes per grasp (default 1)"
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="W",
        help="processes (default: all cores); with --backend ray, tasks at a time "
        "(default: every CPU of the cluster)",
    )
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local: this machine's process pool (default); ray: the chunks as Ray tasks "
        "on a cluster (pip install 'semgrasp-env[ray]'; objects and policies travel with "
        "the work; the same results.jsonl, resume and report)",
    )
    parser.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="with --backend ray: the cluster to use (auto, ray://HOST:10001, HOST:6379); "
        "default: start a local Ray instance for this run",
    )
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="seed, >= 0 (default 0)")
    parser.add_argument(
        "--protocol",
        choices=("semgrasp", "dgrasp"),
        default="semgrasp",
        help="semgrasp: lift 10 cm (default); dgrasp: the table drops away",
    )
    parser.add_argument(
        "--pictures",
        type=int,
        default=4,
        metavar="N",
        help="grasps per hand rendered in the report (default 4; 0: none)",
    )
    parser.add_argument(
        "--no-metrics",
        action="store_true",
        help="skip the physical metrics (penetration, intersection volume, displacement)",
    )
    parser.add_argument(
        "--max-penetration",
        type=float,
        default=None,
        metavar="CM",
        help="also fail a held grasp whose pose, as given, reaches deeper than CM into the "
        "object (the MANO-like hand at the reference, for either hand; failure "
        "'penetrating'). 0.5 is Grasp-as-You-Say's rule (held and max penetration < 5 mm). "
        "Default: the lift verdict alone",
    )
    add_no_progress(parser)
    parser.set_defaults(run=run)


def print_summary(summary: dict, file=None) -> None:
    """Print the headline numbers of a summary."""
    file = file or sys.stdout

    def pct(x):
        return "-" if x is None else f"{100 * x:.1f} %"

    lo, hi = summary["ci95"]
    print(
        f"hand {summary['hand']}, policy {summary['policy']}, protocol {summary['protocol']}: "
        f"{summary['successes']}/{summary['n']} held, success {pct(summary['success_rate'])} "
        f"(95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)",
        file=file,
    )
    for hand, block in summary["by_hand"].items():
        for name, r in block["by_object"].items():
            print(
                f"  {hand:<6} {name:<12} {r['successes']:>4}/{r['n']:<4} "
                f"{pct(r['success_rate']):>8}",
                file=file,
            )
        mean = {
            k: "-" if v["mean"] is None else f"{v['mean']:.2f}"
            for k, v in block["metrics"].items()
            if isinstance(v, dict)
        }
        print(
            f"  {hand:<6} penetration {mean['penetration_cm']} cm, intersection "
            f"{mean['intersection_cm3']} cm3, displacement {mean['displacement_cm']} cm "
            "(means over grasps)",
            file=file,
        )
        formed = block["formation_error_m"]["median"]
        if formed is not None:
            print(
                f"  {hand:<6} formation error {100 * formed:.2f} cm (median: how far the hand "
                "was from the grasp given when the close ended)",
                file=file,
            )
    if summary.get("max_penetration_cm") is not None:
        print(
            f"  success also needs the grasp as given to be at most "
            f"{summary['max_penetration_cm']:g} cm inside the object (--max-penetration)",
            file=file,
        )
    if summary["failures"]:
        reasons = ", ".join(f"{k} {v}" for k, v in summary["failures"].items())
        print(f"  failures: {reasons}", file=file)
    if summary["rejected"] or summary["errors"]:
        print(
            f"  not scored: {summary['rejected']} rejected, {summary['errors']} errors:",
            file=file,
        )
        total = summary.get("not_scored_total", len(summary["not_scored"]))
        groups = summary.get("not_scored_by_reason") or []
        if total > 10 and len(groups) > 0:
            print("    by reason:", file=file)
            for g in groups[:8]:
                print(f"    {g['count']:>7} x {g['reason']}", file=file)
            if len(groups) > 8:
                print(f"    ... and {len(groups) - 8} more reasons (report.md)", file=file)
            print("    the first ones:", file=file)
        shown = 5 if total > 10 else 10
        for r in summary["not_scored"][:shown]:
            print(f"    entry {r['entry']} ({r['id']}): {r['reason']}", file=file)
        if total > shown:
            print(f"    ... and {total - shown} more (results.jsonl)", file=file)
    if summary.get("not_retried"):
        print(
            f"  {summary['not_retried']} episode(s) ended in an error "
            f"{summary.get('max_attempts', 3)} times and are no longer retried by a rerun: "
            "fix the cause (see score.log), then score them into another --out folder",
            file=file,
        )
    if summary.get("pictures_error"):
        print(f"  pictures skipped: {summary['pictures_error']}", file=file)
    if summary.get("plots_error"):
        for name, why in summary["plots_error"].items():
            print(f"  plot {name} not drawn: {why}", file=file)


def exit_code(summary: dict) -> int:
    """0 all scored, 1 some not scored, 2 nothing could be scored."""
    if summary["n"] == 0 and (summary["rejected"] or summary["errors"]):
        return 2
    return 1 if summary["rejected"] or summary["errors"] else 0


def _command(args: argparse.Namespace) -> str:
    """The command line that reproduces this run (canonical form)."""
    import shlex

    parts = [
        "semgrasp-env",
        "score",
        args.grasps,
        "--hand",
        args.hand,
        "--policy",
        str(args.policy),
        "--out",
        args.out,
        "--trials",
        str(args.trials),
        "--seed",
        str(args.seed),
        "--protocol",
        args.protocol,
    ]
    if args.no_metrics:
        parts.append("--no-metrics")
    if args.max_penetration is not None:
        parts += ["--max-penetration", f"{args.max_penetration:g}"]
    if args.backend != "local":
        parts += ["--backend", args.backend]
    if args.address is not None:
        parts += ["--address", args.address]
    return shlex.join(parts)


def run(args: argparse.Namespace) -> int:
    from semgrasp_env.paths import grasp_file
    from semgrasp_env.scoring import score_grasps

    summary = score_grasps(
        grasp_file(args.grasps),  # a file, or a bundled set by name (default, train, heldout)
        args.out,
        hand=args.hand,
        policy=args.policy,
        trials=args.trials,
        workers=args.workers,
        seed=args.seed,
        protocol=args.protocol,
        metrics=not args.no_metrics,
        max_penetration_cm=args.max_penetration,
        pictures=args.pictures,
        progress=not args.no_progress,
        command=_command(args),
        backend=args.backend,
        address=args.address,
    )
    stale = summary.get("stale_lock")
    if stale:
        print(
            f"semgrasp-env score: note: took over the folder from a run that is gone (pid "
            f"{stale.get('pid', '?')} on {stale.get('host', '?')}, started "
            f"{stale.get('started', '?')})",
            file=sys.stderr,
        )
    print_summary(summary)
    print(f"report: {summary['out']}/report.md")
    code = exit_code(summary)
    if code == 2:
        print(
            "semgrasp-env score: error: no grasp could be scored; see the reasons above",
            file=sys.stderr,
        )
    return code
