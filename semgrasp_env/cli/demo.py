"""``semgrasp-env demo``: score the bundled default grasps and print the summary."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="score the bundled default grasps with the best available policy",
        description=(
            "Score the bundled reference grasps (assets/grasps/default.npz) with the "
            "MANO-like hand and the best policy available (the shipped PPO policy if its "
            "model card measured a held-out success at least 10 points above the scripted "
            "controller's, else the scripted controller: approach, squeeze, lift 10 cm), and "
            "print the summary: success rate with its 95 %% interval, per object, and the "
            "physical metrics. The full output (results.jsonl, summary.json, report.md) "
            "goes to --out (default: a fresh temporary folder)."
        ),
    )
    parser.add_argument(
        "--hand", choices=("mano", "shadow", "both"), default="mano", help="hand (default mano)"
    )
    parser.add_argument("--limit", type=int, default=None, help="score only the first N grasps")
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    parser.add_argument("--workers", type=int, default=None, help="processes (default: all)")
    parser.add_argument("--out", default=None, metavar="DIR", help="output folder")
    parser.add_argument("--pictures", type=int, default=2, help="pictures per hand (default 2)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import tempfile

    from semgrasp_env.cli.score import print_summary
    from semgrasp_env.grasp_io import load_grasps
    from semgrasp_env.paths import asset_path
    from semgrasp_env.scoring import best_policy, score_grasps
    from semgrasp_env.scoring.envs import resolve_hands

    hands = resolve_hands(args.hand)
    chosen = {h: best_policy(h) for h in hands}
    policy = "trained" if all(p != "scripted" for p in chosen.values()) else "scripted"
    grasps = asset_path("grasps", "default.npz")
    if args.limit is not None:
        if args.limit < 1:
            from semgrasp_env.errors import ConfigError

            raise ConfigError(f"--limit must be >= 1, got {args.limit}")
        grasps = load_grasps(grasps)[: args.limit]
    out = args.out or tempfile.mkdtemp(prefix="semgrasp-demo-")
    print(f"scoring the bundled grasps with the {' and '.join(hands)} hand, policy {policy}")
    summary = score_grasps(
        grasps,
        out,
        hand=hands,
        policy=policy,
        seed=args.seed,
        workers=args.workers,
        pictures=args.pictures,
        command="semgrasp-env demo" + (f" --limit {args.limit}" if args.limit else ""),
    )
    print_summary(summary)
    print(f"report: {summary['out']}/report.md")
    return 0
