"""Success rate of a lift policy on a grasp set, side by side with the scripted baseline.

:func:`evaluate` runs one deterministic episode per grasp (``options={"grasp_index": i}``)
and returns an :class:`EvalResult`; :func:`compare` does it for a policy and for
:class:`~semgrasp_env.controllers.ScriptedGrasp` on the same grasps and env settings;
:func:`format_comparison` prints the table; :func:`mcnemar` tests whether two policies' paired
verdicts on the same grasps differ (McNemar's exact test).
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from semgrasp_env.policies.environment import load_grasp_set, make_env
from semgrasp_env.policies.errors import ConfigError

from semgrasp_env._threads import torch_threads
from semgrasp_env.grasp import ReferenceGrasp

__all__ = [
    "Comparison",
    "EvalResult",
    "GraspOutcome",
    "PairedTest",
    "compare",
    "evaluate",
    "format_comparison",
    "mcnemar",
]


class GraspOutcome(NamedTuple):
    """One episode of an evaluation.

    Attributes:
        id: Grasp id.
        object: Object name.
        success: The lift verdict.
        failure: None on success, else the verdict's reason.
        lift_m: Object rise since release (m).
        max_slide_m: Largest object slide relative to the wrist since release (m).
        episode_return: Sum of the env's rewards.
        steps: Episode length (env steps).
    """

    id: str
    object: str
    success: bool
    failure: str | None
    lift_m: float
    max_slide_m: float
    episode_return: float
    steps: int


class EvalResult(NamedTuple):
    """Outcome of one policy on one grasp set.

    Attributes:
        policy: Label of the policy ("scripted", a shipped name, or a path).
        hand: "mano" or "shadow".
        outcomes: One :class:`GraspOutcome` per grasp, in file order.
        seconds: Wall time of the evaluation.
    """

    policy: str
    hand: str
    outcomes: tuple[GraspOutcome, ...]
    seconds: float

    @property
    def n(self) -> int:
        return len(self.outcomes)

    @property
    def successes(self) -> int:
        return sum(o.success for o in self.outcomes)

    @property
    def success_rate(self) -> float:
        return self.successes / self.n if self.n else float("nan")

    @property
    def ci95(self) -> tuple[float, float]:
        """Wilson 95 % interval of the success rate."""
        return _wilson(self.successes, self.n)

    @property
    def mean_return(self) -> float:
        return sum(o.episode_return for o in self.outcomes) / self.n if self.n else float("nan")


class Comparison(NamedTuple):
    """A policy and the scripted baseline on the same grasps.

    Attributes:
        label: Name of the grasp set (e.g. "held-out").
        policy: The policy's :class:`EvalResult`.
        scripted: ScriptedGrasp's :class:`EvalResult`.
    """

    label: str
    policy: EvalResult
    scripted: EvalResult

    @property
    def margin(self) -> float:
        """Policy minus scripted success rate (fraction)."""
        return self.policy.success_rate - self.scripted.success_rate


class PairedTest(NamedTuple):
    """McNemar's exact test of two evaluations on the same grasps (see :func:`mcnemar`).

    Attributes:
        n: Grasps compared.
        only_a: Grasps only the first lifts.
        only_b: Grasps only the second lifts.
        p_value: Two-sided exact p-value (binomial, 1/2, over the discordant pairs).
    """

    n: int
    only_a: int
    only_b: int
    p_value: float

    @property
    def margin(self) -> float:
        """First minus second success rate (fraction)."""
        return (self.only_a - self.only_b) / self.n if self.n else float("nan")


def mcnemar(a: EvalResult, b: EvalResult) -> PairedTest:
    """McNemar's exact test: do ``a`` and ``b`` lift different shares of the same grasps?

    Pairs the outcomes by grasp id; the p-value is the two-sided binomial probability of a
    split of the discordant grasps at least as uneven as the one seen.

    Raises:
        ConfigError: The two evaluations are not of the same grasps.
    """
    first = {o.id: o.success for o in a.outcomes}
    second = {o.id: o.success for o in b.outcomes}
    if first.keys() != second.keys() or len(first) != a.n:
        raise ConfigError(
            f"mcnemar needs two evaluations of the same grasps; {a.policy!r} has {a.n}, "
            f"{b.policy!r} {b.n}, {len(first.keys() & second.keys())} in common"
        )
    only_a = sum(first[k] and not second[k] for k in first)
    only_b = sum(second[k] and not first[k] for k in first)
    m = only_a + only_b
    tail = sum(math.comb(m, k) for k in range(min(only_a, only_b) + 1)) / 2.0**m if m else 1.0
    return PairedTest(len(first), only_a, only_b, min(1.0, 2.0 * tail))


def evaluate(
    policy,
    grasps: str | os.PathLike | Sequence[ReferenceGrasp],
    *,
    hand: str | None = None,
    fits: str | os.PathLike | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    seed: int = 0,
    progress: bool = False,
) -> EvalResult:
    """Run ``policy`` once per grasp, deterministically, and collect the verdicts.

    Args:
        policy: A :class:`~policies.loading.LoadedPolicy`, "scripted" (the
            :class:`~semgrasp_env.controllers.ScriptedGrasp` baseline), or any object
            with SB3's ``predict(obs, deterministic=True)``.
        grasps: Grasp file or list.
        hand: "mano" or "shadow"; default: the loaded policy's hand.
        fits: Shadow only: retargeting fits of the grasps.
        env_kwargs: Env keyword arguments; default: those the policy was trained with.
        seed: Reset seed of the first episode (episode i uses ``seed + i``).
        progress: Show a tqdm bar.

    Returns:
        The :class:`EvalResult`.
    """
    from tqdm.auto import tqdm

    from semgrasp_env.controllers import ScriptedGrasp

    hand = hand or getattr(policy, "hand", None)
    if hand is None:
        raise ConfigError("evaluate() needs hand='mano' or 'shadow' for this policy")
    if env_kwargs is None:
        env_kwargs = getattr(policy, "env_kwargs", None) or {}
    grasp_set = load_grasp_set(grasps, hand)
    env = make_env(hand, grasp_set, fits=fits, env_kwargs=env_kwargs)
    if isinstance(policy, str):
        if policy != "scripted":
            raise ConfigError(f"policy {policy!r}: pass 'scripted' or a loaded policy")
        label, actor = "scripted", ScriptedGrasp(env)
    else:
        label, actor = getattr(policy, "name", type(policy).__name__), policy
        if hasattr(policy, "check_env"):
            policy.check_env(env)
    outcomes = []
    start = time.perf_counter()
    # One torch thread: a small MLP gains nothing from more and loses several times its
    # speed to them when anything else runs on the machine (semgrasp_env._threads).
    with torch_threads(1), contextlib.closing(env):
        for i in tqdm(range(len(grasp_set)), desc=f"{hand} {label}", disable=not progress):
            obs, _ = env.reset(seed=seed + i, options={"grasp_index": i})
            total, steps, done, info = 0.0, 0, False, {}
            while not done:
                action, _ = actor.predict(obs, deterministic=True)
                obs, reward, terminated, truncated, info = env.step(action)
                total += float(reward)
                steps += 1
                done = terminated or truncated
            g = grasp_set[i]
            outcomes.append(
                GraspOutcome(
                    id=g.id,
                    object=g.object,
                    success=bool(info["is_success"]),
                    failure=info.get("failure", "truncated" if truncated else None),
                    lift_m=float(info["lift_m"]),
                    max_slide_m=float(info["max_slide_m"]),
                    episode_return=total,
                    steps=steps,
                )
            )
    return EvalResult(label, hand, tuple(outcomes), time.perf_counter() - start)


def compare(
    policy,
    grasps: str | os.PathLike | Sequence[ReferenceGrasp],
    *,
    label: str = "grasps",
    hand: str | None = None,
    fits: str | os.PathLike | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    seed: int = 0,
    progress: bool = False,
) -> Comparison:
    """Evaluate ``policy`` and ScriptedGrasp on the same grasps and env settings."""
    hand = hand or getattr(policy, "hand", None)
    if env_kwargs is None:
        env_kwargs = getattr(policy, "env_kwargs", None) or {}
    kwargs = dict(hand=hand, fits=fits, env_kwargs=env_kwargs, seed=seed, progress=progress)
    return Comparison(
        label, evaluate(policy, grasps, **kwargs), evaluate("scripted", grasps, **kwargs)
    )


def format_comparison(comparisons: Sequence[Comparison]) -> str:
    """A plain-text table: per grasp set, success of the policy and of the baseline."""
    lines = [f"{'hand':<7}{'grasps':<12}{'n':>5}  {'policy':>16}  {'scripted':>16}  {'margin':>7}"]
    for c in comparisons:
        p, s = c.policy, c.scripted
        lines.append(
            f"{p.hand:<7}{c.label:<12}{p.n:>5}  {_rate(p):>16}  {_rate(s):>16}  "
            f"{100 * c.margin:>+6.1f}"
        )
    return "\n".join(lines)


def _rate(r: EvalResult) -> str:
    lo, hi = r.ci95
    return f"{100 * r.success_rate:5.1f} % [{100 * lo:.0f}-{100 * hi:.0f}]"


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))
