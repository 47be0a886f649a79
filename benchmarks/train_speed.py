"""PPO training speed (env steps/s, updates included) by vec env kind, env count, threads.

Trains short runs of ``policies.train`` with the shipped hyperparameters (rollouts of
2048 steps in all, minibatches of 256, 10 epochs) and prints steps/s per setting, so the
defaults (DummyVecEnv, torch.set_num_threads(1)) rest on a measurement of this machine.
Timings on a shared machine are disturbed by other load: rerun on a quiet one.

    .venv/bin/python benchmarks/train_speed.py [--hand mano] [--grasps FILE] [--timesteps 6144]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

from semgrasp_env import policies

REPO = Path(__file__).resolve().parents[1]
SETTINGS = (  # (vec_env, n_envs, torch threads)
    ("dummy", 1, 1),
    ("dummy", 2, 1),
    ("subproc", 2, 1),
    ("dummy", 2, 2),
    ("dummy", 4, 1),
    ("subproc", 4, 1),
    ("dummy", 8, 1),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hand", default="mano", choices=("mano", "shadow"))
    parser.add_argument("--grasps", type=Path, default=REPO / "tests/data/can_power.json")
    parser.add_argument("--timesteps", type=int, default=6144)
    args = parser.parse_args()
    print(f"{args.hand}, {args.timesteps} steps per setting, {os.cpu_count()} CPUs")
    print(f"{'vec env':<9}{'envs':>5}{'threads':>8}{'steps/s':>10}")
    for vec_env, n_envs, threads in SETTINGS:
        with tempfile.TemporaryDirectory() as tmp:
            result = policies.train(
                args.hand,
                args.grasps,
                Path(tmp) / "run",
                timesteps=args.timesteps,
                overrides={"n_envs": n_envs, "n_steps": 2048 // n_envs},
                vec_env=vec_env,
                eval_freq=0,
                checkpoint_freq=0,
                torch_threads=threads,
                progress_bar=False,
            )
        print(f"{vec_env:<9}{n_envs:>5}{threads:>8}{result.steps_per_s:>10.0f}")


if __name__ == "__main__":
    main()
