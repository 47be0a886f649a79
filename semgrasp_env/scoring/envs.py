"""The lift environment of each hand, as scoring makes them.

The ids come from :data:`semgrasp_env.envs.ENV_IDS` (the newest version of each hand's
``SemGrasp/<Name>Lift-vN``), so a version bump of the environments needs no change here;
adding a hand to scoring is one line in :data:`_HAND_ENV_NAMES`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym

from semgrasp_env.errors import ConfigError
from semgrasp_env.grasp import ReferenceGrasp

__all__ = ["HAND_ENV_IDS", "make_env", "resolve_hands"]

#: Name (without namespace and version) of the lift environment of each hand.
_HAND_ENV_NAMES = {"mano": "MANOLift", "shadow": "ShadowLift"}


def _newest_id(name: str) -> str:
    from semgrasp_env.envs import ENV_IDS

    versions = []
    for env_id in ENV_IDS:
        base, _, version = env_id.rpartition("-v")
        if base.rpartition("/")[2] == name and version.isdigit():
            versions.append((int(version), env_id))
    return max(versions)[1] if versions else f"SemGrasp/{name}-v0"


#: Gymnasium id of the lift environment of each hand.
HAND_ENV_IDS = {hand: _newest_id(name) for hand, name in _HAND_ENV_NAMES.items()}


def resolve_hands(hand: str | Sequence[str]) -> tuple[str, ...]:
    """``"mano"``, ``"shadow"``, ``"both"`` or a sequence of hands -> the hands to score.

    Raises:
        ConfigError: An unknown hand, or one whose environment is not registered (yet).
    """
    if isinstance(hand, str):
        hands = tuple(HAND_ENV_IDS) if hand == "both" else (hand,)
    else:
        hands = tuple(dict.fromkeys(hand))
    if not hands:
        raise ConfigError("no hand to score: pass mano, shadow or both")
    import semgrasp_env.envs  # noqa: F401  (registers the ids)

    for h in hands:
        if h not in HAND_ENV_IDS:
            raise ConfigError(f"unknown hand {h!r}; choose from {(*HAND_ENV_IDS, 'both')}")
        if HAND_ENV_IDS[h] not in gym.registry:
            raise ConfigError(
                f"the {h} lift environment ({HAND_ENV_IDS[h]}) is not available in this "
                "version of semgrasp-env yet; score --hand mano"
            )
    return hands


def make_env(
    hand: str,
    grasps: Sequence[ReferenceGrasp],
    *,
    protocol: str = "semgrasp",
    env_kwargs: Mapping[str, Any] | None = None,
    **kwargs: Any,
) -> gym.Env:
    """Make the lift environment of ``hand`` over ``grasps`` (no env checker: it is tested)."""
    return gym.make(
        HAND_ENV_IDS[hand],
        disable_env_checker=True,
        grasps=list(grasps),
        protocol=protocol,
        **dict(env_kwargs or {}),
        **kwargs,
    )
