"""The summary of a scoring run: success rates with Wilson 95 % intervals, and means.

:func:`summarize` turns result lines (:mod:`semgrasp_env.scoring.results`) into the
``summary.json`` object. Success rates count scored episodes (``status`` "scored"); entries
that could not be scored (rejected by validation, or an error) are counted and listed
beside them, never silently folded into the rate.
"""

from __future__ import annotations

import math
import re
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["METRICS", "NOT_SCORED_LISTED", "reason_kind", "summarize", "wilson_interval"]

#: Physical metrics of a grasp averaged in the summary (result field names).
METRICS = ("penetration_cm", "intersection_cm3", "displacement_cm")

#: Entries (or episodes) that were not scored listed one by one in the summary; every one
#: is a line of results.jsonl, and ``not_scored_by_reason`` counts them all.
NOT_SCORED_LISTED = 50
#: Reasons told apart in ``not_scored_by_reason`` (the rest are counted as one), and the
#: examples given for each.
_REASONS = 20
_EXAMPLES = 3

# "grasp 'g7' / entry 7, field 'hand_pose': wrong shape..." -> the field and the fault.
_HEAD = re.compile(r"^(?:grasp .+? / )?entry \d+(?:, field '(?P<field>[^']+)')?: ")
_QUOTED = re.compile(r"'[^']*'|\"[^\"]*\"")
_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", re.I)


def reason_kind(reason: str | None) -> str:
    """The kind of a not-scored reason, without what is particular to one entry (its id,
    entry number, quoted values, numbers), so that 10^5 entries with the same fault count
    as one reason: ``"invalid: grasp 'g7' / entry 7, field 'hand_pose': wrong shape (44,),
    expected (45,)"`` -> ``"hand_pose: wrong shape (N,), expected (N,)"``."""
    text = str(reason or "")
    prefix = ""
    if text.startswith("invalid: "):
        text = text[len("invalid: ") :]
    elif text.startswith("error: "):
        prefix, text = "error: ", text[len("error: ") :]
    m = _HEAD.match(text)
    field = m.group("field") if m else None
    rest = text[m.end() :] if m else text
    rest = rest.split("; ", 1)[0]  # the fault, not the advice after it
    rest = _NUMBER.sub("N", _QUOTED.sub("…", rest)).strip()
    if len(rest) > 100:
        rest = rest[:99] + "…"
    return f"{prefix}{field}: {rest}" if field else f"{prefix}{rest}"


#: Normal quantile of a two-sided 95 % interval.
_Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion.

    Args:
        successes: Number of successes (0 <= successes <= n).
        n: Number of trials.
        z: Normal quantile (1.96 for 95 %).

    Returns:
        ``(lo, hi)`` in [0, 1]; ``(0.0, 1.0)`` when ``n`` is 0 (nothing is known).
    """
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    lo, hi = max(0.0, centre - half), min(1.0, centre + half)
    if successes == 0:  # exact ends (the formula leaves rounding dust there)
        lo = 0.0
    if successes == n:
        hi = 1.0
    return lo, hi


def _rate(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    n = len(records)
    k = sum(bool(r["success"]) for r in records)
    lo, hi = wilson_interval(k, n)
    return {
        "n": n,
        "successes": k,
        "success_rate": k / n if n else None,
        "ci95": [lo, hi],
    }


def _mean(values: Iterable[Any]) -> float | None:
    finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.mean(finite)) if finite else None


def _block(scored: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Rates, failure counts, slide statistics and metric means of scored episodes."""
    out = _rate(scored)
    groups: dict[str, dict[str, list]] = {
        "by_object": defaultdict(list),
        "by_text": defaultdict(list),
    }
    for r in scored:
        groups["by_object"][str(r["object"])].append(r)
        if r.get("text"):
            groups["by_text"][str(r["text"])].append(r)
    for name, group in groups.items():
        out[name] = {key: _rate(group[key]) for key in sorted(group)}
    out["failures"] = dict(
        sorted(Counter(str(r["failure"]) for r in scored if r["failure"]).items())
    )
    slides = [r["max_slide_m"] for r in scored]
    out["max_slide_m"] = {"mean": _mean(slides), "median": _median(slides)}
    out["lift_m"] = {"mean": _mean(r["lift_m"] for r in scored)}
    formation = [r.get("formation_error_m") for r in scored]
    out["formation_error_m"] = {"mean": _mean(formation), "median": _median(formation)}
    # Physical metrics belong to a grasp (and hand), not to a trial: average over grasps.
    per_grasp = {(r["id"], r["hand"]): r for r in scored}.values()
    out["metrics"] = {
        m: {
            "mean": _mean(r.get(m) for r in per_grasp),
            "median": _median([r.get(m) for r in per_grasp]),
        }
        for m in METRICS
    }
    out["metrics"]["n_grasps"] = len(per_grasp)
    out["metrics"]["displacement_unstable"] = sum(
        1
        for r in per_grasp
        if r.get("penetration_cm") is not None and r.get("displacement_cm") is None
    )
    return out


def _median(values: Iterable[Any]) -> float | None:
    finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.median(finite)) if finite else None


def _by_reason(listing: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    groups: dict[tuple[str, str], list] = defaultdict(list)
    for r in listing:
        groups[(reason_kind(r["reason"]), str(r["status"]))].append(r)
    ordered = sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0]))
    out = []
    for (kind, status), rows in ordered[:_REASONS]:
        examples = [{k: r[k] for k in ("entry", "id", "reason")} for r in rows[:_EXAMPLES]]
        out.append({"reason": kind, "status": status, "count": len(rows), "examples": examples})
    rest = [r for _, rows in ordered[_REASONS:] for r in rows]
    if rest:
        examples = [{k: r[k] for k in ("entry", "id", "reason")} for r in rest[:_EXAMPLES]]
        out.append(
            {
                "reason": f"{len(ordered) - _REASONS} other reasons",
                "status": "mixed",
                "count": len(rest),
                "examples": examples,
            }
        )
    return out


def summarize(
    records: Iterable[Mapping[str, Any]],
    *,
    hands: Sequence[str],
    policy: str,
    protocol: str,
    seed: int,
    trials: int,
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Build the ``summary.json`` object from result lines.

    Args:
        records: Result lines of this run (other hands or trials beyond ``trials`` are
            ignored).
        hands: The hands scored ("mano", "shadow").
        policy: Policy name or path as given.
        protocol: "semgrasp" or "dgrasp".
        seed: The run's seed (trial k resets its episode with seed + k).
        trials: Trials per grasp.
        extra: More top-level keys (e.g. timing).

    Returns:
        A JSON-able dict: ``n``, ``successes``, ``success_rate``, ``ci95`` (Wilson 95 %),
        ``by_object`` and ``by_text`` (each {key: {n, successes, success_rate, ci95}}),
        ``failures`` (reason -> count), ``max_slide_m``, ``lift_m``, ``formation_error_m``
        (mean and median over episodes), ``metrics`` (mean and
        median of each of :data:`METRICS` over grasps), ``hand`` ("mano", "shadow" or
        "both"), ``hands``, ``by_hand`` (the same block per hand), ``policy``, ``protocol``,
        ``seed``, ``trials``, ``n_grasps``, ``rejected`` / ``errors`` (counts),
        ``not_scored`` (the first :data:`NOT_SCORED_LISTED` of their entries, with reasons),
        ``not_scored_total`` and ``not_scored_by_reason`` (a list of {reason, status,
        count, examples}: every not-scored entry counted under its :func:`reason_kind`).
    """
    hands = list(hands)
    mine = [
        r
        for r in records
        if r["hand"] in hands and (r["status"] == "rejected" or int(r["trial"]) < trials)
    ]
    # A fixed order (not the order workers finished in) makes the sums, hence the
    # summary, identical whatever the number of workers.
    mine.sort(
        key=lambda r: (str(r["hand"]), str(r["id"]), -1 if r["trial"] is None else r["trial"])
    )
    scored = [r for r in mine if r["status"] == "scored"]
    unscored = [r for r in mine if r["status"] != "scored"]
    summary: dict[str, Any] = {
        "hand": hands[0] if len(hands) == 1 else "both",
        "hands": hands,
        "policy": policy,
        "protocol": protocol,
        "seed": seed,
        "trials": trials,
    }
    summary.update(_block(scored))
    summary["n_grasps"] = len({r["id"] for r in scored})
    summary["by_hand"] = {h: _block([r for r in scored if r["hand"] == h]) for h in hands}
    # Entries rejected by validation (once, whatever the number of hands), error episodes.
    summary["rejected"] = len({r["entry"] for r in unscored if r["status"] == "rejected"})
    summary["errors"] = sum(1 for r in unscored if r["status"] == "error")
    seen = set()
    listing = []
    for r in sorted(
        unscored, key=lambda r: (r["entry"] if r["entry"] is not None else -1, r["hand"])
    ):
        key = (r["entry"], r["id"], r["failure"])
        if key not in seen:
            seen.add(key)
            listing.append(
                {"entry": r["entry"], "id": r["id"], "status": r["status"], "reason": r["failure"]}
            )
    # A few listed in full; all of them counted by reason (10^5 bad entries stay small).
    summary["not_scored"] = listing[:NOT_SCORED_LISTED]
    summary["not_scored_total"] = len(listing)
    summary["not_scored_by_reason"] = _by_reason(listing)
    if extra:
        summary.update(extra)
    return summary
