"""One scored episode: a policy takes a reference grasp in a lift env and lifts."""

from __future__ import annotations

import time
from typing import NamedTuple

__all__ = ["EpisodeResult", "run_episode"]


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
    """

    success: bool
    failure: str | None
    lift_m: float
    max_slide_m: float
    reference_residual_m: float
    formation_error_m: float
    steps: int
    seconds: float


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
    steps = 0
    info: dict = {}
    terminated = truncated = False
    while not (terminated or truncated):
        action, _ = policy.predict(obs, deterministic=deterministic)
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
    failure = info.get("failure")
    if truncated and not terminated:  # the TimeLimit safety net cut the protocol short
        failure = "timed out"
    success = bool(info.get("is_success", False)) and terminated
    return EpisodeResult(
        success=success,
        failure=None if success else (failure or "not lifted"),
        lift_m=float(info.get("lift_m", 0.0)),
        max_slide_m=float(info.get("max_slide_m", 0.0)),
        reference_residual_m=float(reset_info.get("reference_residual_m", float("nan"))),
        formation_error_m=float(info.get("formation_error_m", float("nan"))),
        steps=steps,
        seconds=time.perf_counter() - start,
    )
