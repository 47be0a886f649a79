"""``semgrasp-env demo``: lift the bundled default grasps with the MANO-like hand."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="lift the bundled default grasps with the MANO hand and print the verdicts",
        description=(
            "Put the bundled reference grasps (assets/grasps/default.npz) into MuJoCo with "
            "the MANO-like hand, run the scripted controller (approach, squeeze, lift 10 cm) "
            "and print, per grasp, whether the object held (slid <= 4 cm relative to the "
            "hand), then the success rate per object."
        ),
    )
    parser.add_argument("--limit", type=int, default=None, help="lift only the first N grasps")
    parser.add_argument("--seed", type=int, default=0, help="environment seed (default 0)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import time
    from collections import defaultdict

    from semgrasp_env.controllers import ScriptedGrasp
    from semgrasp_env.envs.mano_lift import MANOLiftEnv

    env = MANOLiftEnv()
    controller = ScriptedGrasp(env)
    n = len(env.grasps) if args.limit is None else min(args.limit, len(env.grasps))
    by_object: dict[str, list[bool]] = defaultdict(list)
    start = time.perf_counter()
    print(f"{'grasp':<22} {'object':<10} {'verdict':<12} {'slide cm':>8} {'lift cm':>8}")
    for i in range(n):
        obs, info = env.reset(seed=args.seed + i, options={"grasp_index": i})
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, step_info = env.step(controller(obs))
        verdict = "held" if step_info["is_success"] else step_info.get("failure", "?")
        by_object[info["object"]].append(step_info["is_success"])
        print(
            f"{info['grasp_id']:<22} {info['object']:<10} {verdict:<12} "
            f"{100 * step_info['max_slide_m']:8.2f} {100 * step_info['lift_m']:8.2f}"
        )
    env.close()
    total = [s for v in by_object.values() for s in v]
    print()
    for name, results in sorted(by_object.items()):
        print(f"{name:<10} {sum(results)}/{len(results)} held")
    rate = sum(total) / max(len(total), 1)
    print(
        f"success rate {100 * rate:.1f} % over {len(total)} grasps "
        f"({time.perf_counter() - start:.1f} s)"
    )
    return 0
