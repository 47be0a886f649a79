"""One scored episode: a policy takes a reference grasp in a lift env and lifts.

Besides the verdict, an episode says when and how a lift failed, from what the env
already gives every step: the phase in ``info["phase"]``, and the observation's
``contacts`` slice (1 where a link of the hand touches the object), read at the release
and at the end, grouped by digit (:func:`digit_of`).
"""

from __future__ import annotations

import time
from functools import lru_cache
from typing import NamedTuple

import numpy as np

__all__ = ["DIGITS", "EpisodeResult", "digit_of", "run_episode"]

#: Digits a hand link can belong to, in the order reasons list them.
DIGITS = ("thumb", "index", "middle", "ring", "pinky", "palm")

# Link-name fragments of each digit: MANO joint names, Shadow hand body names.
_DIGIT_KEYS = (
    ("thumb", ("thumb", ":th")),
    ("index", ("index", ":ff")),
    ("middle", ("middle", ":mf")),
    ("ring", ("ring", ":rf")),
    ("pinky", ("pinky", "little", ":lf")),
    ("palm", ("palm", "wrist")),
)


def digit_of(link: str) -> str:
    """The digit of a hand link body (``"index2"``, ``"robot0:ffdistal"`` -> "index")."""
    name = link.lower()
    for digit, keys in _DIGIT_KEYS:
        if any(k in name for k in keys):
            return digit
    return "palm"


@lru_cache(maxsize=16)
def _digit_groups(links: tuple[str, ...]) -> tuple[tuple[str, tuple[int, ...]], ...]:
    groups = {d: [] for d in DIGITS}
    for i, link in enumerate(links):
        groups[digit_of(link)].append(i)
    return tuple((d, tuple(ix)) for d, ix in groups.items() if ix)


def _touching(contacts, groups) -> list[str]:
    return [d for d, ix in groups if any(contacts[i] > 0.5 for i in ix)]


class EpisodeResult(NamedTuple):
    """Outcome of one lift episode.

    Attributes:
        success: The environment's verdict (held, slid <= the threshold).
        failure: None, or the failure reason ("slid", "dropped", "unstable", ...; "timed
            out" if the TimeLimit wrapper ended an episode its protocol did not).
        lift_m: Rise of the object since its release (m).
        max_slide_m: Largest object displacement in the wrist frame since release (m).
        reference_residual_m: Largest keypoint error of the hand at the reference (m).
        formation_error_m: Mean distance of the hand's keypoints from the reference's when
            the close ends (m): did the hand take the grasp it was given? (NaN if the
            episode ended before the release.)
        steps: Environment steps taken.
        seconds: Wall time of the episode (s).
        failure_phase: Phase of the protocol when a failed episode ended ("lift",
            "hold", ...), None on success.
        failure_s: When a failed episode ended, seconds after the object's release
            (None on success or if it ended before the release).
        contacts_at_release: Digits touching the object right after its release (None if
            the episode ended before it or the env does not report contacts).
        contacts_lost: Of those, the digits that no longer touched it at the end of a
            failed episode (None on success, or when unknown: an unstable simulation).
    """

    success: bool
    failure: str | None
    lift_m: float
    max_slide_m: float
    reference_residual_m: float
    formation_error_m: float
    steps: int
    seconds: float
    failure_phase: str | None = None
    failure_s: float | None = None
    contacts_at_release: tuple[str, ...] | None = None
    contacts_lost: tuple[str, ...] | None = None


def run_episode(env, policy, grasp_index: int, seed: int, *, deterministic: bool = True):
    """Run grasp ``grasp_index`` of ``env`` to the end with ``policy``.

    Args:
        env: A lift environment (possibly wrapped); it ends itself at the end of its
            protocol or on failure.
        policy: Anything with SB3's ``predict(obs, deterministic=...)``.
        grasp_index: Which of the environment's grasps.
        seed: Seed of ``env.reset``.
        deterministic: Passed to ``policy.predict``.

    Returns:
        The :class:`EpisodeResult`.
    """
    start = time.perf_counter()
    obs, reset_info = env.reset(seed=seed, options={"grasp_index": grasp_index})
    base = env.unwrapped
    try:
        contacts = base.layout["contacts"]
        groups = _digit_groups(tuple(base.hand.link_bodies))
        holding = frozenset(base.protocol.phases[:2])  # approach, close: not released yet
        dt = float(base.dt)
    except (AttributeError, KeyError, TypeError):  # another env: no details
        contacts = groups = None
        holding, dt = None, float("nan")
    steps = 0
    released_at = None
    at_release = None
    info: dict = {}
    terminated = truncated = False
    while not (terminated or truncated):
        action, _ = policy.predict(obs, deterministic=deterministic)
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        if released_at is None and holding is not None and info.get("phase") not in holding:
            released_at = steps
            if contacts is not None:
                at_release = _touching(obs[contacts], groups)
    failure = info.get("failure")
    if truncated and not terminated:  # the TimeLimit safety net cut the protocol short
        failure = "timed out"
    success = bool(info.get("is_success", False)) and terminated
    failure = None if success else (failure or "not lifted")
    phase = failure_s = lost = None
    if not success:
        phase = info.get("phase")
        if released_at is not None:
            failure_s = (steps - released_at + 1) * dt
        if at_release is not None and failure != "unstable" and np.any(obs):
            now = set(_touching(obs[contacts], groups))
            lost = tuple(d for d in at_release if d not in now)
    return EpisodeResult(
        success=success,
        failure=failure,
        lift_m=float(info.get("lift_m", 0.0)),
        max_slide_m=float(info.get("max_slide_m", 0.0)),
        reference_residual_m=float(reset_info.get("reference_residual_m", float("nan"))),
        formation_error_m=float(info.get("formation_error_m", float("nan"))),
        steps=steps,
        seconds=time.perf_counter() - start,
        failure_phase=phase,
        failure_s=failure_s,
        contacts_at_release=None if at_release is None else tuple(at_release),
        contacts_lost=lost,
    )
