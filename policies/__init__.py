"""PPO lift policies: training code, hyperparameter files and the shipped trained policies.

- :func:`load` (``"mano"``, ``"shadow"`` or a path) -> :class:`LoadedPolicy`, with SB3's
  ``predict(obs, deterministic=True)`` applying the saved VecNormalize statistics.
- :func:`train`: PPO (stable-baselines3) on a hand's lift env (``semgrasp-env train``).
- :func:`evaluate` / :func:`compare`: success rate on a grasp set, next to ScriptedGrasp.
- :func:`distil` -> a :class:`VariantSelector` (``semgrasp-env distil``): search-then-distil,
  a network that picks one scripted variant per episode (:mod:`~policies.selector`).
- :func:`read_hyperparams`: the rl-zoo3-format YAML in ``policies/configs/ppo.yml``.

Heavy imports (torch, stable-baselines3) happen when these are called, not on import.
"""

from __future__ import annotations

from semgrasp_env.policies.environment import (
    HAND_ENV_IDS,
    GraspCycle,
    env_id,
    make_env,
    make_vec_env,
)
from semgrasp_env.policies.errors import ConfigError, PolicyFileError
from semgrasp_env.policies.evaluation import (
    Comparison,
    EvalResult,
    GraspOutcome,
    PairedTest,
    compare,
    evaluate,
    format_comparison,
    mcnemar,
)
from semgrasp_env.policies.hyperparams import DEFAULT_CONFIG, Hyperparams, read_hyperparams
from semgrasp_env.policies.loading import SHIPPED, LoadedPolicy, load
from semgrasp_env.policies.selector import VariantSelector, distil
from semgrasp_env.policies.training import TrainResult, train

__all__ = [
    "DEFAULT_CONFIG",
    "HAND_ENV_IDS",
    "SHIPPED",
    "Comparison",
    "ConfigError",
    "EvalResult",
    "GraspCycle",
    "GraspOutcome",
    "Hyperparams",
    "LoadedPolicy",
    "PairedTest",
    "PolicyFileError",
    "TrainResult",
    "VariantSelector",
    "compare",
    "distil",
    "env_id",
    "evaluate",
    "format_comparison",
    "load",
    "make_env",
    "make_vec_env",
    "mcnemar",
    "read_hyperparams",
    "train",
]
