"""Loading a trained lift policy: :func:`load` -> :class:`LoadedPolicy`.

``load("mano")`` / ``load("shadow")`` give the policies shipped in this package
(``policies/mano``, ``policies/shadow``); any other argument is a path:

- a run folder (``semgrasp-env train --out DIR``) or a shipped policy's folder: its
  ``model.zip``, else ``best_model.zip`` (the ``DIR/best`` folder);
- a model ``.zip``: a checkpoint ``rl_model_<N>_steps.zip`` takes its statistics from
  ``rl_model_vecnormalize_<N>_steps.pkl`` beside it, any other zip from
  ``vecnormalize.pkl`` beside it, else (rl-zoo3's layout, ``ENV.zip`` + ``ENV/``) from
  ``<stem>/vecnormalize.pkl``.

The metadata (``policy.json``: hand, env id, env kwargs) is looked for in the model's
folder and its parent; without it (e.g. a model trained by rl-zoo3) the hand is told by
the action size (MANO 51, Shadow 24). Model and statistics files are pickles (SB3's format):
load only files you trust.
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from semgrasp_env.policies import layout
from semgrasp_env.policies.environment import HAND_ENV_IDS
from semgrasp_env.policies.errors import ConfigError, PolicyFileError
from semgrasp_env.policies.hyperparams import RESIDUAL_WRAPPER, wrapper_spec

from semgrasp_env.envs.observation import OBSERVATION_KWARGS

__all__ = ["SHIPPED", "LoadedPolicy", "load", "shipped_dir"]

#: Names of the policies shipped with the package.
SHIPPED = ("mano", "shadow")


def shipped_dir(name: str) -> Path:
    """Folder of the shipped policy ``name`` ("mano" or "shadow")."""
    return Path(__file__).resolve().parent / name


class LoadedPolicy:
    """A trained PPO lift policy with its observation normalisation, SB3-style.

    Attributes:
        model: The ``stable_baselines3.PPO`` model.
        hand: "mano" or "shadow" (None when no metadata was found).
        env_id: The Gymnasium id the policy was trained on (None without metadata).
        env_kwargs: The env keyword arguments it was trained with (besides the grasps).
        metadata: The contents of ``policy.json`` (empty without it).
        model_path: The model file loaded.
        vecnormalize_path: The statistics file loaded, or None.
    """

    def __init__(
        self,
        model,
        vec_normalize,
        metadata: dict[str, Any],
        model_path: Path,
        vecnormalize_path: Path | None,
    ) -> None:
        self.model = model
        self._vec_normalize = vec_normalize
        self.metadata = metadata
        self.hand: str | None = metadata.get("hand")
        self.env_id: str | None = metadata.get("env_id")
        self.env_kwargs: dict[str, Any] = dict(metadata.get("env_kwargs") or {})
        self.model_path = model_path
        self.vecnormalize_path = vecnormalize_path
        self._obs_size = int(model.observation_space.shape[0])
        # Trained as residuals on the scripted baseline: add the baseline back, with the
        # squeeze it was trained with (v0 envs had no press and ScriptedGrasp squeezed 0.3).
        # A policy with the digit action (DigitAction) outputs 6 + 5 numbers; predict
        # expands them to the env's residual before adding the baseline.
        self._scripted = None
        self._digits = None
        if metadata.get("env_wrapper") == RESIDUAL_WRAPPER:
            from semgrasp_env.controllers import DigitAction, ScriptedGrasp
            from semgrasp_env.envs.hands import lift_hand

            if self.hand is None:
                raise PolicyFileError(
                    f'{model_path}: a residual policy needs its hand; add "hand" '
                    '("mano" or "shadow") to its policy.json'
                )
            wrapper_kwargs = dict(metadata.get("env_wrapper_kwargs") or {})
            default = 0.3 if self.trained_on_v0 else 0.0
            squeeze = metadata.get("scripted_squeeze", wrapper_kwargs.get("squeeze", default))
            self._scripted = ScriptedGrasp.for_hand(self.hand, squeeze=float(squeeze))
            if wrapper_kwargs.get("action", "joints") == "digits":
                self._digits = DigitAction(
                    lift_hand(self.hand), float(wrapper_kwargs.get("squeeze_range", 1.0))
                )
                if tuple(model.action_space.shape) != self._digits.shape:
                    raise PolicyFileError(
                        f"{model_path}: trained with the digit action (6 + 5 numbers), but "
                        f"the model's action has shape {model.action_space.shape}; its "
                        "policy.json or config.yml belongs to another run"
                    )

    @property
    def trained_on_v0(self) -> bool:
        """Trained in a ``-v0`` env (short fingertips, soft servos, no press): it runs in
        the ``-v1`` envs (same spaces) but was not trained under their dynamics."""
        return bool(self.env_id and self.env_id.endswith("-v0"))

    def __repr__(self) -> str:
        return f"LoadedPolicy(hand={self.hand!r}, model={str(self.model_path)!r})"

    @property
    def name(self) -> str:
        """A short label: the shipped name, else the model path."""
        for shipped in SHIPPED:
            if self.model_path.parent == shipped_dir(shipped):
                return shipped
        return str(self.model_path)

    def normalize(self, observation: NDArray) -> NDArray[np.float32]:
        """Apply the saved VecNormalize statistics (identity when there are none)."""
        obs = np.asarray(observation, dtype=np.float64)
        if self._vec_normalize is None:
            return obs.astype(np.float32)
        return self._vec_normalize.normalize_obs(obs)

    def predict(
        self,
        observation: NDArray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        """SB3's ``predict``: ``(action, state)`` for one observation or a batch.

        Args:
            observation: Raw env observation (obs_dim,) or (n, obs_dim); the saved
                normalisation is applied here.
            state: Unused (the policy is not recurrent); returned as is.
            episode_start: Unused.
            deterministic: The mean action (True) or a sample of the policy.

        Raises:
            PolicyFileError: The observation does not have the policy's size (the policy
                was trained for another hand or env version).
        """
        obs = np.asarray(observation)
        if obs.shape[-1:] != (self._obs_size,) or obs.ndim > 2:
            raise PolicyFileError(
                f"observation of shape {obs.shape} does not fit this policy, which expects "
                f"({self._obs_size},) or (n, {self._obs_size}) (trained on {self.env_id}); "
                "use the policy of the env's hand"
            )
        action, _ = self.model.predict(
            self.normalize(obs), state=None, episode_start=None, deterministic=deterministic
        )
        if self._digits is not None:
            action = self._digits(obs, action)
        if self._scripted is not None:
            action = np.clip(self._scripted(obs) + action, -1.0, 1.0).astype(np.float32)
        return action, state

    def __call__(self, observation: NDArray) -> NDArray[np.float32]:
        """The deterministic action for an observation (like ``ScriptedGrasp``)."""
        return self.predict(observation, deterministic=True)[0]

    def check_env(self, env) -> None:
        """Raise :class:`PolicyFileError` unless ``env``'s spaces are the policy's."""
        obs, act = env.observation_space.shape, env.action_space.shape
        want_obs, want_act = self.model.observation_space.shape, self.model.action_space.shape
        if self._digits is not None:  # the digit action stands for the env's whole one
            want_act = (self._digits.nu,)
        if obs != want_obs or act != want_act:
            env_name = getattr(getattr(env, "spec", None), "id", type(env).__name__)
            observed = {k: v for k, v in self.env_kwargs.items() if k in OBSERVATION_KWARGS}
            hint = (
                f"; it was trained with {observed}: make the env with these keyword arguments "
                f"(gym.make(..., **kwargs), or score_grasps(..., env_kwargs=...))"
                if observed and obs != want_obs
                else ""
            )
            raise PolicyFileError(
                f"policy {self.name} (trained on {self.env_id}, obs {want_obs}, action "
                f"{want_act}) does not fit {env_name} (obs {obs}, action {act}){hint}"
            )


def load(name_or_path: str | os.PathLike) -> LoadedPolicy:
    """Load a lift policy: a shipped name ("mano", "shadow") or a path.

    Raises:
        PolicyFileError: The files are not there (for a shipped name: not trained and
            shipped yet) or cannot be read; the message names the file and the fix.
    """
    from stable_baselines3 import PPO

    text = os.fspath(name_or_path)
    if text in SHIPPED:
        folder = shipped_dir(text)
        if not (folder / layout.MODEL).is_file():
            raise PolicyFileError(
                f"the shipped {text!r} policy is not there ({folder / layout.MODEL} is "
                f"missing): it has not been trained and shipped yet. Train one with "
                f"`semgrasp-env train --hand {text} --grasps FILE --out DIR` and load it "
                "with policies.load(DIR)"
            )
        path = folder / layout.MODEL
    else:
        path = _model_file(Path(text))
    files = layout.policy_files(path)
    stats_path = files.stats
    if not stats_path.is_file() and files.zoo_stats.is_file():
        stats_path = files.zoo_stats
    metadata = _metadata(files)
    if not stats_path.is_file():
        if metadata.get("normalize", True):
            raise PolicyFileError(
                f"the VecNormalize statistics of {path} are missing (looked for "
                f"{stats_path}); a policy trained with normalisation acts wrongly without "
                "them. Copy them beside the model"
            )
        stats_path, vec_normalize = None, None
    else:
        vec_normalize = _read_stats(stats_path)
    try:
        model = PPO.load(path, device="cpu")
    except Exception as exc:  # SB3 raises many kinds (zip, pickle, key errors)
        raise PolicyFileError(f"cannot read the PPO model {path}: {exc}") from exc
    if vec_normalize is not None:
        shape = np.shape(vec_normalize.obs_rms.mean)
        if shape != model.observation_space.shape:
            raise PolicyFileError(
                f"statistics {stats_path} (obs {shape}) do not belong to model {path} "
                f"(obs {model.observation_space.shape})"
            )
    known = {i.rsplit("-v", 1)[0] for i in HAND_ENV_IDS.values()}
    recorded = metadata.get("env_id")
    if recorded is not None and str(recorded).rsplit("-v", 1)[0] not in known:
        raise PolicyFileError(f"{path}: unknown env id {recorded!r} in policy.json")
    if "env_wrapper" not in metadata:  # rl-zoo3 writes its hyperparameters in ENV/config.yml
        wrapper, wrapper_kwargs = _zoo_env_wrapper(files.zoo_config)
        metadata = {**metadata, "env_wrapper": wrapper, "env_wrapper_kwargs": wrapper_kwargs}
    if "hand" not in metadata:  # e.g. a model trained by rl-zoo3: tell by the action size
        hand = _hand_by_action_size(int(model.action_space.shape[0]))
        if hand is not None:
            metadata = {**metadata, "hand": hand, "env_id": HAND_ENV_IDS[hand]}
    return LoadedPolicy(model, vec_normalize, metadata, path, stats_path)


def _hand_by_action_size(n: int) -> str | None:
    from semgrasp_env.mano.constants import NQ as MANO_NU  # one actuator per DoF
    from semgrasp_env.shadow.constants import NU as SHADOW_NU

    return {MANO_NU: "mano", SHADOW_NU: "shadow"}.get(n)


def _model_file(path: Path) -> Path:
    if path.is_dir():
        for candidate in (path / layout.MODEL, path / layout.BEST_MODEL):
            if candidate.is_file():
                return candidate
        raise PolicyFileError(
            f"{path} holds no policy ({layout.MODEL} or {layout.BEST_MODEL}); pass a run "
            "folder of `semgrasp-env train`, a model .zip, or 'mano' / 'shadow'"
        )
    if not path.exists():
        raise PolicyFileError(
            f"policy {path} does not exist; pass a run folder of `semgrasp-env train`, a "
            "model .zip, or 'mano' / 'shadow'"
        )
    if path.suffix != ".zip":
        raise PolicyFileError(f"{path} is not a policy: an SB3 model is a .zip file")
    return path


def _metadata(files: layout.PolicyFiles) -> dict[str, Any]:
    candidate = files.metadata_file()
    if candidate is None:
        return {}
    try:
        return json.loads(candidate.read_text())
    except ValueError as exc:
        raise PolicyFileError(f"{candidate} is not valid JSON: {exc}") from exc


def _zoo_env_wrapper(config: Path) -> tuple[str | None, dict]:
    """The ``env_wrapper`` of an rl-zoo3 run (its ``config.yml``: an OrderedDict of pairs),
    as ``(class path or None, keyword arguments)``."""
    import yaml

    if not config.is_file():
        return None, {}

    class Loader(yaml.SafeLoader):
        pass

    def pairs(loader, node):
        return dict(loader.construct_sequence(node.value[0], deep=True))

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", pairs)
    try:
        table = yaml.load(config.read_text(), Loader=Loader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise PolicyFileError(f"cannot read rl-zoo3's {config}: {exc}") from exc
    wrapper = table.get("env_wrapper") if isinstance(table, dict) else None
    try:
        return wrapper_spec(wrapper, str(config))
    except ConfigError as exc:
        raise PolicyFileError(f"rl-zoo3's {config}: {exc}") from exc


def _read_stats(path: Path):
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        with open(path, "rb") as f:
            stats = pickle.load(f)
    except Exception as exc:
        raise PolicyFileError(f"cannot read the VecNormalize statistics {path}: {exc}") from exc
    if not isinstance(stats, VecNormalize):
        raise PolicyFileError(f"{path} holds a {type(stats).__name__}, not VecNormalize stats")
    stats.training = False
    return stats
