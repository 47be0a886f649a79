"""Grasp synthesis: speed and quality, and the scripted lift on the bundled grasp sets.

    .venv/bin/python benchmarks/synthesis.py                      # both parts
    .venv/bin/python benchmarks/synthesis.py --part synth --objects can mug --n 4
    .venv/bin/python benchmarks/synthesis.py --part bundled

Part "synth": synthesises ``--n`` grasps per object (full pipeline, default settings) and
prints seconds per grasp, the share of candidates kept, penetration depth and contacts per
grasp (fingers closer than 3 mm, palm contact).

Part "bundled": for ``assets/grasps/default.npz`` and ``heldout.npz``, prints per object the
contact figures of the grasps and the scripted lift success (MANOLiftEnv +
ScriptedGrasp) under the environment's default physics (elliptic cones, impratio 30, as the
synthesiser's lift check) and under pyramidal cones with impratio 1, and for degraded
copies (3 cm offset in a random direction;
3 cm backwards along the palm normal; fingers opened half way) that should fail.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np


def part_synth(objects, n: int, seed: int) -> None:
    from semgrasp_env.synthesis import synthesize

    print(f"## synthesis ({n} grasps per object, seed {seed}, default SynthesisConfig)")
    head = f"{'object':<9} {'s/grasp':>8} {'kept':>9} {'pen mean':>9} {'pen max':>8}"
    print(head + f" {'fingers':>8} {'palm':>5}")
    totals = defaultdict(list)
    for name in objects:
        start = time.perf_counter()
        result = synthesize(name, n, seed=seed)
        seconds = (time.perf_counter() - start) / n
        pen = np.array([r.penetration_m for r in result.reports]) * 1000
        fingers = np.array([len(r.fingers_in_contact) for r in result.reports])
        palm = np.mean([r.palm_contact for r in result.reports])
        kept = f"{result.accepted}/{result.candidates}"
        print(
            f"{name:<9} {seconds:8.1f} {kept:>9} {pen.mean():7.2f}mm {pen.max():6.2f}mm "
            f"{fingers.mean():8.2f} {palm:5.2f}"
        )
        totals["seconds"].append(seconds)
        totals["pen"].extend(pen)
        totals["fingers"].extend(fingers)
    print(
        f"{'all':<9} {np.mean(totals['seconds']):8.1f} {'':>9} {np.mean(totals['pen']):7.2f}mm "
        f"{np.max(totals['pen']):6.2f}mm {np.mean(totals['fingers']):8.2f}"
    )


def _lift(grasps, physics) -> list[bool]:
    from semgrasp_env.synthesis.lift_check import LiftCheck

    by_object = defaultdict(list)
    for g in grasps:
        by_object[g.object].append(g)
    ok = {}
    for items in by_object.values():
        for g, outcome in zip(items, LiftCheck(physics=physics)(items), strict=True):
            ok[g.id] = outcome.success
    return [ok[g.id] for g in grasps]


def part_bundled() -> None:
    from semgrasp_env.envs.physics import PhysicsConfig
    from semgrasp_env.grasp_io import load_grasps
    from semgrasp_env.paths import asset_path
    from semgrasp_env.synthesis import annotate, load_target, perturb

    settings = {
        "env default physics": PhysicsConfig(),
        "pyramidal/impratio 1": PhysicsConfig(cone="pyramidal", impratio=1.0),
    }
    for set_name in ("default", "heldout"):
        grasps = load_grasps(asset_path("grasps", f"{set_name}.npz"))
        print(f"\n## {set_name}.npz: {len(grasps)} grasps")
        targets = {}
        notes = []
        for g in grasps:
            if g.object not in targets:
                targets[g.object] = load_target(g.object)
            notes.append(annotate(g, targets[g.object]))
        offset = perturb(grasps, translation_m=0.03, seed=0)
        backed = perturb(grasps, translation_m=0.03, direction="back")
        opened = perturb(grasps, finger_open=0.5, seed=0)
        lifts = {}
        for label, physics in settings.items():
            start = time.perf_counter()
            lifts[label] = _lift(grasps, physics)
            lifts[f"{label} +3cm"] = _lift(offset, physics)
            lifts[f"{label} back3cm"] = _lift(backed, physics)
            lifts[f"{label} open50"] = _lift(opened, physics)
            print(f"(lifts under {label}: {time.perf_counter() - start:.0f} s)")
        cols = list(lifts)
        print(
            f"{'object':<9} {'n':>3} {'pen mm':>7} {'fingers':>7} {'palm':>5}  " + "  ".join(cols)
        )
        objects = sorted({g.object for g in grasps})
        for name in [*objects, "all"]:
            idx = [i for i, g in enumerate(grasps) if name in ("all", g.object)]
            pen = np.mean([notes[i].penetration_m for i in idx]) * 1000
            fingers = np.mean([len(notes[i].fingers) for i in idx])
            palm = np.mean([notes[i].palm for i in idx])
            rates = "  ".join(
                f"{100 * np.mean([lifts[c][i] for i in idx]):{len(c)}.0f}" for c in cols
            )
            print(f"{name:<9} {len(idx):3d} {pen:7.2f} {fingers:7.2f} {palm:5.2f}  {rates}")
        print("(lift columns: success rate in %)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("synth", "bundled", "all"), default="all")
    parser.add_argument("--objects", nargs="*", default=["can", "mug", "knife", "ball"])
    parser.add_argument("--n", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    if args.part in ("synth", "all"):
        part_synth(args.objects, args.n, args.seed)
    if args.part in ("bundled", "all"):
        part_bundled()


if __name__ == "__main__":
    main()
