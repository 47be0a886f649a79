"""PPO hyperparameters read from a YAML file in rl-zoo3's format, validated.

The file maps a Gymnasium id to its hyperparameters, exactly as rl-baselines3-zoo's
``hyperparams/ppo.yml`` does, so the same file drives ``semgrasp-env train`` and
``python -m rl_zoo3.train --algo ppo --gym-packages semgrasp_env --env ID -conf FILE``::

    SemGrasp/MANOLift-v1:
      normalize: true          # VecNormalize (obs and reward); or "dict(norm_reward=False)"
      n_envs: 2
      n_timesteps: !!float 5e6
      policy: 'MlpPolicy'
      learning_rate: lin_3e-4  # "lin_X": linear decay from X to 0; or a number
      policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
      ...                      # any other keyword of stable_baselines3.PPO

Keys taken out before PPO is built (as rl-zoo3 does): ``n_timesteps``, ``n_envs``,
``normalize``, ``env_kwargs``, ``env_wrapper``. The only ``env_wrapper`` accepted is
``semgrasp_env.controllers.ScriptedResidual`` (the policy learns residuals on the scripted
baseline; rl-zoo3 imports the same class), by name or in rl-zoo3's form with keyword
arguments, e.g. ``{semgrasp_env.controllers.ScriptedResidual: {action: digits}}`` for
its low-dimensional action (:class:`~semgrasp_env.controllers.DigitAction`). rl-zoo3's
other wrapper and callback keys (``vec_env_wrapper``, ``frame_stack``, ``callback``,
``monitor_kwargs``) are refused: this package builds its own wrappers and callbacks.
``policy_kwargs`` and a string ``normalize`` are Python expressions in rl-zoo3; here they
are parsed by a small safe evaluator that accepts literals, ``dict(...)`` and
``nn.<Name>`` (torch.nn) only.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from semgrasp_env.policies.errors import ConfigError

__all__ = [
    "DEFAULT_CONFIG",
    "RESIDUAL_WRAPPER",
    "Hyperparams",
    "LinearSchedule",
    "parse_value",
    "read_hyperparams",
    "wrapper_spec",
]

#: The hyperparameter file shipped with the package.
DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "ppo.yml"

_TAKEN_OUT = ("n_timesteps", "n_envs", "normalize", "env_kwargs", "env_wrapper")
_REFUSED = ("vec_env_wrapper", "frame_stack", "callback", "monitor_kwargs")
#: The one env wrapper the hyperparameter files may name.
RESIDUAL_WRAPPER = "semgrasp_env.controllers.ScriptedResidual"
_SCHEDULED = ("learning_rate", "clip_range", "clip_range_vf")
#: The keyword arguments of the residual wrapper a file may set.
_WRAPPER_KEYS = ("squeeze", "action", "squeeze_range")
_VECNORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")
# Set by the training code itself, never by the file.
_RESERVED = ("env", "seed", "tensorboard_log", "verbose", "device", "_init_setup_model")


class LinearSchedule:
    """rl-zoo3's ``lin_X`` schedule: ``X * progress_remaining`` (X at the start, 0 at the end).

    A class (not a closure) so that SB3 can pickle it into the model zip.
    """

    def __init__(self, initial: float) -> None:
        self.initial = float(initial)

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial

    def __repr__(self) -> str:
        return f"lin_{self.initial:g}"


@dataclasses.dataclass(frozen=True)
class Hyperparams:
    """Validated PPO settings for one environment id.

    Attributes:
        env_id: The Gymnasium id the settings are for.
        n_timesteps: Default training length (environment steps, all envs together).
        n_envs: Number of parallel environments.
        normalize: Whether observations/rewards go through VecNormalize.
        normalize_kwargs: Keyword arguments of VecNormalize (``gamma`` follows PPO's).
        env_kwargs: Extra keyword arguments of the environment (JSON-like values).
        residual: Whether actions are residuals on the scripted baseline
            (``env_wrapper: semgrasp_env.controllers.ScriptedResidual``).
        residual_kwargs: Keyword arguments of that wrapper (e.g. ``action: digits``).
        ppo_kwargs: Keyword arguments of ``stable_baselines3.PPO`` (schedules and
            ``policy_kwargs`` already turned into objects).
        raw: The entry as read (after overrides), for saving as ``config.yml``.
    """

    env_id: str
    n_timesteps: int
    n_envs: int
    normalize: bool
    normalize_kwargs: Mapping[str, Any]
    env_kwargs: Mapping[str, Any]
    ppo_kwargs: Mapping[str, Any]
    raw: Mapping[str, Any]
    residual: bool = False
    residual_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)


def read_hyperparams(
    path: str | os.PathLike | None,
    env_id: str,
    overrides: Mapping[str, Any] | None = None,
) -> Hyperparams:
    """Read and validate the hyperparameters of ``env_id`` from an rl-zoo3-style YAML file.

    Args:
        path: The YAML file; None for :data:`DEFAULT_CONFIG`.
        env_id: The Gymnasium id whose entry to use (falls back to a ``default`` entry).
        overrides: Values that replace the file's (rl-zoo3's ``--hyperparams``), e.g.
            ``{"n_steps": 256}``.

    Returns:
        The :class:`Hyperparams`.

    Raises:
        ConfigError: The file is missing or malformed, the id has no entry, or a value is
            invalid (the message names the key and the fix).
    """
    import yaml

    path = Path(path) if path is not None else DEFAULT_CONFIG
    if not path.is_file():
        raise ConfigError(f"hyperparameter file {path} does not exist; pass an existing .yml")
    try:
        table = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"hyperparameter file {path} is not valid YAML: {exc}") from exc
    if not isinstance(table, dict):
        raise ConfigError(f"hyperparameter file {path} must map env ids to settings")
    if env_id in table:
        entry = table[env_id]
    elif "default" in table:
        entry = table["default"]
    else:
        raise ConfigError(
            f"{path} has no entry for {env_id!r} (nor 'default'); it has {sorted(table)}"
        )
    if not isinstance(entry, dict):
        raise ConfigError(f"{path}: the entry of {env_id!r} must be a mapping of settings")
    entry = {**entry, **(overrides or {})}
    return _validate(entry, env_id, where=f"{path} [{env_id}]")


def _validate(entry: dict[str, Any], env_id: str, where: str) -> Hyperparams:
    from stable_baselines3 import PPO

    raw = dict(entry)
    params = dict(entry)
    for key in _REFUSED:
        if key in params:
            raise ConfigError(
                f"{where}: {key!r} is an rl-zoo3 option that semgrasp-env train does not "
                "support (it builds its own wrappers and callbacks); remove it"
            )
    for key in _RESERVED:
        if key in params:
            raise ConfigError(f"{where}: {key!r} is set by the training code; remove it")
    if "n_timesteps" not in params:
        raise ConfigError(f"{where}: n_timesteps is missing (e.g. n_timesteps: !!float 1e6)")
    n_timesteps = _positive_int(params.pop("n_timesteps"), "n_timesteps", where)
    n_envs = _positive_int(params.pop("n_envs", 1), "n_envs", where)

    normalize = params.pop("normalize", False)
    normalize_kwargs: dict[str, Any] = {}
    if isinstance(normalize, str):
        normalize = parse_value(normalize, "normalize", where)
    if isinstance(normalize, dict):
        normalize_kwargs, normalize = dict(normalize), True
    if not isinstance(normalize, bool):
        raise ConfigError(f"{where}: normalize must be true/false or a dict, got {normalize!r}")
    unknown = set(normalize_kwargs) - set(_VECNORMALIZE_KEYS)
    if unknown:
        raise ConfigError(
            f"{where}: unknown VecNormalize option(s) {sorted(unknown)} in normalize; "
            f"use {list(_VECNORMALIZE_KEYS)}"
        )
    if normalize and "gamma" in params:  # rl-zoo3: the discount of PPO
        normalize_kwargs["gamma"] = params["gamma"]

    wrapper, wrapper_kwargs = wrapper_spec(params.pop("env_wrapper", None), where)
    if wrapper not in (None, RESIDUAL_WRAPPER):
        raise ConfigError(
            f"{where}: env_wrapper {wrapper!r} is not supported; the only one is "
            f"{RESIDUAL_WRAPPER!r} (or leave it out)"
        )
    _check_wrapper_kwargs(wrapper_kwargs, where)
    env_kwargs = params.pop("env_kwargs", {}) or {}
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"{where}: env_kwargs must be a mapping, got {env_kwargs!r}")
    if "grasps" in env_kwargs:
        raise ConfigError(f"{where}: env_kwargs must not set grasps; pass --grasps instead")

    params.setdefault("policy", "MlpPolicy")
    for key in _SCHEDULED:
        if key in params:
            params[key] = _schedule(params[key], key, where)
    if isinstance(params.get("policy_kwargs"), str):
        params["policy_kwargs"] = parse_value(params["policy_kwargs"], "policy_kwargs", where)
    if "policy_kwargs" in params and not isinstance(params["policy_kwargs"], dict):
        raise ConfigError(f"{where}: policy_kwargs must be a dict, got {params['policy_kwargs']!r}")

    accepted = set(inspect.signature(PPO.__init__).parameters) - {"self", *_RESERVED}
    unknown = sorted(set(params) - accepted)
    if unknown:
        raise ConfigError(
            f"{where}: unknown PPO hyperparameter(s) {unknown}; see stable_baselines3.PPO "
            "for the accepted keywords"
        )
    batch = params.get("batch_size", 64)
    n_steps = params.get("n_steps", 2048)
    if not isinstance(batch, int) or not isinstance(n_steps, int) or batch < 2 or n_steps < 1:
        raise ConfigError(f"{where}: n_steps and batch_size must be positive integers")
    if (n_steps * n_envs) % batch:
        raise ConfigError(
            f"{where}: n_steps * n_envs = {n_steps * n_envs} is not a multiple of batch_size "
            f"{batch}; SB3 would truncate a minibatch. Pick a batch_size that divides it"
        )
    return Hyperparams(
        env_id=env_id,
        n_timesteps=n_timesteps,
        n_envs=n_envs,
        normalize=normalize,
        normalize_kwargs=normalize_kwargs,
        env_kwargs=dict(env_kwargs),
        ppo_kwargs=params,
        raw=raw,
        residual=wrapper is not None,
        residual_kwargs=wrapper_kwargs,
    )


def wrapper_spec(value: Any, where: str = "hyperparameters") -> tuple[str | None, dict]:
    """An rl-zoo3 ``env_wrapper`` value as ``(class path or None, keyword arguments)``.

    rl-zoo3 accepts a class path, ``{path: {kwargs}}``, or a list of those; here the list
    may hold one wrapper only.

    Raises:
        ConfigError: Another form, or more than one wrapper.
    """
    if isinstance(value, list):
        if len(value) > 1:
            raise ConfigError(f"{where}: env_wrapper lists {len(value)} wrappers; give one")
        value = value[0] if value else None
    if value is None or isinstance(value, str):
        return value, {}
    if isinstance(value, dict) and len(value) == 1:
        ((name, kwargs),) = value.items()
        kwargs = {} if kwargs is None else kwargs
        if isinstance(name, str) and isinstance(kwargs, dict):
            return name, dict(kwargs)
    raise ConfigError(
        f"{where}: env_wrapper {value!r}: use a class path or {{path: {{keyword: value}}}}"
    )


def _check_wrapper_kwargs(kwargs: dict, where: str) -> None:
    from semgrasp_env.controllers import ACTIONS

    unknown = sorted(set(kwargs) - set(_WRAPPER_KEYS))
    if unknown:
        raise ConfigError(
            f"{where}: unknown env_wrapper option(s) {unknown}; use {list(_WRAPPER_KEYS)}"
        )
    if kwargs.get("action", "joints") not in ACTIONS:
        raise ConfigError(
            f"{where}: env_wrapper action {kwargs['action']!r}: use one of {list(ACTIONS)}"
        )
    # The bounds of ScriptedGrasp(squeeze=) and DigitAction(squeeze_range=), told here as
    # ConfigErrors before any env is built.
    squeeze = kwargs.get("squeeze", 0.0)
    if not _is_number(squeeze) or not 0 <= squeeze <= 2:
        raise ConfigError(f"{where}: env_wrapper squeeze must be in [0, 2], got {squeeze!r}")
    squeeze_range = kwargs.get("squeeze_range", 1.0)
    if not _is_number(squeeze_range) or not squeeze_range > 0:
        raise ConfigError(
            f"{where}: env_wrapper squeeze_range must be positive, got {squeeze_range!r}"
        )


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _positive_int(value: Any, key: str, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 1:
        raise ConfigError(f"{where}: {key} must be a positive number, got {value!r}")
    if int(value) != value:
        raise ConfigError(f"{where}: {key} must be a whole number, got {value!r}")
    return int(value)


def _schedule(value: Any, key: str, where: str):
    if isinstance(value, str):
        try:  # YAML 1.1 reads 1e-4 (no dot) as a string; rl-zoo3 files write !!float 1e-4
            return float(value)
        except ValueError:
            pass
        kind, _, number = value.partition("_")
        if kind != "lin":
            raise ConfigError(f"{where}: {key} {value!r}: use a number or 'lin_<initial>'")
        try:
            return LinearSchedule(float(number))
        except ValueError as exc:
            raise ConfigError(f"{where}: {key} {value!r}: '{number}' is not a number") from exc
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: {key} must be a number or 'lin_<initial>', got {value!r}")
    return float(value)


def parse_value(text: str, key: str = "value", where: str = "hyperparameters") -> Any:
    """Evaluate an rl-zoo3 Python-expression value safely.

    Accepted: literals (numbers, strings, True/False/None, lists, tuples, dicts),
    ``dict(key=value, ...)`` and ``nn.<Name>`` (an attribute of :mod:`torch.nn`, e.g.
    ``nn.ReLU``). Anything else (names, other calls, operators but unary minus) is refused.

    Raises:
        ConfigError: The text is not such an expression.
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ConfigError(f"{where}: {key} {text!r} is not a Python expression: {exc}") from exc
    return _evaluate(tree.body, key, where, text)


def _evaluate(node: ast.AST, key: str, where: str, text: str) -> Any:
    def ev(n):
        return _evaluate(n, key, where, text)

    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        value = ev(node.operand)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.List):
        return [ev(e) for e in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(ev(e) for e in node.elts)
    if isinstance(node, ast.Dict) and None not in node.keys:
        return {ev(k): ev(v) for k, v in zip(node.keys, node.values, strict=True)}
    if (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id == "dict"
        and not node.args
        and all(kw.arg is not None for kw in node.keywords)
    ):
        return {kw.arg: ev(kw.value) for kw in node.keywords}
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        if node.value.id == "nn":
            from torch import nn

            if hasattr(nn, node.attr) and not node.attr.startswith("_"):
                return getattr(nn, node.attr)
            raise ConfigError(f"{where}: {key}: torch.nn has no {node.attr!r}")
    raise ConfigError(
        f"{where}: {key} {text!r}: only literals, dict(...) and nn.<Name> are allowed, "
        f"not {ast.unparse(node)!r}"
    )
