"""Scoring throughput: grasps per second of ``score_grasps``, against the physics limit.

Prints, per configuration (workers, physical metrics on/off):

- grasps/s end to end (``score_grasps`` from call to return: worker start, episodes,
  metrics, summary and plots; no pictures), and the mean environment steps an episode
  took (failed lifts end early, so this is below the protocol's full length);
- the physics limit: the raw ``mujoco.mj_step`` rate on the same compiled lift scene
  (a mid-grasp state, contacts active) divided by the physics steps of one full episode
  (protocol steps x frame_skip), times the workers; and the ratio of the two.

Target (issue 8): >= 10 grasps/s on 2 cores with the scripted policy.

Grasps: the bundled default set (``assets/grasps/default.npz``) or ``--grasps FILE``.
Failed lifts end early, so the rate depends on the set: the figure is quoted with the mean
episode length it prints.

    .venv/bin/python benchmarks/score_speed.py                  # 2 workers, metrics on/off
    .venv/bin/python benchmarks/score_speed.py --n 120 --workers 1 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _grasps(path: str | None, n: int):
    import dataclasses

    from semgrasp_env.grasp_io import load_grasps

    if path is None and (REPO / "assets" / "grasps" / "default.npz").exists():
        path = str(REPO / "assets" / "grasps" / "default.npz")
    if path is not None:
        base, source = load_grasps(path), path
    else:
        sys.path.insert(0, str(REPO / "tests"))
        from scoring_grasps import can_grasps

        base, source = can_grasps(12), "tests/scoring_grasps.py can grasps (bundled set missing)"
    grasps = [
        dataclasses.replace(base[i % len(base)], id=f"{base[i % len(base)].id}#{i}")
        for i in range(n)
    ]
    return grasps, source


def physics_limit(grasps, hand: str = "mano") -> tuple[float, int, int]:
    """(raw mj_step rate per second, physics steps and env steps of a full episode) on the
    first grasp's scene, from a state the scripted controller reaches half-way through its
    close (hand on the object, contacts active)."""
    from semgrasp_env.controllers import ScriptedGrasp
    from semgrasp_env.scoring.envs import make_env

    env = make_env(hand, grasps[:1])
    base = env.unwrapped
    controller = ScriptedGrasp(env)
    obs, _ = env.reset(seed=0, options={"grasp_index": 0})
    for _ in range(round(0.75 / base.dt)):  # approach 0.5 s + half the close
        obs, *_ = env.step(controller(obs))
    m, d = base.model, base.data
    snapshot = mujoco.MjData(m)
    mujoco.mj_copyData(snapshot, m, d)
    n = 3000
    best = 0.0
    for _ in range(3):
        mujoco.mj_copyData(d, m, snapshot)
        t = time.perf_counter()
        mujoco.mj_step(m, d, nstep=n)
        best = max(best, n / (time.perf_counter() - t))
    steps = base.max_steps * base.frame_skip
    env.close()
    return best, steps, base.max_steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--grasps", default=None, help="grasp file (default: bundled set)")
    parser.add_argument("--n", type=int, default=60, help="grasps scored per run")
    parser.add_argument("--workers", type=int, nargs="+", default=[2])
    parser.add_argument("--hand", choices=("mano", "shadow"), default="mano")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]

    grasps, source = _grasps(args.grasps, args.n)
    rate, steps, steps_full = physics_limit(grasps, args.hand)
    per_core = rate / steps
    print(f"grasps: {len(grasps)} from {source}; hand {args.hand}, scripted policy")
    print(
        f"raw mj_step: {rate:,.0f} steps/s on one core; a full episode is {steps} physics "
        f"steps -> physics limit {per_core:.1f} grasps/s per core"
    )
    print()
    print(
        f"{'workers':>7} {'metrics':>7} {'grasps/s':>9} {'marginal':>9} {'limit':>7} "
        f"{'ratio':>6} {'fixed s':>7} {'held':>6}"
    )
    for workers in args.workers:
        for metrics in (True, False):
            small = grasps[: 2 * workers]
            t_small, _ = _timed(small, workers, metrics, args.hand)
            t_full, s = _timed(grasps, workers, metrics, args.hand)
            gps = len(grasps) / t_full
            marginal = (len(grasps) - len(small)) / max(t_full - t_small, 1e-9)
            fixed = max(0.0, t_full - len(grasps) / marginal)
            limit = per_core * workers
            held = 100 * (s["success_rate"] or 0)
            print(
                f"{workers:>7} {'on' if metrics else 'off':>7} {gps:>9.1f} {marginal:>9.1f} "
                f"{limit:>7.1f} {marginal / limit:>6.2f} {fixed:>7.1f} {held:>5.0f}%"
            )
    steps = _episode_steps(grasps[: min(len(grasps), 12)], args.hand)
    print()
    print(
        f"grasps/s: end to end (call to return); marginal: the rate once running, from a "
        f"run of {len(grasps)} minus one of 2 per worker; fixed: what is left (worker "
        "start, summary, plots); ratio = marginal / limit."
    )
    print(f"Episodes took {steps:.0f} of {steps_full} env steps on average (failures end early).")
    print()
    load = os.getloadavg()[0]
    cpus = os.cpu_count()
    print(f"Load average before the runs: {load_before:.2f}, after: {load:.2f} on {cpus} CPUs")


def _timed(grasps, workers: int, metrics: bool, hand: str):
    from semgrasp_env import score_grasps

    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        s = score_grasps(
            grasps, out, hand=hand, workers=workers, metrics=metrics, pictures=0, progress=False
        )
        wall = time.perf_counter() - t
        rows = [json.loads(x) for x in (Path(out) / "results.jsonl").open()]
    assert len(rows) == len(grasps)
    return wall, s


def _episode_steps(grasps, hand: str) -> float:
    """Mean environment steps per episode of the scripted controller on ``grasps``."""
    from semgrasp_env.controllers import ScriptedGrasp
    from semgrasp_env.scoring.envs import make_env
    from semgrasp_env.scoring.episode import run_episode

    env = make_env(hand, grasps)
    controller = ScriptedGrasp(env)
    steps = [run_episode(env, controller, i, 0).steps for i in range(len(grasps))]
    env.close()
    return float(np.mean(steps))


if __name__ == "__main__":
    main()
