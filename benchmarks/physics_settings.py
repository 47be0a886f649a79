"""MuJoCo settings of the lift scenes, one at a time against the default.

Runs the scripted controller (``ScriptedGrasp``, squeeze 0 as in the ``-v1`` envs) over a
grasp set under several MuJoCo settings and hand contact parameters and prints, per
setting: lift success, median and 90th-percentile slide of the held objects, the share of
"unstable" episodes and speed (simulated seconds per second on one core, episodes only).
Also checks the sanity case on the same grasps: with the wrist moved 5 cm off the
reference (away from the object along the palm normal), lifts must fail. The hand's
servos and the close are ``benchmarks/dexycb.py --levers``'s.

    .venv/bin/python benchmarks/physics_settings.py [--grasps FILE] [--limit N] [--hand mano]
    .venv/bin/python benchmarks/physics_settings.py --grasps dexycb.npz --mass 0.3
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from semgrasp_env import load_grasps
from semgrasp_env.controllers import ScriptedGrasp
from semgrasp_env.envs.mano_lift import MANOLiftEnv
from semgrasp_env.envs.physics import PhysicsConfig
from semgrasp_env.envs.shadow_lift import ShadowLiftEnv
from semgrasp_env.mano.kinematics import palm_normal
from semgrasp_env.mano.model import ManoHandConfig
from semgrasp_env.paths import asset_path

PYRAMIDAL = {"cone": "pyramidal", "impratio": 1.0}
SETTINGS = {
    "default (elliptic, imp 30)": {},
    "pyramidal, impratio 1": {"physics": PYRAMIDAL},
    "pyramidal, noslip 5": {"physics": {**PYRAMIDAL, "noslip_iterations": 5}},
    "elliptic, impratio 1": {"physics": {"impratio": 1.0}},
    "elliptic, impratio 10": {"physics": {"impratio": 10.0}},
    "impratio 10, noslip 5": {"physics": {"impratio": 10.0, "noslip_iterations": 5}},
    "elliptic, impratio 100": {"physics": {"impratio": 100.0}},
    "20 iterations": {"physics": {"iterations": 20, "ls_iterations": 10}},
    "dense Jacobian": {"physics": {"jacobian": "dense"}},
    "dt 4 ms, frame_skip 5": {"physics": {"timestep": 0.004, "frame_skip": 5}},
    "frame_skip 20": {"physics": {"frame_skip": 20}},
    "object friction 1.2": {"env": {"friction": 1.2}},
    "condim 3": {"hand": {"condim": 3}},
    "condim 6": {"hand": {"condim": 6}},
    "Shadow servos kp 1": {"shadow": {"finger_kp": None}},
    "Shadow servos kp 5": {"shadow": {"finger_kp": 5.0}},
    "Shadow servos kp 30": {"shadow": {"finger_kp": 30.0}},
    "Shadow model contacts": {"shadow": {"condim": None, "torsional_friction": None}},
    "Shadow as modelled": {
        "shadow": {"finger_kp": None, "condim": None, "torsional_friction": None}
    },
}


def backed_off(grasps, offset_m: float = 0.05):
    """The same grasps with the wrist moved ``offset_m`` away from the object along the
    negative palm normal (the fingers then close on air)."""
    out = []
    for g in grasps:
        n = palm_normal(g.keypoints())
        out.append(g.replace(id=f"{g.id}+off", transl=g.transl - offset_m * n))
    return out


def run(hand: str, grasps, setting: dict, mass: float | None = None) -> dict:
    physics = dataclasses.replace(PhysicsConfig(), **setting.get("physics", {}))
    if hand == "mano":
        config = dataclasses.replace(ManoHandConfig(), **setting.get("hand", {}))
        env = MANOLiftEnv(grasps, physics=physics, hand_config=config, object_mass=mass,
                          **setting.get("env", {}))  # fmt: skip
    else:
        grip = setting.get("shadow", {})
        env = ShadowLiftEnv(grasps, physics=physics, object_mass=mass, **grip,
                            **setting.get("env", {}))  # fmt: skip
    controller = ScriptedGrasp(env, squeeze=setting.get("squeeze", 0.0))
    results, steps, t = [], 0, 0.0
    for i in range(len(grasps)):
        obs, _ = env.reset(seed=i, options={"grasp_index": i})
        done = False
        t0 = time.perf_counter()
        while not done:
            obs, _, terminated, truncated, info = env.step(controller(obs))
            steps += 1
            done = terminated or truncated
        t += time.perf_counter() - t0
        results.append(info)
    env.close()
    ok = np.array([r["is_success"] for r in results])
    slides = np.array([r["max_slide_m"] for r in results])
    held = slides[ok] if ok.any() else np.array([np.nan])
    return {
        "success": ok.mean(),
        "slide_median_cm": 100 * np.median(held),
        "slide_p90_cm": 100 * np.percentile(held, 90),
        "unstable": np.mean([r["failure"] == "unstable" for r in results]),
        "sim_per_s": steps * env.dt / t,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grasps", default=None, help="grasp file (default: bundled set)")
    parser.add_argument("--limit", type=int, default=None, help="use the first N grasps")
    parser.add_argument("--hand", choices=["mano", "shadow"], default="mano")
    parser.add_argument("--only", nargs="*", help="setting names to run")
    parser.add_argument("--mass", type=float, default=None, help="object mass, kg")
    args = parser.parse_args()
    path = args.grasps or asset_path("grasps", "default.npz")
    grasps = load_grasps(path)[: args.limit]
    print(f"{len(grasps)} grasps from {path}, hand {args.hand}")
    print(
        f"{'setting':<24} {'success':>8} {'slide med cm':>13} {'p90 cm':>7} "
        f"{'unstable':>9} {'sim s / s':>10}"
    )
    for name, setting in SETTINGS.items():
        if args.only and name not in args.only:
            continue
        if ("hand" in setting and args.hand == "shadow") or (
            "shadow" in setting and args.hand == "mano"
        ):
            continue  # a hand parameter of the other hand
        r = run(args.hand, grasps, setting, args.mass)
        print(
            f"{name:<24} {100 * r['success']:7.1f}% {r['slide_median_cm']:13.2f} "
            f"{r['slide_p90_cm']:7.2f} {100 * r['unstable']:8.1f}% {r['sim_per_s']:10.1f}"
        )
    r = run(args.hand, backed_off(grasps), {}, args.mass)
    print(f"{'default, wrist 5 cm off':<28} {100 * r['success']:7.1f}%   (must fail)")


if __name__ == "__main__":
    main()
