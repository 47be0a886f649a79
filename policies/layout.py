"""File names of a training run folder (the ``--out DIR`` of ``semgrasp-env train``).

::

    DIR/model.zip              final PPO model (SB3 zip)
    DIR/vecnormalize.pkl       its VecNormalize statistics (SB3 pickle, rl-zoo3's name)
    DIR/policy.json            metadata: hand, env id, grasps, hyperparameters, timings
    DIR/config.yml             the hyperparameters used, in rl-zoo3's format
    DIR/best/best_model.zip    model with the best held-out success so far (ties: reward)
    DIR/best/vecnormalize.pkl  its statistics
    DIR/best/best.json         its timesteps, held-out success rate and mean reward
    DIR/checkpoints/rl_model_<N>_steps.zip, rl_model_vecnormalize_<N>_steps.pkl,
                   rl_model_<N>_steps.json (steps and training wall time up to it)
    DIR/eval/evaluations.npz   EvalCallback log: timesteps, results, ep_lengths, successes
    DIR/tb/PPO_1/              TensorBoard event files
    DIR/monitor/               per-env Monitor CSVs (episode return, length, is_success)

A shipped policy (``policies/mano``, ``policies/shadow``) is ``model.zip`` +
``vecnormalize.pkl`` + ``policy.json`` + ``MODEL_CARD.md``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import NamedTuple

__all__ = [
    "BEST_DIR",
    "BEST_MODEL",
    "BEST_RECORD",
    "CHECKPOINT_DIR",
    "CHECKPOINT_PREFIX",
    "CONFIG",
    "EVALUATIONS",
    "EVAL_DIR",
    "METADATA",
    "MODEL",
    "MONITOR_DIR",
    "TENSORBOARD_DIR",
    "VECNORMALIZE",
    "PolicyFiles",
    "checkpoint_record",
    "checkpoint_stats",
    "checkpoint_steps",
    "latest_checkpoint",
    "policy_files",
    "write_checkpoint_record",
]

MODEL = "model.zip"
VECNORMALIZE = "vecnormalize.pkl"
METADATA = "policy.json"
CONFIG = "config.yml"
BEST_DIR = "best"
BEST_MODEL = "best_model.zip"
BEST_RECORD = "best.json"
CHECKPOINT_DIR = "checkpoints"
CHECKPOINT_PREFIX = "rl_model"
EVAL_DIR = "eval"
EVALUATIONS = "evaluations.npz"
TENSORBOARD_DIR = "tb"
MONITOR_DIR = "monitor"

_CHECKPOINT = re.compile(rf"^{CHECKPOINT_PREFIX}_(\d+)_steps\.zip$")


def checkpoint_steps(path: str | Path) -> int | None:
    """Return N of a ``rl_model_<N>_steps.zip`` checkpoint, or None for another name."""
    match = _CHECKPOINT.match(Path(path).name)
    return int(match.group(1)) if match else None


def checkpoint_stats(path: str | Path) -> Path:
    """Return the VecNormalize file that CheckpointCallback writes beside checkpoint ``path``."""
    path = Path(path)
    steps = checkpoint_steps(path)
    if steps is None:
        return path.with_name(VECNORMALIZE)
    return path.with_name(f"{CHECKPOINT_PREFIX}_vecnormalize_{steps}_steps.pkl")


class PolicyFiles(NamedTuple):
    """Where the files that :func:`semgrasp_env.policies.load` reads for a model lie.

    Each may be absent. Attributes:
        model: The PPO model (SB3 zip).
        stats: Its VecNormalize statistics as ``train`` and the checkpoints write them
            (:func:`checkpoint_stats`).
        zoo_stats: rl-zoo3's statistics (``ENV.zip`` beside ``ENV/vecnormalize.pkl``).
        zoo_config: rl-zoo3's hyperparameters (``ENV/config.yml``).
        metadata: ``policy.json`` candidates, nearest first: beside the model, then one
            folder up (a checkpoint or ``best/`` model in a run folder).
    """

    model: Path
    stats: Path
    zoo_stats: Path
    zoo_config: Path
    metadata: tuple[Path, ...]

    def existing(self) -> tuple[Path, ...]:
        """The files that are there, the model first."""
        paths = (self.model, self.stats, self.zoo_stats, self.zoo_config, *self.metadata)
        return tuple(p for p in paths if p.is_file())

    def metadata_file(self) -> Path | None:
        """The ``policy.json`` that belongs to the model: the nearest one there, or None."""
        return next((p for p in self.metadata if p.is_file()), None)


def policy_files(model: str | Path) -> PolicyFiles:
    """Return the :class:`PolicyFiles` of the PPO model file ``model``."""
    model = Path(model)
    zoo = model.parent / model.stem
    return PolicyFiles(
        model,
        checkpoint_stats(model),
        zoo / VECNORMALIZE,
        zoo / CONFIG,
        (model.parent / METADATA, model.parent.parent / METADATA),
    )


def checkpoint_record(path: str | Path) -> Path:
    """Return the ``.json`` beside checkpoint ``path`` that holds its steps and wall time."""
    return Path(path).with_suffix(".json")


def write_checkpoint_record(path: str | Path, timesteps: int, wall_time_s: float) -> None:
    """Write the steps and training wall time (s) of checkpoint ``path`` beside it."""
    record = {"timesteps": int(timesteps), "wall_time_s": round(float(wall_time_s), 1)}
    checkpoint_record(path).write_text(json.dumps(record))


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """Return the checkpoint with the most steps in ``run_dir/checkpoints``, or None."""
    folder = Path(run_dir) / CHECKPOINT_DIR
    if not folder.is_dir():
        return None
    found = [(checkpoint_steps(p), p) for p in folder.iterdir() if checkpoint_steps(p) is not None]
    return max(found)[1] if found else None
