"""PPO training of a lift policy: :func:`train` (behind ``semgrasp-env train``).

One run trains ``PPO`` (stable-baselines3) on a hand's lift env over a grasp set, with
the hyperparameters of an rl-zoo3-style YAML file (:mod:`policies.hyperparams`):

- environments: ``n_envs`` copies in a ``DummyVecEnv`` (default; on 2 CPU cores the
  worker processes of ``SubprocVecEnv`` did not pay off, see the README) with
  ``torch.set_num_threads(1)``, wrapped in ``VecNormalize`` when the file says
  ``normalize``; the statistics are saved beside every model written;
- callbacks: evaluation on held-out grasps every ``eval_freq`` steps (each grasp once,
  deterministic actions; ``eval/success_rate`` and ``eval/mean_reward``), the best model
  by held-out success, checkpoints every ``checkpoint_freq`` steps, per-term reward sums
  and failure shares, a progress bar;
- logs: TensorBoard in ``DIR/tb``, Monitor CSVs in ``DIR/monitor``;
- resume: from a checkpoint (model + statistics), up to the same total ``timesteps``;
- Ctrl-C: the model and statistics so far are saved as a checkpoint, then the
  interrupt goes on (resume from it).

The folder layout is in :mod:`policies.layout`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from semgrasp_env.policies import layout
from semgrasp_env.policies.environment import env_id, load_grasp_set, make_vec_env
from semgrasp_env.policies.errors import ConfigError, PolicyFileError
from semgrasp_env.policies.hyperparams import RESIDUAL_WRAPPER, Hyperparams, read_hyperparams

from semgrasp_env.envs.randomization import DomainRandomization
from semgrasp_env.grasp import ReferenceGrasp

__all__ = ["METADATA_FORMAT", "TrainResult", "train"]

METADATA_FORMAT = "semgrasp-env/policy"
METADATA_VERSION = 1


class TrainResult(NamedTuple):
    """What a training run produced.

    Attributes:
        out: The run folder.
        model_path: The final model (``out/model.zip``).
        vecnormalize_path: Its VecNormalize statistics, or None without normalisation.
        timesteps: Environment steps of the model (all envs, including resumed ones).
        wall_time_s: Seconds this call trained (not counting earlier parts of a resume).
        steps_per_s: Environment steps per second of this call (PPO updates included).
        best_success_rate: Best held-out success rate seen (None without evaluations).
    """

    out: Path
    model_path: Path
    vecnormalize_path: Path | None
    timesteps: int
    wall_time_s: float
    steps_per_s: float
    best_success_rate: float | None


def train(
    hand: str,
    grasps: str | os.PathLike,
    out: str | os.PathLike,
    *,
    timesteps: int | None = None,
    seed: int = 0,
    resume: str | os.PathLike | None = None,
    eval_grasps: str | os.PathLike | None = None,
    fits: str | os.PathLike | None = None,
    eval_fits: str | os.PathLike | None = None,
    config: str | os.PathLike | None = None,
    overrides: Mapping[str, Any] | None = None,
    vec_env: str = "dummy",
    eval_freq: int = 50_000,
    checkpoint_freq: int = 100_000,
    torch_threads: int = 1,
    progress_bar: bool = True,
    verbose: int = 0,
    command: str | None = None,
    randomization: DomainRandomization | None = None,
) -> TrainResult:
    """Train a PPO lift policy for ``hand`` on ``grasps`` and save it in ``out``.

    Args:
        hand: "mano" or "shadow".
        grasps: Training grasp file (.npz/.json/.jsonl).
        out: Run folder (created). It must not hold another run unless resuming.
        timesteps: Total environment steps (all envs); None for the file's
            ``n_timesteps``. On resume: the total to reach, counting the checkpoint's.
        seed: Seed of PPO (torch, numpy) and of the envs (``seed + i``).
        resume: A checkpoint (``rl_model_<N>_steps.zip`` with its statistics beside it)
            or a run folder (the newer of its final model and its latest checkpoint).
        eval_grasps: Held-out grasp file for the evaluations; None evaluates on the
            training grasps (recorded as such in ``policy.json``).
        fits: Shadow only: retargeting fits of ``grasps`` (``semgrasp-env retarget``).
        eval_fits: Shadow only: fits of ``eval_grasps``.
        config: Hyperparameter YAML (rl-zoo3 format); None for ``policies/configs/ppo.yml``.
        overrides: Hyperparameters that replace the file's, e.g. ``{"n_steps": 256}``.
        vec_env: "dummy" or "subproc".
        eval_freq: Environment steps (all envs) between evaluations; 0 disables them.
        checkpoint_freq: Environment steps (all envs) between checkpoints; 0 disables them.
        torch_threads: ``torch.set_num_threads`` during training.
        progress_bar: Show SB3's progress bar.
        verbose: SB3 verbosity (0 quiet, 1 logs the training table to stdout).
        command: The command line that started the run, recorded in ``policy.json``
            (the CLI passes its own).
        randomization: Per-episode randomisation of the training envs only
            (:class:`~semgrasp_env.envs.randomization.DomainRandomization`: the reference,
            the start pose, physics, noise); the evaluations run on the unperturbed
            grasps and physics. Recorded in ``policy.json`` (``randomization``), outside
            ``env_kwargs``, so a loaded policy is evaluated without it. On resume, the
            call's setting applies.

    Returns:
        A :class:`TrainResult`.

    Raises:
        ConfigError: Bad hand, hyperparameters, frequencies or out folder.
        PolicyFileError: The checkpoint to resume from is missing or incomplete.
        GraspFileError, GraspValidationError: Bad grasp files.
    """
    import torch
    from semgrasp_env.policies.callbacks import (
        GraspEvalCallback,
        RewardTermsCallback,
        SaveBestBySuccess,
        TimedCheckpointCallback,
    )
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import ProgressBarCallback
    from stable_baselines3.common.vec_env import VecNormalize

    gym_id = env_id(hand)
    hp = read_hyperparams(config, gym_id, overrides)
    total = hp.n_timesteps if timesteps is None else int(timesteps)
    if total < 1:
        raise ConfigError(f"timesteps must be >= 1, got {timesteps!r}")
    if eval_freq < 0 or checkpoint_freq < 0:
        raise ConfigError("eval_freq and checkpoint_freq must be >= 0 (0 disables)")
    if torch_threads < 1:
        raise ConfigError(f"torch_threads must be >= 1, got {torch_threads!r}")
    out = Path(out)
    checkpoint = _resume_point(resume) if resume is not None else None
    if checkpoint is None and (out / layout.MODEL).exists():
        raise ConfigError(
            f"{out} already holds a trained model; choose another --out, or continue it "
            f"with --resume {out}"
        )
    train_set = load_grasp_set(grasps, hand)
    eval_path = eval_grasps if eval_grasps is not None else grasps
    eval_set = load_grasp_set(eval_path, hand)
    if eval_grasps is None:
        eval_fits = fits
    out.mkdir(parents=True, exist_ok=True)

    if randomization is not None and not isinstance(randomization, DomainRandomization):
        raise ConfigError(
            f"randomization must be a DomainRandomization(...) or None, got {randomization!r}"
        )
    train_kwargs = dict(hp.env_kwargs)
    if randomization is not None:
        train_kwargs["randomization"] = randomization
    torch.set_num_threads(torch_threads)
    venv = make_vec_env(
        hand,
        train_set,
        n_envs=hp.n_envs,
        seed=seed,
        vec_env=vec_env,
        fits=fits,
        env_kwargs=train_kwargs,
        residual=hp.residual,
        residual_kwargs=hp.residual_kwargs,
        monitor_dir=out / layout.MONITOR_DIR,
    )
    eval_venv = make_vec_env(
        hand, eval_set, n_envs=1, seed=seed + 10_000, fits=eval_fits,
        env_kwargs=hp.env_kwargs, cycle=True, residual=hp.residual,
        residual_kwargs=hp.residual_kwargs,
    )  # fmt: skip
    resumed_steps = None
    try:
        if checkpoint is not None:
            venv, model = _load_checkpoint(checkpoint, venv, hp, hand, out, verbose)
            model.set_random_seed(seed)
            resumed_steps = int(model.num_timesteps)
        else:
            if hp.normalize:
                venv = VecNormalize(venv, **hp.normalize_kwargs)
            model = PPO(
                env=venv,
                seed=seed,
                device="cpu",
                verbose=verbose,
                tensorboard_log=str(out / layout.TENSORBOARD_DIR),
                **hp.ppo_kwargs,
            )
    except BaseException:
        venv.close()
        eval_venv.close()
        raise
    if hp.normalize:
        eval_venv = VecNormalize(eval_venv, training=False, norm_reward=False)

    callbacks = [RewardTermsCallback()]
    n = hp.n_envs
    if eval_freq:
        callbacks.append(
            GraspEvalCallback(
                eval_venv,
                n_eval_episodes=len(eval_set),
                eval_freq=max(eval_freq // n, 1),
                log_path=str(out / layout.EVAL_DIR),
                best_model_save_path=None,
                callback_after_eval=SaveBestBySuccess(out / layout.BEST_DIR),
                deterministic=True,
                verbose=0,
                resume_steps=resumed_steps,
            )
        )
    previous = _read_json(out / layout.METADATA) if checkpoint is not None else {}
    previous_wall = _previous_wall_time(checkpoint, previous)
    if checkpoint_freq:
        callbacks.append(
            TimedCheckpointCallback(
                save_freq=max(checkpoint_freq // n, 1),
                save_path=str(out / layout.CHECKPOINT_DIR),
                name_prefix=layout.CHECKPOINT_PREFIX,
                save_vecnormalize=True,
                wall_time_offset_s=previous_wall,
            )
        )
    if progress_bar:
        callbacks.append(ProgressBarCallback())

    metadata = _metadata(
        hand, gym_id, hp, grasps, train_set, eval_path, eval_set, eval_grasps is None,
        fits, seed, venv,
    )  # fmt: skip
    metadata["randomization"] = (
        None if randomization is None else _plain(dataclasses.asdict(randomization))
    )
    metadata["command"] = command
    # Every command of a resumed run, oldest first (reproducing it means running them all).
    earlier = previous.get("commands") or [c for c in [previous.get("command")] if c]
    metadata["commands"] = [*earlier, command] if command is not None else list(earlier)
    _write_config(out / layout.CONFIG, hp)
    # Written now (a run in progress can be loaded and evaluated) and completed at the end.
    metadata.update(timesteps=int(model.num_timesteps), complete=False)
    (out / layout.METADATA).write_text(json.dumps(metadata, indent=1))
    remaining = total - int(model.num_timesteps)
    start_steps = int(model.num_timesteps)
    t0 = time.perf_counter()
    try:
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=callbacks,
                reset_num_timesteps=checkpoint is None,
                tb_log_name="PPO",
            )
    except KeyboardInterrupt:
        wall_s = round(previous_wall + time.perf_counter() - t0, 1)
        _save_checkpoint(model, out, wall_s)
        metadata.update(timesteps=int(model.num_timesteps), wall_time_s=wall_s)
        (out / layout.METADATA).write_text(json.dumps(metadata, indent=1))
        raise
    finally:
        venv.close()
        eval_venv.close()
    wall = time.perf_counter() - t0
    steps = int(model.num_timesteps) - start_steps
    model_path = out / layout.MODEL
    model.save(model_path)
    stats = None
    if hp.normalize:
        stats = out / layout.VECNORMALIZE
        model.get_vec_normalize_env().save(str(stats))
    best = _best_success(out)
    metadata.update(
        timesteps=int(model.num_timesteps),
        complete=True,
        wall_time_s=round(previous_wall + wall, 1),
        steps_per_s=round(steps / wall, 1) if wall > 0 else None,
        best_eval_success_rate=best,
        resumed_from=str(checkpoint[0]) if checkpoint is not None else None,
    )
    (out / layout.METADATA).write_text(json.dumps(metadata, indent=1))
    return TrainResult(
        out=out,
        model_path=model_path,
        vecnormalize_path=stats,
        timesteps=int(model.num_timesteps),
        wall_time_s=wall,
        steps_per_s=steps / wall if wall > 0 else 0.0,
        best_success_rate=best,
    )


def _load_checkpoint(checkpoint, venv, hp: Hyperparams, hand: str, out: Path, verbose: int):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    model_path, stats_path = checkpoint
    if hp.normalize:
        if stats_path is None:
            raise PolicyFileError(
                f"cannot resume from {model_path}: its VecNormalize statistics "
                f"({layout.checkpoint_stats(model_path).name}) are missing beside it"
            )
        try:
            venv = VecNormalize.load(str(stats_path), venv)
        except Exception as exc:  # pickle, attribute or shape errors
            raise PolicyFileError(
                f"cannot resume: {stats_path} does not hold VecNormalize statistics for the "
                f"{hand} env ({exc})"
            ) from exc
        venv.training = True
    try:
        model = PPO.load(
            model_path,
            env=venv,
            device="cpu",
            verbose=verbose,
            tensorboard_log=str(out / layout.TENSORBOARD_DIR),
        )
    except ValueError as exc:  # SB3: spaces do not match
        raise PolicyFileError(
            f"cannot resume from {model_path} with the {hand} env: {exc}; resume a "
            "checkpoint of the same hand"
        ) from exc
    except Exception as exc:
        raise PolicyFileError(f"cannot read the checkpoint {model_path}: {exc}") from exc
    return venv, model


def _resume_point(resume: str | os.PathLike) -> tuple[Path, Path | None]:
    path = Path(resume)
    if path.is_dir():
        found = layout.latest_checkpoint(path)
        final = path / layout.MODEL
        meta = _read_json(path / layout.METADATA)
        if final.is_file() and meta.get("complete"):  # a finished run: its final model
            if found is None or int(meta.get("timesteps", 0)) >= layout.checkpoint_steps(found):
                found = final
        if found is None:
            raise PolicyFileError(
                f"cannot resume from {path}: it has no {layout.MODEL} of a finished run nor "
                f"{layout.CHECKPOINT_DIR}/{layout.CHECKPOINT_PREFIX}_<N>_steps.zip; pass a "
                "checkpoint file"
            )
        path = found
    if not path.is_file():
        raise PolicyFileError(f"cannot resume: checkpoint {path} does not exist")
    if path.suffix != ".zip":
        raise PolicyFileError(f"cannot resume from {path}: a checkpoint is an SB3 .zip file")
    stats = layout.checkpoint_stats(path)
    return path, stats if stats.is_file() else None


def _previous_wall_time(checkpoint: tuple[Path, Path | None] | None, previous: dict) -> float:
    """Training seconds of a run up to the checkpoint it resumes from (0 for a new run).

    A checkpoint's own ``rl_model_<N>_steps.json`` counts the work kept; the final model's
    is the run's ``policy.json``. Older checkpoints without a record fall back to it too.
    """
    if checkpoint is None:
        return 0.0
    record = _read_json(layout.checkpoint_record(checkpoint[0]))
    return float(record.get("wall_time_s", previous.get("wall_time_s", 0.0)))


def _save_checkpoint(model, out: Path, wall_time_s: float) -> None:
    folder = out / layout.CHECKPOINT_DIR
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{layout.CHECKPOINT_PREFIX}_{model.num_timesteps}_steps.zip"
    model.save(path)
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        vec_normalize.save(str(layout.checkpoint_stats(path)))
    layout.write_checkpoint_record(path, model.num_timesteps, wall_time_s)


def _best_success(out: Path) -> float | None:
    record = out / layout.BEST_DIR / layout.BEST_RECORD
    return float(_read_json(record)["success_rate"]) if record.is_file() else None


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def _file_info(path, grasps: Sequence[ReferenceGrasp]) -> dict:
    info: dict[str, Any] = {"n": len(grasps), "objects": sorted({g.object for g in grasps})}
    if isinstance(path, (str, os.PathLike)):
        data = Path(path).read_bytes()
        info.update(path=str(path), sha256=hashlib.sha256(data).hexdigest())
    return info


def _metadata(
    hand, gym_id, hp: Hyperparams, grasps, train_set, eval_path, eval_set, eval_is_train,
    fits, seed, venv,
) -> dict:  # fmt: skip
    import stable_baselines3

    import semgrasp_env

    return {
        "format": METADATA_FORMAT,
        "version": METADATA_VERSION,
        "hand": hand,
        "env_id": gym_id,
        "observation_size": int(venv.observation_space.shape[0]),
        "action_size": int(venv.action_space.shape[0]),
        "env_kwargs": dict(hp.env_kwargs),
        "env_wrapper": RESIDUAL_WRAPPER if hp.residual else None,
        "env_wrapper_kwargs": dict(hp.residual_kwargs),
        "scripted_squeeze": float(hp.residual_kwargs.get("squeeze", 0.0)),
        "normalize": hp.normalize,
        "grasps": _file_info(grasps, train_set),
        "eval_grasps": {**_file_info(eval_path, eval_set), "is_training_set": eval_is_train},
        "fits": None if fits is None else str(fits),
        "seed": seed,
        "n_envs": hp.n_envs,
        "hyperparams": _plain(hp.raw),
        "versions": {
            "semgrasp_env": semgrasp_env.__version__,
            "stable_baselines3": stable_baselines3.__version__,
        },
    }


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)


def _write_config(path: Path, hp: Hyperparams) -> None:
    import yaml

    path.write_text(yaml.safe_dump({hp.env_id: _plain(hp.raw)}, sort_keys=True))
