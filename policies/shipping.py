"""Turning a training run into a shipped policy (``policies/mano``, ``policies/shadow``).

:func:`ship` copies a run's model (final or best) with its VecNormalize statistics,
``policy.json`` and learning-curve log into the policy folder, evaluates it next to the
scripted controller on the held-out and training grasps, and writes ``MODEL_CARD.md``
(data, steps, wall time, success rates, command to reproduce)::

    .venv/bin/python -m semgrasp_env.policies.shipping RUN_DIR --hand mano \
        --heldout assets/grasps/heldout.npz
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

from semgrasp_env.policies import layout
from semgrasp_env.policies.errors import ConfigError, PolicyFileError
from semgrasp_env.policies.evaluation import Comparison, compare, format_comparison
from semgrasp_env.policies.loading import SHIPPED, load, shipped_dir

from semgrasp_env.errors import SemGraspError

__all__ = ["ship"]


def ship(
    run: str | os.PathLike,
    hand: str,
    *,
    heldout: str | os.PathLike,
    train: str | os.PathLike | None = None,
    best: bool = False,
    dest: str | os.PathLike | None = None,
    heldout_fits: str | os.PathLike | None = None,
    notes: list[str] | tuple[str, ...] = (),
) -> Path:
    """Copy a run's policy into ``dest`` (default: the shipped folder of ``hand``).

    Args:
        run: Run folder of ``semgrasp-env train``.
        hand: "mano" or "shadow"; must match the run's.
        heldout: Held-out grasp file for the model card's figures.
        train: Training grasp file; default: the one recorded in ``policy.json``.
        best: Ship ``best/best_model.zip`` (best held-out success during training)
            instead of the final ``model.zip``.
        dest: Target folder (tests, or shipping elsewhere).
        heldout_fits: Shadow only: fits of the held-out grasps.
        notes: Lines added to the card's training notes (and to ``policy.json``'s
            ``notes``), e.g. figures measured elsewhere and the command that gave them.

    Returns:
        The folder written.
    """
    if hand not in SHIPPED:
        raise ConfigError(f"hand must be one of {SHIPPED}, got {hand!r}")
    run = Path(run)
    source = run / layout.BEST_DIR if best else run
    model = source / (layout.BEST_MODEL if best else layout.MODEL)
    if not model.is_file():
        raise PolicyFileError(f"{model} does not exist: is {run} a finished training run?")
    policy = load(model)
    if policy.hand != hand:
        raise ConfigError(f"{run} holds a {policy.hand} policy, not {hand}")
    meta = dict(policy.metadata)
    meta["notes"] = [*meta.get("notes", []), *notes]
    train = train if train is not None else (meta.get("grasps") or {}).get("path")
    comparisons = [compare(policy, heldout, label="held-out", fits=heldout_fits)]
    if train is not None and Path(train).is_file():
        comparisons.append(compare(policy, train, label="training", fits=meta.get("fits")))

    dest = Path(dest) if dest is not None else shipped_dir(hand)
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model, dest / layout.MODEL)
    if policy.vecnormalize_path is not None:
        shutil.copyfile(policy.vecnormalize_path, dest / layout.VECNORMALIZE)
    evaluations = run / layout.EVAL_DIR / layout.EVALUATIONS
    if evaluations.is_file():
        shutil.copyfile(evaluations, dest / layout.EVALUATIONS)
    if best:
        record = json.loads((run / layout.BEST_DIR / layout.BEST_RECORD).read_text())
        meta["shipped_model"] = {"file": "best", **record}
    else:
        meta["shipped_model"] = {"file": "final", "timesteps": meta.get("timesteps")}
    meta["evaluation"] = {
        c.label: {
            "n": c.policy.n,
            "policy_success_rate": c.policy.success_rate,
            "scripted_success_rate": c.scripted.success_rate,
        }
        for c in comparisons
    }
    (dest / layout.METADATA).write_text(json.dumps(meta, indent=1))
    (dest / "MODEL_CARD.md").write_text(_card(hand, meta, comparisons, heldout))
    return dest


def _card(hand: str, meta: dict, comparisons: list[Comparison], heldout) -> str:
    grasps, evals = meta.get("grasps") or {}, meta.get("eval_grasps") or {}
    shipped = meta["shipped_model"]
    steps = shipped.get("timesteps") or meta.get("timesteps")
    wall = meta.get("wall_time_s")
    lines = [
        f"# {hand} lift policy ({meta.get('env_id')})",
        "",
        "PPO (stable-baselines3) residual policy on the scripted lift targets; observations",
        "normalised with the `vecnormalize.pkl` beside the model (`policies.load` applies it).",
        "",
        "## Data",
        f"- training grasps: `{grasps.get('path')}` ({grasps.get('n')} grasps, objects "
        f"{', '.join(grasps.get('objects', []))}; sha256 `{grasps.get('sha256')}`)",
        f"- evaluation grasps during training: `{evals.get('path')}` ({evals.get('n')} grasps)",
        f"- held-out grasps of the figures below: `{heldout}`",
        "",
        "## Training",
        f"- model shipped: {shipped['file']} model at {steps:,} environment steps"
        if steps
        else f"- model shipped: {shipped['file']}",
        f"- total training: {meta.get('timesteps'):,} steps, wall time "
        f"{wall:.0f} s ({meta.get('steps_per_s')} steps/s on the training machine)"
        if wall is not None and meta.get("timesteps")
        else "- total training: see policy.json",
        f"- seed {meta.get('seed')}, {meta.get('n_envs')} envs, stable-baselines3 "
        f"{(meta.get('versions') or {}).get('stable_baselines3')}",
        f"- hyperparameters: `{json.dumps(meta.get('hyperparams'))}`",
        *(f"- note: {note}" for note in meta.get("notes", [])),
        "",
        "## Success (one deterministic episode per grasp, Wilson 95 % interval)",
        "```",
        format_comparison(comparisons),
        "```",
        "",
        "## Reproduce",
        "The command(s) that trained it, in order (later ones resume the run):",
        "```bash",
        *(meta.get("commands") or [meta.get("command") or "(not recorded)"]),
        "```",
        "Learning curve: `evaluations.npz` (SB3 EvalCallback log); plot it with "
        "`benchmarks/policy_eval.py`.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="ship a training run as policies/<hand>")
    parser.add_argument("run", type=Path, help="run folder of semgrasp-env train")
    parser.add_argument("--hand", required=True, choices=SHIPPED)
    parser.add_argument("--heldout", required=True, type=Path, help="held-out grasps")
    parser.add_argument("--train", type=Path, default=None, help="training grasps")
    parser.add_argument("--best", action="store_true", help="ship best/best_model.zip")
    parser.add_argument("--heldout-fits", type=Path, default=None)
    parser.add_argument(
        "--note", action="append", default=[], metavar="TEXT",
        help="a line for the model card's notes (repeatable)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    try:
        dest = ship(
            args.run, args.hand, heldout=args.heldout, train=args.train, best=args.best,
            heldout_fits=args.heldout_fits, notes=args.note,
        )  # fmt: skip
    except SemGraspError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print((dest / "MODEL_CARD.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
