"""SB3 callbacks of the training run: reward-term logging, evaluation history, best model.

- :class:`RewardTermsCallback`: per-episode sums of every ``reward_*`` term of the lift
  env's info and the share of each failure reason, logged as ``reward/<term>`` and
  ``failure/<reason>`` once per rollout (which term dominates the return is then a
  TensorBoard plot away).
- :class:`GraspEvalCallback`: SB3's EvalCallback (``eval/success_rate``,
  ``eval/mean_reward``, ``evaluations.npz``) that, on resume, keeps the evaluations
  already logged up to the checkpoint, so the learning curve spans the whole run.
- :class:`SaveBestBySuccess`: after each evaluation, keeps the model (and its VecNormalize
  statistics) with the best held-out success rate, ties broken by mean reward.
- :class:`TimedCheckpointCallback`: SB3's CheckpointCallback that also writes
  ``rl_model_<N>_steps.json`` (steps and training wall time so far) beside each checkpoint,
  so a run killed without warning (``kill -9``, a machine restart) resumes with its wall
  time intact.
"""

from __future__ import annotations

import json
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from semgrasp_env.policies import layout
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

from semgrasp_env.envs.success import FAILURES

__all__ = [
    "GraspEvalCallback",
    "RewardTermsCallback",
    "SaveBestBySuccess",
    "TimedCheckpointCallback",
]


class RewardTermsCallback(BaseCallback):
    """Log the mean per-episode sum of each reward term and the failure shares."""

    def __init__(self) -> None:
        super().__init__()
        self._sums: list[dict[str, float]] = []
        self._episodes: list[dict[str, float]] = []
        self._failures: list[str] = []

    def _on_training_start(self) -> None:
        self._sums = [defaultdict(float) for _ in range(self.training_env.num_envs)]

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        for i, (info, done) in enumerate(zip(infos, dones, strict=True)):
            sums = self._sums[i]
            for key, value in info.items():
                if key.startswith("reward_"):
                    sums[key[len("reward_") :]] += float(value)
            if done:
                self._episodes.append(dict(sums))
                self._failures.append(str(info.get("failure") or "success"))
                self._sums[i] = defaultdict(float)
        return True

    def _on_rollout_end(self) -> None:
        if not self._episodes:
            return
        for term in sorted({k for e in self._episodes for k in e}):
            values = [e.get(term, 0.0) for e in self._episodes]
            self.logger.record(f"reward/{term}", float(np.mean(values)))
        n = len(self._failures)
        # Every reason each time (0 when absent), so that the shares of a rollout add to 1.
        for reason in sorted({*FAILURES, "success", *self._failures}):
            self.logger.record(f"failure/{reason}", self._failures.count(reason) / n)
        self._episodes, self._failures = [], []


class SaveBestBySuccess(BaseCallback):
    """Child of an EvalCallback: save the best model by success rate, then mean reward.

    Writes ``folder/best_model.zip``, ``folder/vecnormalize.pkl`` (when training is
    normalised) and ``folder/best.json`` (timesteps, success_rate, mean_reward).
    """

    def __init__(self, folder: str | Path) -> None:
        super().__init__()
        self.folder = Path(folder)
        self.best: tuple[float, float] = (-np.inf, -np.inf)
        record = self.folder / layout.BEST_RECORD
        if record.is_file():  # resumed run: keep the bar the earlier part set
            data = json.loads(record.read_text())
            self.best = (float(data["success_rate"]), float(data["mean_reward"]))

    def _on_step(self) -> bool:
        parent = self.parent
        successes = parent._is_success_buffer
        rate = float(np.mean(successes)) if successes else 0.0
        score = (rate, float(parent.last_mean_reward))
        if score > self.best:
            self.best = score
            self.folder.mkdir(parents=True, exist_ok=True)
            self.model.save(self.folder / layout.BEST_MODEL)
            vec_normalize = self.model.get_vec_normalize_env()
            if vec_normalize is not None:
                vec_normalize.save(str(self.folder / layout.VECNORMALIZE))
            (self.folder / layout.BEST_RECORD).write_text(
                json.dumps(
                    {
                        "timesteps": int(self.num_timesteps),
                        "success_rate": rate,
                        "mean_reward": score[1],
                    },
                    indent=1,
                )
            )
        return True


class GraspEvalCallback(EvalCallback):
    """EvalCallback that starts from the evaluations already in ``log_path`` (on resume).

    Evaluations logged after ``resume_steps`` (work lost after the checkpoint) are dropped.
    """

    def __init__(self, *args, resume_steps: int | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if resume_steps is None or self.log_path is None:
            return
        previous = Path(self.log_path + ".npz")
        if not previous.is_file():
            return
        with np.load(previous) as log:
            keep = log["timesteps"] <= resume_steps
            self.evaluations_timesteps = [int(t) for t in log["timesteps"][keep]]
            self.evaluations_results = [list(r) for r in log["results"][keep]]
            self.evaluations_length = [list(r) for r in log["ep_lengths"][keep]]
            if "successes" in log:
                self.evaluations_successes = [list(s) for s in log["successes"][keep]]


class TimedCheckpointCallback(CheckpointCallback):
    """CheckpointCallback that records the run's wall time beside each checkpoint.

    Args:
        *args: As CheckpointCallback.
        wall_time_offset_s: Training seconds before this call (the resumed part of a run).
        **kwargs: As CheckpointCallback.
    """

    def __init__(self, *args, wall_time_offset_s: float = 0.0, **kwargs):
        super().__init__(*args, **kwargs)
        self.wall_time_offset_s = float(wall_time_offset_s)
        self._t0 = 0.0

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()

    def _on_step(self) -> bool:
        saving = self.n_calls % self.save_freq == 0
        keep_going = super()._on_step()
        if saving:
            wall_s = self.wall_time_offset_s + time.perf_counter() - self._t0
            path = self._checkpoint_path(extension="zip")
            layout.write_checkpoint_record(path, self.num_timesteps, wall_s)
        return keep_going
