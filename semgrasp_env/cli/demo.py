"""``semgrasp-env demo``: score the bundled default grasps beside broken copies of them.

A newcomer should see both verdicts: the bundled ``default`` set (grasps the scripted lift
holds) is scored together with one deliberately broken copy of each grasp, half of them
with the fingers opened half way (:func:`semgrasp_env.synthesis.perturb`,
``finger_open=0.5``) and half with the wrist backed off 3 cm from the object
(``translation_m=0.03, direction="back"``). The output goes to ``./semgrasp-demo`` (or
``--out``): ``results.jsonl``, ``summary.json`` and ``report.md``, as ``score`` writes them.
"""

from __future__ import annotations

import argparse

from semgrasp_env.cli._common import DEFAULT_PICTURES, HelpFormatter, add_no_progress, handler

__all__ = ["BROKEN_COPIES", "DEFAULT_OUT", "demo_grasps", "register", "run"]

#: Where the demo writes unless ``--out`` says otherwise (relative to the working directory).
DEFAULT_OUT = "semgrasp-demo"

#: The broken copies: id suffix -> (label, keyword arguments of ``perturb``).
BROKEN_COPIES = {
    "open50": ("fingers opened half way", {"finger_open": 0.5}),
    "t30mm": ("wrist 3 cm back from the object", {"translation_m": 0.03, "direction": "back"}),
}


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="score the bundled default grasps beside broken copies of them",
        description=(
            "Score the bundled reference grasps (the 'default' set: grasps the scripted lift "
            "holds) and, beside them, one broken copy of each: half with the fingers opened "
            "half way, half with the wrist backed off 3 cm from the object. The hand is the "
            "MANO-like one and the policy the best available (the shipped PPO policy if its "
            "model card measured a held-out success at least 10 points above the scripted "
            "controller's, else the scripted controller: approach, squeeze, lift 10 cm). "
            "Prints how many of each group held: the originals should, the copies should "
            "not. Everything goes to --out (default ./semgrasp-demo): results.jsonl, "
            "summary.json, report.md with plots and pictures. Rerunning with the same "
            "folder resumes (instant when complete)."
        ),
        formatter_class=HelpFormatter,
    )
    parser.add_argument(
        "--hand", choices=("mano", "shadow", "both"), default="mano", help="hand (default mano)"
    )
    parser.add_argument(
        "--limit", type=int, default=None, metavar="N", help="score only the first N grasps"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    parser.add_argument(
        "--workers", type=int, default=None, metavar="W", help="processes (default: all cores)"
    )
    parser.add_argument(
        "--out", default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default {DEFAULT_OUT})"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="empty --out first if it holds another run (a demo with other options)",
    )
    parser.add_argument(
        "--pictures",
        type=int,
        default=DEFAULT_PICTURES,
        metavar="N",
        help=f"grasps per hand rendered in the report (default {DEFAULT_PICTURES}; 0: none)",
    )
    add_no_progress(parser)
    parser.set_defaults(run=handler(run, parser))


def demo_grasps(limit: int | None = None) -> list:
    """The bundled default grasps (the first ``limit``) followed by their broken copies.

    Copy ``i`` of grasp ``i`` is the first kind of :data:`BROKEN_COPIES` for even ``i``,
    the second for odd ``i``; the copies' ids end in ``~open50`` or ``~t30mm``.
    """
    from semgrasp_env.grasp_io import load_grasps
    from semgrasp_env.paths import grasp_file
    from semgrasp_env.synthesis import perturb

    originals = load_grasps(grasp_file("default"))[:limit]
    copies = []
    kinds = list(BROKEN_COPIES.values())
    for i, grasp in enumerate(originals):
        _, kwargs = kinds[i % len(kinds)]
        copies += perturb([grasp], seed=i, **kwargs)
    return originals + copies


def _group(grasp_id: str) -> str:
    suffix = grasp_id.rpartition("~")[2] if "~" in grasp_id else ""
    return BROKEN_COPIES[suffix][0] if suffix in BROKEN_COPIES else "originals"


def print_groups(out, summary: dict, file=None) -> None:
    """Print held / scored per hand and group (originals, each kind of copy), then the
    failure reasons and whatever was not scored or drawn."""
    import json
    from collections import Counter
    from pathlib import Path

    held: Counter = Counter()
    scored: Counter = Counter()
    for line in (Path(out) / "results.jsonl").read_text(encoding="utf-8").splitlines():
        r = json.loads(line)
        if r.get("status") == "scored":
            key = (r["hand"], _group(r["id"]))
            scored[key] += 1
            held[key] += bool(r["success"])
    print(f"held / scored (policy {summary['policy']}, protocol {summary['protocol']}):", file=file)
    for key in sorted(scored, key=lambda k: (k[0], k[1] != "originals", k[1])):
        hand, group = key
        n, k = scored[key], held[key]
        print(f"  {hand:<6} {group:<32} {k:>3} / {n:<3} ({100 * k / n:.0f} %)", file=file)
    if summary["failures"]:
        reasons = ", ".join(f"{k} {v}" for k, v in summary["failures"].items())
        print(f"failures: {reasons}", file=file)
    for r in summary.get("not_scored", [])[:5]:
        print(f"not scored: {r['id']}: {r['reason']}", file=file)
    if summary.get("pictures_error"):
        print(f"pictures skipped: {summary['pictures_error']}", file=file)


def run(args: argparse.Namespace) -> int:
    import shutil
    from pathlib import Path

    from semgrasp_env.cli.score import exit_code
    from semgrasp_env.errors import ConfigError
    from semgrasp_env.scoring import ResultsError, best_policy, score_grasps
    from semgrasp_env.scoring.envs import resolve_hands

    if args.limit is not None and args.limit < 1:
        raise ConfigError(f"--limit must be >= 1, got {args.limit}")
    hands = resolve_hands(args.hand)
    chosen = {h: best_policy(h) for h in hands}
    policy = "trained" if all(p != "scripted" for p in chosen.values()) else "scripted"
    grasps = demo_grasps(args.limit)
    out = Path(args.out)
    if args.force and out.is_dir() and any(out.iterdir()):
        if not ((out / "run.json").exists() or (out / "results.jsonl").exists()):
            raise ResultsError(
                f"--out {out} is not empty and holds no semgrasp-env run; --force only "
                "empties folders of earlier runs: pass another --out"
            )
        shutil.rmtree(out)
    n = len(grasps) // 2
    print(
        f"scoring {n} bundled grasps and {n} broken copies with the {' and '.join(hands)} "
        f"hand, policy {policy} -> {out}/"
    )
    command = "semgrasp-env demo" + (f" --limit {args.limit}" if args.limit else "")
    summary = score_grasps(
        grasps,
        out,
        hand=hands,
        policy=policy,
        seed=args.seed,
        workers=args.workers,
        pictures=args.pictures,
        progress=not args.no_progress,
        command=command,
    )
    print_groups(out, summary)
    print(f"report: {out}/report.md (per-grasp results: {out}/results.jsonl)")
    return exit_code(summary)
