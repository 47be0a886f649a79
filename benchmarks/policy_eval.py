"""Trained PPO lift policies against the scripted controller, per hand, side by side.

For each hand: the lift success of the policy and of ``ScriptedGrasp`` on the held-out
grasps (objects not seen in training) and on the training grasps, one deterministic
episode per grasp, with Wilson 95 % intervals; the issue's targets (held-out success
>= 85 % and >= 10 points above the scripted controller, within 5 M training steps); the
training's steps, wall time and steps/s (from ``policy.json``); the evaluation's wall
time; and a learning-curve PNG (held-out success and mean return against training steps,
from the run's ``evaluations.npz``, the scripted held-out success as a line).

    .venv/bin/python benchmarks/policy_eval.py                      # shipped policies
    .venv/bin/python benchmarks/policy_eval.py --mano RUN_DIR --shadow RUN_DIR \\
        --heldout FILE [--train FILE] [--png curve.png]

Defaults: policies ``mano`` and ``shadow`` (shipped), held-out ``assets/grasps/heldout.npz``,
training grasps from the policy's ``policy.json`` (else ``assets/grasps/train.npz``).
Timings on a shared machine are disturbed by other load: rerun on a quiet one.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from semgrasp_env.policies import layout

from semgrasp_env import policies
from semgrasp_env.errors import SemGraspError
from semgrasp_env.paths import assets_dir

TARGET_SUCCESS = 0.85
TARGET_MARGIN = 0.10
TARGET_STEPS = 5_000_000


def evaluations_file(policy: policies.LoadedPolicy) -> Path | None:
    """The EvalCallback log of the run the policy comes from, if any."""
    folder = policy.model_path.parent
    for candidate in (
        folder / layout.EVALUATIONS,
        folder / layout.EVAL_DIR / layout.EVALUATIONS,
        folder.parent / layout.EVAL_DIR / layout.EVALUATIONS,
    ):
        if candidate.is_file():
            return candidate
    return None


def training_grasps(policy: policies.LoadedPolicy, given: Path | None) -> Path | None:
    if given is not None:
        return given
    recorded = (policy.metadata.get("grasps") or {}).get("path")
    if recorded and Path(recorded).is_file():
        return Path(recorded)
    default = assets_dir() / "grasps" / "train.npz"
    return default if default.is_file() else None


def plot_curves(curves: dict, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for hand, (steps, success, reward, scripted) in curves.items():
        (line,) = axes[0].plot(steps / 1e6, 100 * success, marker="o", ms=3, label=f"{hand} PPO")
        if scripted is not None:
            axes[0].axhline(
                100 * scripted, color=line.get_color(), ls="--", label=f"{hand} scripted"
            )
        axes[1].plot(steps / 1e6, reward, marker="o", ms=3, label=hand)
    axes[0].axhline(100 * TARGET_SUCCESS, color="grey", ls=":", label="target 85 %")
    axes[0].set(xlabel="training steps (M)", ylabel="held-out success (%)", ylim=(-2, 102))
    axes[1].set(xlabel="training steps (M)", ylabel="mean evaluation return")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("PPO lift policies: evaluation on held-out grasps during training")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mano", default="mano", help="MANO policy: 'mano' or a path")
    parser.add_argument("--shadow", default="shadow", help="Shadow policy: 'shadow' or a path")
    parser.add_argument("--hands", default="mano,shadow", help="comma-separated hands")
    parser.add_argument("--heldout", type=Path, default=assets_dir() / "grasps" / "heldout.npz")
    parser.add_argument("--train", type=Path, default=None, help="training grasps")
    parser.add_argument("--heldout-fits", type=Path, default=None, help="Shadow fits")
    parser.add_argument("--png", type=Path, default=Path("policy_learning_curve.png"))
    args = parser.parse_args()
    if not args.heldout.is_file():
        print(f"held-out grasps {args.heldout} missing; pass --heldout FILE", file=sys.stderr)
        return 2

    rows, curves, notes = [], {}, []
    for hand in args.hands.split(","):
        source = getattr(args, hand)
        try:
            policy = policies.load(source)
        except SemGraspError as exc:
            notes.append(f"{hand}: {exc}")
            continue
        meta = policy.metadata
        t0 = time.perf_counter()
        held = policies.compare(policy, args.heldout, label="held-out", fits=args.heldout_fits)
        sets = [held]
        train_file = training_grasps(policy, args.train)
        if train_file is not None:
            fits = meta.get("fits")
            sets.append(policies.compare(policy, train_file, label="training", fits=fits))
        seconds = time.perf_counter() - t0
        rows.extend(sets)
        steps = int(meta.get("timesteps") or policy.model.num_timesteps)
        met = (
            held.policy.success_rate >= TARGET_SUCCESS
            and held.margin >= TARGET_MARGIN
            and steps <= TARGET_STEPS
        )
        notes.append(
            f"{hand}: policy {policy.name}; trained {steps:,} steps in "
            f"{meta.get('wall_time_s', float('nan')):.0f} s "
            f"({meta.get('steps_per_s') or float('nan'):.0f} steps/s); evaluation "
            f"{seconds:.1f} s; target (held-out >= 85 %, +10 points, <= 5 M steps) "
            f"{'MET' if met else 'NOT met'}"
        )
        failures = {}
        for o in held.policy.outcomes:
            if o.failure:
                failures[o.failure] = failures.get(o.failure, 0) + 1
        if failures:
            notes.append(f"{hand}: held-out failures of the policy {json.dumps(failures)}")
        log = evaluations_file(policy)
        if log is not None:
            with np.load(log) as ev:
                success = ev["successes"].mean(axis=1) if "successes" in ev else None
                if success is not None:
                    curves[hand] = (
                        ev["timesteps"].astype(float),
                        success,
                        ev["results"].mean(axis=1),
                        held.scripted.success_rate,
                    )
    if rows:
        print(policies.format_comparison(rows))
    for note in notes:
        print(note)
    if curves:
        plot_curves(curves, args.png)
        print(f"learning curve: {args.png}")
    return 0 if rows else 1


if __name__ == "__main__":
    sys.exit(main())
