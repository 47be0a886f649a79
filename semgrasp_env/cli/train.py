"""``semgrasp-env train``: train a PPO lift policy (stable-baselines3) for one hand."""

from __future__ import annotations

import argparse
from pathlib import Path

from semgrasp_env.cli._common import GRASPS_HELP, add_no_progress, handler

__all__ = ["register", "run"]


def _override(text: str):
    import yaml

    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"{text!r}: write KEY=VALUE, e.g. n_steps=512")
    for number in (int, float):  # YAML reads 1e-4 (no dot) as a string
        try:
            return key, number(value)
        except ValueError:
            pass
    return key, yaml.safe_load(value)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "train",
        help="train a PPO lift policy for the MANO or Shadow hand",
        description=(
            "Train a PPO lift policy (stable-baselines3) in SemGrasp/MANOLift-v1 or "
            "SemGrasp/ShadowLift-v2 over a grasp file. DIR gets model.zip, "
            "vecnormalize.pkl, policy.json, checkpoints/, best/ (best held-out success), "
            "eval/evaluations.npz, tb/ (TensorBoard: tensorboard --logdir DIR/tb) and "
            "monitor/. Load the result with semgrasp_env.policies.load(DIR) or score --policy DIR."
        ),
        epilog=(
            "Hyperparameters come from an rl-zoo3-format YAML keyed by env id (default: "
            "semgrasp_env/policies/configs/ppo.yml); --hyperparams KEY=VALUE overrides "
            "single values. Grasp files are checked before training starts; a file with "
            "invalid entries is refused whole (exit 2), naming them."
        ),
    )
    parser.add_argument(
        "--hand",
        required=True,
        choices=("mano", "shadow"),
        help="hand to train: mano (SemGrasp/MANOLift-v1) or shadow (SemGrasp/ShadowLift-v2)",
    )
    parser.add_argument(
        "--grasps", required=True, metavar="GRASPS", help=f"training grasps: {GRASPS_HELP}"
    )
    parser.add_argument(
        "--timesteps",
        type=float,
        default=None,
        help="total environment steps, e.g. 5e6 (default: the config's n_timesteps); "
        "with --resume, the total to reach",
    )
    parser.add_argument(
        "--out", required=True, type=Path, metavar="DIR", help="run folder (created)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of PPO and envs (default 0)")
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="CHECKPOINT",
        help="continue from a checkpoint zip (its vecnormalize pkl beside it) or the latest "
        "checkpoint of a run folder",
    )
    parser.add_argument(
        "--eval-grasps",
        default=None,
        metavar="GRASPS",
        help="held-out grasps for eval/success_rate, a file or a bundled set such as "
        "heldout (default: the training grasps)",
    )
    parser.add_argument("--fits", type=Path, default=None, help="Shadow: fits of --grasps")
    parser.add_argument(
        "--eval-fits", type=Path, default=None, help="Shadow: fits of --eval-grasps"
    )
    parser.add_argument("--config", type=Path, default=None, help="hyperparameter YAML")
    parser.add_argument(
        "--hyperparams",
        type=_override,
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="override hyperparameters, e.g. n_steps=512 learning_rate=lin_3e-4",
    )
    parser.add_argument(
        "--vec-env", choices=("dummy", "subproc"), default="dummy", help="(default dummy)"
    )
    parser.add_argument(
        "--eval-freq",
        type=float,
        default=50_000,
        help="env steps between evaluations (default 50000; 0: none)",
    )
    parser.add_argument(
        "--checkpoint-freq",
        type=float,
        default=100_000,
        help="env steps between checkpoints (default 100000; 0: none)",
    )
    parser.add_argument(
        "--randomize",
        choices=("none", "dgrasp"),
        default="none",
        help="per-episode randomisation of the training envs (evaluations stay plain): "
        "none (default), or dgrasp: D-Grasp's reset noise (wrist +-2 cm, joints +-0.05 rad) "
        "with friction, mass and servo-gain ranges and a little noise "
        "(DomainRandomization.dgrasp())",
    )
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    add_no_progress(parser)
    parser.add_argument("--verbose", action="store_true", help="print SB3's training table")
    parser.set_defaults(run=handler(run, parser))


def command(args: argparse.Namespace) -> str:
    """The command line that reproduces ``args`` (recorded in the run's policy.json)."""
    import shlex

    words = ["semgrasp-env", "train", "--hand", args.hand, "--grasps", str(args.grasps)]
    if args.timesteps is not None:
        words += ["--timesteps", f"{int(args.timesteps)}"]
    words += ["--out", str(args.out), "--seed", str(args.seed)]
    for flag in ("resume", "eval_grasps", "fits", "eval_fits", "config"):
        value = getattr(args, flag)
        if value is not None:
            words += [f"--{flag.replace('_', '-')}", str(value)]
    if args.hyperparams:
        words += ["--hyperparams", *(f"{k}={v}" for k, v in args.hyperparams)]
    if args.vec_env != "dummy":
        words += ["--vec-env", args.vec_env]
    words += ["--eval-freq", f"{int(args.eval_freq)}"]
    words += ["--checkpoint-freq", f"{int(args.checkpoint_freq)}"]
    if args.randomize != "none":
        words += ["--randomize", args.randomize]
    if args.threads != 1:
        words += ["--threads", str(args.threads)]
    return " ".join(shlex.quote(w) for w in words)


def _checked_grasps(name_or_path: str) -> Path:
    """The grasp file ``name_or_path`` names, after checking that every entry loads."""
    from semgrasp_env.errors import GraspFileError
    from semgrasp_env.grasp_io import load_grasps
    from semgrasp_env.paths import grasp_file

    path = grasp_file(name_or_path)
    if not load_grasps(path):
        raise GraspFileError(f"{name_or_path}: the file holds no grasps")
    return path


def _randomization(name: str):
    from semgrasp_env.envs.randomization import DomainRandomization

    return DomainRandomization.dgrasp() if name == "dgrasp" else None


def run(args: argparse.Namespace) -> int:
    from semgrasp_env import policies

    timesteps = None if args.timesteps is None else int(args.timesteps)
    grasps = _checked_grasps(args.grasps)
    eval_grasps = None if args.eval_grasps is None else _checked_grasps(args.eval_grasps)
    print(
        f"training {args.hand} on {args.grasps}, evaluating on "
        f"{args.eval_grasps or args.grasps} -> {args.out}"
    )
    result = policies.train(
        args.hand,
        grasps,
        args.out,
        timesteps=timesteps,
        seed=args.seed,
        resume=args.resume,
        eval_grasps=eval_grasps,
        fits=args.fits,
        eval_fits=args.eval_fits,
        config=args.config,
        overrides=dict(args.hyperparams),
        vec_env=args.vec_env,
        eval_freq=int(args.eval_freq),
        checkpoint_freq=int(args.checkpoint_freq),
        torch_threads=args.threads,
        progress_bar=not args.no_progress,
        verbose=int(args.verbose),
        command=command(args),
        randomization=_randomization(args.randomize),
    )
    best = "n/a" if result.best_success_rate is None else f"{100 * result.best_success_rate:.1f} %"
    print(
        f"{result.timesteps} steps, {result.wall_time_s:.0f} s this run "
        f"({result.steps_per_s:.0f} steps/s); best held-out success {best}\n"
        f"model: {result.model_path}"
    )
    return 0
