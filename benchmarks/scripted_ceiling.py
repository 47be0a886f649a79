"""How many references of a grasp set can any simple variant of the scripted controller lift?

A ceiling for what a policy that stays near the reference can reach (issue 7's target is
>= 85 % on the held-out set). For each grasp it runs ScriptedGrasp under a grid of
variants — squeeze 0 / 0.15 / 0.3 / 0.6 / 1.0, wrist moved 1 cm towards or away from the
object along the palm normal or left at the reference — and counts a grasp as liftable if
any variant lifts it. Prints, per set: the default controller's success, the best single
variant's, and the share liftable by some variant ("oracle").

    .venv/bin/python benchmarks/scripted_ceiling.py [--hand mano] [--sets heldout,train]
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from semgrasp_env import load_grasps
from semgrasp_env.controllers import ScriptedGrasp
from semgrasp_env.mano.kinematics import palm_normal
from semgrasp_env.paths import asset_path
from semgrasp_env.scoring.envs import make_env
from semgrasp_env.scoring.episode import run_episode

SQUEEZES = (0.0, 0.15, 0.3, 0.6, 1.0)
#: Wrist offsets along the palm normal (m): + towards the object, - away from it.
OFFSETS = (-0.01, 0.0, 0.01)


def moved(grasps, offset_m: float):
    """The grasps with the wrist moved ``offset_m`` along the palm normal."""
    if offset_m == 0.0:
        return list(grasps)
    return [
        g.replace(
            id=f"{g.id}@{offset_m:+.2f}", transl=g.transl + offset_m * palm_normal(g.keypoints())
        )
        for g in grasps
    ]


def lifts(hand: str, grasps, squeeze: float) -> np.ndarray:
    env = make_env(hand, grasps)
    controller = ScriptedGrasp(env, squeeze=squeeze)
    held = [run_episode(env, controller, i, 0).success for i in range(len(grasps))]
    env.close()
    return np.array(held)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hand", choices=("mano", "shadow"), default="mano")
    parser.add_argument("--sets", default="heldout,train", help="bundled set names")
    args = parser.parse_args()
    print(f"hand {args.hand}; variants: squeeze {SQUEEZES} x wrist offset {OFFSETS} m")
    print(f"{'set':<9} {'n':>4} {'default':>8} {'best variant':>24} {'oracle':>7} {'s':>6}")
    for name in args.sets.split(","):
        grasps = load_grasps(asset_path("grasps", f"{name}.npz"))
        t = time.perf_counter()
        results = {
            (squeeze, offset): lifts(args.hand, moved(grasps, offset), squeeze)
            for squeeze, offset in itertools.product(SQUEEZES, OFFSETS)
        }
        default = results[(0.3, 0.0)].mean()
        best = max(results, key=lambda k: results[k].mean())
        oracle = np.any(np.stack(list(results.values())), axis=0).mean()
        label = f"squeeze {best[0]}, {100 * best[1]:+.0f} cm: {100 * results[best].mean():.1f} %"
        print(
            f"{name:<9} {len(grasps):>4} {100 * default:>7.1f}% {label:>24} {100 * oracle:>6.1f}% "
            f"{time.perf_counter() - t:>6.0f}"
        )


if __name__ == "__main__":
    main()
