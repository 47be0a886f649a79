"""Quality and speed of the MANO -> Shadow retargeter, side by side with plain mink IK.

Prints, for the retargeter (``retarget.to_shadow`` defaults) and for the baseline:

1. Round trip: random Shadow poses inside the joint ranges with the distal coupling kept
   (``retarget.samples.random_shadow_poses``) -> their keypoints -> retarget from the
   neutral start: median / p95 / max keypoint error over all 21 keypoints.
   Targets: median <= 2 mm, p95 <= 5 mm.
2. Natural MANO grasps (``retarget.samples.natural_mano_grasps``: six built prototypes
   and random blends of them, every MANO hinge inside ``mano.constants.JOINT_RANGES``):
   median / p95 fingertip residual, the largest joint-limit violation (target: none
   beyond 1e-3 rad), the coupling (target: every coupling tendon inside its range; we
   count fits within 1e-6 m of it), joints left within 0.01 rad of a limit (where the
   model's own joint-limit margin already acts), unreachable fits.
3. Time per grasp: wall clock and CPU time of this process (the CPU time is what the
   machine's load from other processes disturbs least). Target: <= 2 ms per grasp.

Baseline ("plain mink IK"): the same targets, wrist initialisation, start posture,
palm-orientation FrameTask, posture task and iteration budget, but the keypoints as 21
stock position-only ``mink.FrameTask`` s (orientation cost 0, target rotation identity,
as one would write it), mink's default limits (``ConfigurationLimit``) and no joint-limit
loss, no coupling task, no coupling limit. A third row switches off only the limit loss
and the coupling in the retargeter itself, to separate their effect from the task
implementation.

    .venv/bin/python benchmarks/retargeting.py            # N = 500 per set
    .venv/bin/python benchmarks/retargeting.py --n 100    # quicker
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import mink
import numpy as np
from semgrasp_env.retarget import RetargetConfig, Retargeter
from semgrasp_env.retarget.keypoint_map import keypoint_weights
from semgrasp_env.retarget.samples import (
    natural_mano_grasps,
    random_shadow_poses,
    shadow_keypoints,
)

from semgrasp_env import retarget


class PlainMinkIK(Retargeter):
    """The baseline: stock mink FrameTasks, default limits, no limit loss, no coupling."""

    def __init__(self, config: RetargetConfig) -> None:
        super().__init__(
            dataclasses.replace(config, limit_weight=0.0, coupling_weight=0.0, hard_coupling=False)
        )
        self.frames = [
            mink.FrameTask(site, "site", position_cost=w, orientation_cost=0.0)
            for site, w in zip(config.keypoint_sites, keypoint_weights(config), strict=True)
        ]
        self.tasks = [*self.frames, self.palm_task, self.posture_task]
        self.limits = [mink.ConfigurationLimit(self.model)]

    def set_targets(self, targets: np.ndarray) -> None:
        super().set_targets(targets)  # the keypoint task only measures the residuals here
        for frame, t in zip(self.frames, targets, strict=True):
            frame.set_target(mink.SE3.from_translation(t))


def run(solver: Retargeter, keypoints: np.ndarray):
    solver.fit(keypoints[0])  # warm-up (first-call allocations)
    wall, cpu = time.perf_counter(), time.process_time()
    fits = [solver.fit(k) for k in keypoints]
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return fits, 1000 * wall / len(keypoints), 1000 * cpu / len(keypoints)


def near_limit_share(solver: Retargeter, fits) -> float:
    m = solver.model
    lim = m.jnt_limited.astype(bool)
    q = np.array([f.qpos for f in fits])[:, m.jnt_qposadr[lim]]
    lo, hi = m.jnt_range[lim].T
    return float(np.mean(np.minimum(q - lo, hi - q) < 0.01))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=500, help="grasps per set (default 500)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    config = RetargetConfig()
    solvers = {
        "retarget (defaults)": retarget.retargeter(config),
        "plain mink IK": PlainMinkIK(config),
        "retarget, no limit loss/coupling": RetargetConfig(
            limit_weight=0.0, coupling_weight=0.0, hard_coupling=False
        ).build(),
    }
    model = solvers["retarget (defaults)"].model
    q = random_shadow_poses(model, args.n, seed=args.seed)
    round_trip = shadow_keypoints(model, q, config)
    natural, _, _ = natural_mano_grasps(args.n, seed=args.seed + 1)

    load = os.getloadavg()
    print(f"retarget benchmark: {args.n} grasps per set, seed {args.seed}")
    print(
        f"config: max_iterations={config.max_iterations}, step_tol={config.step_tol_rad} rad, "
        f"solver={config.solver}; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} "
        f"on {os.cpu_count()} CPUs"
    )
    print()
    print("1. round trip (random Shadow poses -> keypoints -> retarget), all 21 keypoints, mm")
    cols = f"{'median':>7} {'p95':>7} {'max':>7} {'iters':>6} {'wall ms':>8} {'cpu ms':>7}"
    print(f"   {'':34} {cols}")
    for name, solver in solvers.items():
        fits, wall, cpu = run(solver, round_trip)
        res = 1000 * np.concatenate([f.residuals for f in fits])
        iters = np.mean([f.iterations for f in fits])
        print(
            f"   {name:34} {np.median(res):7.3f} {np.percentile(res, 95):7.3f} {res.max():7.2f} "
            f"{iters:6.2f} {wall:8.3f} {cpu:7.3f}"
        )
    print("   targets: median <= 2 mm, p95 <= 5 mm, <= 2 ms per grasp")
    print()
    print("2. natural MANO grasps (built prototypes and blends, inside JOINT_RANGES)")
    head = (
        f"   {'':34} {'tip med':>7} {'tip p95':>7} {'all med':>7} {'lim max':>9} "
        f"{'lim>1e-3':>8} {'coupled':>8} {'coup max':>9} {'near lim':>8} {'unreach':>7} "
        f"{'wall ms':>8} {'cpu ms':>7}"
    )
    print(head)
    print(
        f"   {'':34} {'mm':>7} {'mm':>7} {'mm':>7} {'rad':>9} {'fits':>8} {'fits':>8} "
        f"{'m':>9} {'joints':>8} {'fits':>7}"
    )
    for name, solver in solvers.items():
        fits, wall, cpu = run(solver, natural)
        tips = 1000 * np.array([f.tip_residuals for f in fits])
        res = 1000 * np.array([f.residuals for f in fits])
        lim = np.array([f.max_limit_violation for f in fits])
        coup = np.array([f.coupling_violation for f in fits])
        print(
            f"   {name:34} {np.median(tips):7.2f} {np.percentile(tips, 95):7.2f} "
            f"{np.median(res):7.2f} {lim.max():9.1e} {np.sum(lim > 1e-3):8d} "
            f"{100 * np.mean(coup <= 1e-6):7.1f}% {coup.max():9.1e} "
            f"{100 * near_limit_share(solver, fits):7.1f}% {sum(f.unreachable for f in fits):7d} "
            f"{wall:8.3f} {cpu:7.3f}"
        )
    print(
        "   targets: no joint beyond its range by > 1e-3 rad, coupling kept (coupled = fits "
        "whose coupling tendons are all within 1e-6 m of their range), <= 2 ms per grasp"
    )
    print(
        f"   near lim = finger joints within 0.01 rad of a range end; unreach = a fingertip "
        f"off by > {1000 * config.unreachable_tip_m:.0f} mm"
    )


if __name__ == "__main__":
    main()
