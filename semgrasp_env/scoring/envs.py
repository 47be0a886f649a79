"""The lift environment of each hand, as scoring makes them.

Adding a hand to scoring is one line in :data:`HAND_ENV_IDS`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym

from semgrasp_env.errors import ConfigError
from semgrasp_env.grasp import ReferenceGrasp

__all__ = ["HAND_ENV_IDS", "make_env", "resolve_hands"]

#: Gymnasium id of the lift environment of each hand.
HAND_ENV_IDS = {
    "mano": "SemGrasp/MANOLift-v0",
    "shadow": "SemGrasp/ShadowLift-v0",
}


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
