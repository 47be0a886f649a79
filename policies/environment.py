"""Building the lift environments for training and evaluation.

:func:`make_env` builds one (monitored) lift env for a hand and a grasp set;
:class:`GraspCycle` makes resets walk through the grasps in order, so that an evaluation
of ``len(grasps)`` episodes sees each grasp exactly once; :func:`make_vec_env` builds the
vectorised, optionally normalised environment PPO trains on.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
from semgrasp_env.policies.errors import ConfigError

from semgrasp_env.envs import HAND_ENV_IDS
from semgrasp_env.grasp import ReferenceGrasp

__all__ = [
    "HAND_ENV_IDS",
    "GraspCycle",
    "env_id",
    "load_grasp_set",
    "make_env",
    "make_vec_env",
]


VEC_ENVS = ("dummy", "subproc")


def env_id(hand: str) -> str:
    """Return the Gymnasium id of ``hand``'s lift env ("mano" or "shadow")."""
    if hand not in HAND_ENV_IDS:
        raise ConfigError(f"unknown hand {hand!r}; use one of {sorted(HAND_ENV_IDS)}")
    return HAND_ENV_IDS[hand]


def load_grasp_set(
    path: str | os.PathLike | Sequence[ReferenceGrasp], hand: str
) -> list[ReferenceGrasp]:
    """Load and check a grasp set for ``hand`` (the MANO hand needs MANO parameters).

    Raises:
        GraspFileError, GraspValidationError: From :func:`semgrasp_env.load_grasps`.
        ConfigError: The set is empty, or a keypoint-only grasp is given to the MANO hand.
    """
    from semgrasp_env.grasp_io import load_grasps

    if isinstance(path, (str, os.PathLike)):
        grasps = load_grasps(Path(path))
        where = str(path)
    else:
        grasps, where = list(path), "the grasp list"
    if not grasps:
        raise ConfigError(f"{where} holds no grasps")
    if hand == "mano":
        bad = [g.id for g in grasps if g.form != "mano"]
        if bad:
            raise ConfigError(
                f"{where}: grasp(s) {bad[:5]} have only keypoints (joints); the MANO hand "
                "needs MANO parameters (global_orient, transl, hand_pose) or T/theta"
            )
    return grasps


class GraspCycle(gym.Wrapper):
    """Resets visit the env's grasps in order: 0, 1, ..., n-1, 0, ...

    A reset right after another reset (no step between them) repeats the same grasp, so
    SB3's ``evaluate_policy`` (which resets once at its start, and the vector env resets
    again after each episode) sees every grasp exactly once in ``n`` episodes, every time
    it is called. An explicit ``options={"grasp_index": i}`` wins.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._n = len(env.unwrapped.grasps)
        self._next = 0
        self._stepped = True

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        if "grasp_index" not in options:
            if not self._stepped:
                self._next = (self._next - 1) % self._n
            options["grasp_index"] = self._next
            self._next = (self._next + 1) % self._n
        self._stepped = False
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        self._stepped = True
        return self.env.step(action)


def make_env(
    hand: str,
    grasps: str | os.PathLike | Sequence[ReferenceGrasp],
    *,
    fits: str | os.PathLike | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    cycle: bool = False,
    residual: bool = False,
    residual_kwargs: Mapping[str, Any] | None = None,
    monitor_file: str | None = None,
) -> gym.Env:
    """Build one lift env for ``hand`` on ``grasps``.

    Args:
        hand: "mano" or "shadow".
        grasps: A grasp file or a list of grasps.
        fits: Shadow only: a fits file of the grasps (``semgrasp-env retarget``), which
            saves retargeting them when the env first meets each one.
        env_kwargs: Other keyword arguments of the env (reward weights, physics, ...).
        cycle: Wrap in :class:`GraspCycle` (evaluation) instead of random grasps per reset.
        residual: Wrap in :class:`semgrasp_env.controllers.ScriptedResidual` (actions are
            residuals on the scripted baseline).
        residual_kwargs: Keyword arguments of that wrapper (e.g. ``action="digits"``).
        monitor_file: Where SB3's Monitor writes its CSV (None: kept in memory only).

    Returns:
        The env, wrapped in SB3's ``Monitor`` (which records ``is_success``).
    """
    from stable_baselines3.common.monitor import Monitor

    import semgrasp_env  # noqa: F401  (registers the ids)

    kwargs = dict(env_kwargs or {})
    if fits is not None:
        if hand != "shadow":
            raise ConfigError("fits (a retargeting file) only applies to the Shadow hand")
        kwargs["fits"] = str(fits)
    if not isinstance(grasps, (str, os.PathLike)):
        grasps = list(grasps)
    else:
        grasps = str(grasps)
    env = gym.make(env_id(hand), grasps=grasps, **kwargs)
    if cycle:
        env = GraspCycle(env)
    if residual:
        from semgrasp_env.controllers import ScriptedResidual

        env = ScriptedResidual(env, **dict(residual_kwargs or {}))
    return Monitor(env, filename=monitor_file, info_keywords=("is_success",))


def make_vec_env(
    hand: str,
    grasps: str | os.PathLike | Sequence[ReferenceGrasp],
    *,
    n_envs: int = 1,
    seed: int = 0,
    vec_env: str = "dummy",
    fits: str | os.PathLike | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    cycle: bool = False,
    residual: bool = False,
    residual_kwargs: Mapping[str, Any] | None = None,
    monitor_dir: str | os.PathLike | None = None,
):
    """Build ``n_envs`` lift envs in a DummyVecEnv or SubprocVecEnv, seeded ``seed + i``.

    Returns:
        The (not yet normalised) ``VecEnv``.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if vec_env not in VEC_ENVS:
        raise ConfigError(f"vec_env must be one of {VEC_ENVS}, got {vec_env!r}")
    if n_envs < 1:
        raise ConfigError(f"n_envs must be >= 1, got {n_envs!r}")
    if monitor_dir is not None:
        Path(monitor_dir).mkdir(parents=True, exist_ok=True)
    if not isinstance(grasps, (str, os.PathLike)):
        grasps = list(grasps)
    factories = [
        _Factory(
            hand,
            grasps,
            fits,
            dict(env_kwargs or {}),
            cycle,
            residual,
            dict(residual_kwargs or {}),
            None if monitor_dir is None else str(Path(monitor_dir) / f"env{i}"),
        )
        for i in range(n_envs)
    ]
    venv = DummyVecEnv(factories) if vec_env == "dummy" else SubprocVecEnv(factories)
    venv.seed(seed)
    return venv


class _Factory:
    """Picklable env constructor (SubprocVecEnv sends it to its worker processes)."""

    def __init__(
        self, hand, grasps, fits, env_kwargs, cycle, residual, residual_kwargs, monitor_file
    ) -> None:
        self.args = (hand, grasps)
        self.kwargs = dict(
            fits=fits, env_kwargs=env_kwargs, cycle=cycle, residual=residual,
            residual_kwargs=residual_kwargs, monitor_file=monitor_file,
        )  # fmt: skip

    def __call__(self) -> gym.Env:
        return make_env(*self.args, **self.kwargs)
