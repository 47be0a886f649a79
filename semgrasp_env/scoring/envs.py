"""The lift environment of each hand, as scoring makes them.

The ids are :data:`semgrasp_env.envs.HAND_ENV_IDS` (the newest version of each hand's
``SemGrasp/<Name>Lift-vN``), so a version bump of the environments needs no change here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym

from semgrasp_env.envs import HAND_ENV_IDS
from semgrasp_env.errors import ConfigError
from semgrasp_env.grasp import ReferenceGrasp

__all__ = ["HAND_ENV_IDS", "make_env", "resolve_hands"]


def resolve_hands(hand: str | Sequence[str]) -> tuple[str, ...]:
    """``"mano"``, ``"shadow"``, ``"both"`` or a sequence of hands -> the hands to score.

    Raises:
        ConfigError: An unknown hand.
    """
    if isinstance(hand, str):
        hands = tuple(HAND_ENV_IDS) if hand == "both" else (hand,)
    else:
        hands = tuple(dict.fromkeys(hand))
    if not hands:
        raise ConfigError("no hand to score: pass mano, shadow or both")
    for h in hands:
        if h not in HAND_ENV_IDS:
            raise ConfigError(f"unknown hand {h!r}; choose from {(*HAND_ENV_IDS, 'both')}")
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
