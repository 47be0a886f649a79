"""Which controller drives the hand while grasps are scored, and loading it.

``--policy`` takes:

- ``scripted``: :class:`semgrasp_env.controllers.ScriptedGrasp`, the no-learning baseline,
  for any hand;
- ``mano`` / ``shadow``: the PPO policy shipped for that hand, in ``policies/<hand>/``
  (``model.zip`` and the ``vecnormalize.pkl`` statistics beside it);
- ``trained``: the shipped policy of each hand scored (handy with ``--hand both``);
- a path: a stable-baselines3 PPO ``.zip`` (or a folder holding one), with the
  ``vecnormalize.pkl`` observation statistics beside it when it was trained with
  ``VecNormalize``;
- a ``.pt`` file: a variant selector (:mod:`semgrasp_env.policies.selector`,
  ``semgrasp-env distil``), which picks one scripted variant per episode.

:func:`resolve_policy` checks the choice up front (in the main process, so a bad choice
fails before any work); :func:`load_policy` builds the controller for one environment
(inside each worker).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, NamedTuple, Protocol

from numpy.typing import NDArray

from semgrasp_env.errors import AssetError, ConfigError

__all__ = [
    "BEATS_SCRIPTED_BY",
    "POLICY_NAMES",
    "VECNORMALIZE_NAME",
    "Policy",
    "PolicySource",
    "best_policy",
    "check_policy",
    "load_policy",
    "policy_hand",
    "resolve_policy",
    "shipped_policy_dir",
]

#: Names ``--policy`` understands besides a path.
POLICY_NAMES = ("scripted", "mano", "shadow", "trained")
#: File name of the VecNormalize statistics saved beside a model.
VECNORMALIZE_NAME = "vecnormalize.pkl"
_MODEL_NAMES = ("model.zip", "best_model.zip")


class Policy(Protocol):
    """What drives an episode: SB3's ``predict`` signature."""

    def predict(
        self,
        observation: NDArray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray, Any]: ...


class PolicySource(NamedTuple):
    """A resolved policy choice for one hand.

    Attributes:
        kind: "scripted", "sb3" or "selector".
        model: The model ``.zip`` or selector ``.pt`` (None for scripted).
        vecnormalize: The observation statistics beside it, or None.
    """

    kind: str
    model: Path | None = None
    vecnormalize: Path | None = None


def shipped_policy_dir(hand: str) -> Path:
    """Folder of the policy shipped for ``hand`` ("mano", "shadow"): ``policies/<hand>/``."""
    from semgrasp_env import policies

    return Path(policies.__file__).resolve().parent / hand


def _from_path(path: Path, what: str) -> PolicySource:
    if path.is_dir():
        for name in _MODEL_NAMES:
            if (path / name).is_file():
                path = path / name
                break
        else:
            zips = sorted(path.glob("*.zip"))
            if len(zips) != 1:
                found = ", ".join(z.name for z in zips) or "none"
                raise AssetError(
                    f"{what}: folder {path} holds no single model .zip (found: {found}); "
                    "pass the .zip itself"
                )
            path = zips[0]
    if not path.is_file():
        raise AssetError(f"{what}: {path} not found; pass a stable-baselines3 PPO .zip")
    if path.suffix == ".pt":
        return PolicySource("selector", path)
    if path.suffix != ".zip":
        raise AssetError(
            f"{what}: {path} is not a .zip; pass a stable-baselines3 PPO .zip or a variant "
            "selector .pt"
        )
    stats = path.parent / VECNORMALIZE_NAME
    return PolicySource("sb3", path, stats if stats.is_file() else None)


#: Members every stable-baselines3 model .zip holds.
_SB3_MEMBERS = ("data", "policy.pth")


def check_policy(source: PolicySource, what: str = "policy") -> None:
    """Check that the model .zip of ``source`` can be read, before any work (the workers
    load it once per object; a bad file found there would be an error line per grasp):
    not a zip, truncated or corrupt (every member's checksum is checked), or not a
    stable-baselines3 model (no ``data`` / ``policy.pth``). Cheap: no torch import.

    Raises:
        AssetError: The file cannot be used; the message names it, what is wrong and the fix.
    """
    if source.kind == "selector":
        _read_selector(source, what)
        return
    if source.kind != "sb3" or source.model is None:
        return
    path = source.model
    import json
    import zipfile
    import zlib

    fix = "pass a stable-baselines3 PPO .zip (model.save(...)) or --policy scripted"
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            missing = [m for m in _SB3_MEMBERS if m not in names]
            if missing:
                raise AssetError(
                    f"{what}: {path} is a zip but not a stable-baselines3 model (no "
                    f"{', '.join(missing)} inside); {fix}"
                )
            bad = zf.testzip()
            if bad is not None:
                raise AssetError(f"{what}: {path} is corrupt ({bad!r} fails its checksum); {fix}")
            json.loads(zf.read("data"))
    except AssetError:
        raise
    except OSError as exc:
        raise AssetError(f"{what}: cannot read {path} ({exc.strerror or exc}); {fix}") from None
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, NotImplementedError) as exc:
        raise AssetError(
            f"{what}: {path} is not a readable model .zip (truncated or corrupt: "
            f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); {fix}"
        ) from None


def _read_selector(source: PolicySource, what: str):
    from semgrasp_env.policies.errors import PolicyFileError
    from semgrasp_env.policies.selector import VariantSelector

    try:
        return VariantSelector.load(source.model)
    except PolicyFileError as exc:
        raise AssetError(
            f"{what}: {exc}; pass a selector written by `semgrasp-env distil` "
            "(VariantSelector.save) or --policy scripted"
        ) from None


def resolve_policy(policy: str | os.PathLike, hand: str) -> PolicySource:
    """Resolve a ``--policy`` value for ``hand``.

    Raises:
        ConfigError: A shipped policy of another hand was asked for.
        AssetError: The shipped policy is not there (yet), or the path holds no model.
    """
    name = str(policy)
    if name == "scripted":
        return PolicySource("scripted")
    if name in ("mano", "shadow", "trained"):
        owner = hand if name == "trained" else name
        if owner != hand:
            raise ConfigError(
                f"policy {name!r} drives the {name} hand and cannot score --hand {hand}; use "
                f"--policy {hand}, --policy trained (each hand's own) or --policy scripted"
            )
        folder = shipped_policy_dir(owner)
        if not any((folder / n).is_file() for n in _MODEL_NAMES):
            raise AssetError(
                f"no trained policy is shipped for the {owner} hand yet (expected "
                f"{folder / _MODEL_NAMES[0]}); train one with `semgrasp-env train --hand "
                f"{owner}`, pass --policy PATH to a PPO .zip, or use --policy scripted"
            )
        return _from_path(folder, f"shipped {owner} policy")
    source = _from_path(Path(name).expanduser(), f"policy {name!r}")
    trained_for = policy_hand(source)
    if trained_for is not None and trained_for != hand:
        raise ConfigError(
            f"policy {name!r} was trained for the {trained_for} hand and cannot score "
            f"--hand {hand}; use --hand {trained_for}, a {hand} policy or --policy scripted"
        )
    return source


def policy_hand(source: PolicySource) -> str | None:
    """The hand a model was trained for, from its ``policy.json`` (written by ``semgrasp-env
    train``; beside the model or one folder up, as ``policies.load`` reads it) or else its
    action size (MANO 51, Shadow 24), read from the model's ``data`` member without loading
    torch; a selector's from its own file; None when it cannot be told."""
    import json
    import zipfile

    if source.kind == "selector":
        try:
            return _read_selector(source, "policy").hand
        except AssetError:
            return None  # check_policy names what is wrong with the file
    if source.kind != "sb3" or source.model is None:
        return None
    from semgrasp_env.policies import layout

    meta = layout.policy_files(source.model).metadata_file()
    try:
        hand = json.loads(meta.read_text()).get("hand") if meta is not None else None
    except (OSError, ValueError, AttributeError):  # AttributeError: not a JSON object
        hand = None
    if hand in ("mano", "shadow"):
        return hand
    try:
        with zipfile.ZipFile(source.model) as zf:
            shape = json.loads(zf.read("data"))["action_space"].get("_shape")
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, AttributeError):
        return None  # check_policy names what is wrong with the file
    from semgrasp_env.mano.constants import NQ as MANO_NU
    from semgrasp_env.shadow.constants import NU as SHADOW_NU

    return {(MANO_NU,): "mano", (SHADOW_NU,): "shadow"}.get(tuple(shape or ()))


#: Held-out success margin over the scripted controller (a fraction) from which a shipped
#: policy is preferred to it.
BEATS_SCRIPTED_BY = 0.10


def best_policy(hand: str) -> str:
    """The best policy available for ``hand``: ``hand`` (its shipped PPO policy) or "scripted".

    The shipped policy counts as the better one only if its model card measured a held-out
    success at least :data:`BEATS_SCRIPTED_BY` above the scripted controller's
    (``evaluation["held-out"]`` in its ``policy.json``, written by ``policies.shipping``;
    the margin by which issue 7 defines "beats the scripted baseline"), in the environment
    ``hand`` is scored in (a card of a ``-v0`` policy measured other dynamics); otherwise,
    or without a shipped policy, it is the scripted controller.
    """
    import json

    from semgrasp_env.scoring.envs import HAND_ENV_IDS

    try:
        resolve_policy(hand, hand)
    except AssetError:
        return "scripted"
    try:
        meta = json.loads((shipped_policy_dir(hand) / "policy.json").read_text())
        heldout = meta["evaluation"]["held-out"]
        margin = heldout["policy_success_rate"] - heldout["scripted_success_rate"]
        same_env = meta.get("env_id", HAND_ENV_IDS[hand]) == HAND_ENV_IDS[hand]
        better = same_env and margin >= BEATS_SCRIPTED_BY - 1e-9
    except (OSError, ValueError, KeyError, TypeError):
        better = False
    return hand if better else "scripted"


def load_policy(source: PolicySource, env) -> Policy:
    """Build the controller of ``source`` for ``env`` (a lift env, possibly wrapped).

    Raises:
        AssetError: The model or its statistics cannot be read, or they do not fit the
            environment's observation/action spaces.
    """
    if source.kind == "scripted":
        from semgrasp_env.controllers import ScriptedGrasp

        return ScriptedGrasp(env)
    if source.kind == "selector":
        selector = _read_selector(source, f"policy {source.model}")
        want, got = len(selector.obs_mean), env.observation_space.shape
        if got != (want,):
            raise AssetError(
                f"policy {source.model}: the {selector.hand} selector expects observations "
                f"of {want} entries, the env gives {got}; use the selector of the env's hand"
            )
        return selector
    from semgrasp_env import policies
    from semgrasp_env.policies.errors import PolicyFileError

    try:
        # policies.load applies the saved statistics and, for policies trained as residuals
        # on the scripted baseline, adds the baseline back.
        loaded = policies.load(source.model)
        loaded.check_env(env)
    except PolicyFileError as exc:
        raise AssetError(str(exc)) from None
    return loaded
