"""``report.md`` and its PNG plots: what a person looks at after a scoring run.

Plots (matplotlib, object API, no display needed): success rate by object with Wilson
95 % intervals, the distribution of the largest slide with the threshold (one panel per
hand), the failure reasons, and the physical metrics (one row per hand). Pictures of a
few grasps come from :mod:`semgrasp_env.scoring.pictures`.

The report says which grasps held and why not: a table per hand, failures first, with a
reason that says when and how each lift failed (:func:`describe_failure`), capped at
:data:`GRASP_ROWS` rows (``grasps.csv`` holds every episode). Instructions are tabled one
per row only when there are few of them or each has several grasps; otherwise they are
grouped by what they ask for (intention, part, fingers, direction: see
:func:`instruction_facets`).

No plot may stop the report: a plot that fails (or data it cannot draw) becomes a note,
and degenerate data (all values equal, one value, none finite) gets a plot that says so.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
import statistics
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from semgrasp_env.scoring.pictures import Picture
from semgrasp_env.scoring.results import write_text_atomic
from semgrasp_env.scoring.summary import METRICS

__all__ = [
    "GRASPS_CSV",
    "GRASP_ROWS",
    "PLOTS",
    "REPORT_NAME",
    "describe_failure",
    "instruction_facets",
    "plot_all",
    "preload",
    "slide_axis_end",
    "write_grasp_table",
    "write_report",
]

REPORT_NAME = "report.md"
#: Every scored episode, one row each (the report's per-grasp table is capped).
GRASPS_CSV = "grasps.csv"
#: Plot files written into ``DIR/plots/``.
PLOTS = ("success_by_object.png", "max_slide.png", "failures.png", "physical_metrics.png")
#: Rows of the per-grasp table per hand in report.md (failures first).
GRASP_ROWS = 60
#: Instruction rows shown one per row when there are at most this many, or when the
#: median instruction has at least :data:`_DENSE_N` episodes.
_INSTRUCTION_ROWS = 15
_DENSE_N = 3

_COLOURS = {"mano": "#d08050", "shadow": "#5080c0"}
_OK, _BAD = "#4a9a5a", "#c05050"


def preload() -> None:
    """Import the parts of matplotlib the plots use (~0.4 s), e.g. in a thread while the
    last scoring worker finishes, so that :func:`plot_all` does not wait for them. An
    import that fails is left for :func:`plot_all` to raise where it is handled."""
    try:
        import matplotlib.backends.backend_agg
        import matplotlib.figure
        import matplotlib.ticker  # noqa: F401
    except ImportError:
        return


def _figure(w: float, h: float, *, margins: tuple[float, float, float, float] | None = None):
    """A figure of ``w`` x ``h`` inches. With ``margins`` (left, right, bottom, top, in
    inches) the subplots are placed by hand, not by the constrained layout, which costs
    ~0.35 s on a 2 x 3 grid (the per-hand plots); without, constrained."""
    from matplotlib.figure import Figure

    if margins is None:
        return Figure(figsize=(w, h), dpi=100, layout="constrained")
    fig = Figure(figsize=(w, h), dpi=100)
    left, right, bottom, top = margins
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h)
    return fig


def _integer_ticks():
    from matplotlib.ticker import MaxNLocator

    return MaxNLocator(integer=True)


def _scored(records: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [r for r in records if r["status"] == "scored"]


def plot_success_by_object(summary: Mapping[str, Any], path: Path) -> None:
    """Horizontal bars of the success rate per object and hand, Wilson 95 % whiskers."""
    hands = list(summary["hands"])
    objects = sorted({o for h in hands for o in summary["by_hand"][h]["by_object"]})
    fig = _figure(7, 0.9 + 0.35 * max(1, len(objects)) * max(1, len(hands)))
    ax = fig.add_subplot()
    height = 0.8 / max(1, len(hands))
    for k, hand in enumerate(hands):
        rows = summary["by_hand"][hand]["by_object"]
        y = np.arange(len(objects)) + (k - (len(hands) - 1) / 2) * height
        rate = np.array(
            [100 * (rows[o]["success_rate"] or 0) if o in rows else np.nan for o in objects]
        )
        lo = np.array([100 * rows[o]["ci95"][0] if o in rows else np.nan for o in objects])
        hi = np.array([100 * rows[o]["ci95"][1] if o in rows else np.nan for o in objects])
        ax.barh(y, rate, height=height * 0.9, color=_COLOURS.get(hand, "grey"), label=hand)
        xerr = np.clip([rate - lo, hi - rate], 0.0, None)  # rounding can make one -1e-15
        ax.errorbar(rate, y, xerr=xerr, fmt="none", ecolor="black", capsize=2, lw=0.8)
        for yi, o in zip(y, objects, strict=True):
            if o in rows:
                r = rows[o]
                ax.text(101, yi, f"{r['successes']}/{r['n']}", va="center", fontsize=8)
    ax.set_yticks(np.arange(len(objects)), objects)
    ax.invert_yaxis()
    ax.set_xlim(0, 112)
    ax.set_xlabel("lift success (%), whiskers: Wilson 95 % interval")
    rate = summary["success_rate"]
    ax.set_title(
        f"Success by object: {100 * rate:.1f} % overall (n = {summary['n']})"
        if rate is not None
        else "Success by object (nothing scored)"
    )
    if len(hands) > 1:
        fig.legend(loc="outside lower center", ncols=len(hands))
    fig.savefig(path)


def _hands(records: Sequence[Mapping[str, Any]]) -> list[str]:
    hands = list(dict.fromkeys(str(r["hand"]) for r in records))
    return hands or ["mano"]


def _finite(values) -> np.ndarray:
    out = []
    for v in values:
        try:
            f = float(v)
        except (TypeError, ValueError):
            continue
        if math.isfinite(f):
            out.append(f)
    return np.array(out, dtype=float)


def _no_data(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9)
    ax.set_yticks([])


def _hist(ax, values: np.ndarray, *, colour: str, label: str | None = None, bins=20) -> str:
    """Histogram of finite ``values`` that copes with degenerate data; returns a note
    ("" for ordinary data) saying what is degenerate about it."""
    v = values[np.isfinite(values)] if len(values) else values
    if len(v) == 0:
        return "no finite values"
    lo, hi = float(v.min()), float(v.max())
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        width = max(abs(lo) * 0.1, 0.05)
        ax.bar([lo], [len(v)], width=width, color=colour, alpha=0.75, label=label)
        ax.set_xlim(lo - 3 * width, lo + 3 * width)
        return f"one value: {lo:.3g}" if len(v) == 1 else f"all {len(v)} equal to {lo:.3g}"
    if not np.iterable(bins):
        bins = np.linspace(lo, hi, max(2, min(int(bins), len(v))) + 1)
    ax.hist(v, bins=bins, color=colour, alpha=0.75, label=label)
    return ""


def slide_axis_end(slides_cm: Sequence[float], limit_cm: float) -> float:
    """Where the slide histogram's axis ends (cm): just past the largest slide (15 %), at
    least a quarter past the limit so the limit line shows, at most 3x the limit."""
    v = _finite(slides_cm)
    largest = float(v.max()) if len(v) else limit_cm
    return min(max(1.15 * largest, 1.25 * limit_cm), 3 * limit_cm)


def plot_max_slide(
    records: Sequence[Mapping[str, Any]], path: Path, threshold_m: float = 0.04
) -> None:
    """Histogram of the largest slide (cm), held vs failed, with the threshold line; one
    panel per hand. The range ends just past the largest slide (a failed lift ends as
    soon as the slide passes the threshold, so failures sit just above it), at most at
    3x the threshold (the last bin then collects everything beyond)."""
    rows = _scored(records)
    hands = _hands(rows)
    limit = 100 * threshold_m
    slides = _finite(100 * (r["max_slide_m"] or 0) for r in rows)
    largest = float(slides.max()) if len(slides) else limit
    top = slide_axis_end(slides, limit)
    bins = np.linspace(0, top, 31)
    fig = _figure(7, 0.9 + 2.4 * len(hands), margins=(0.75, 0.15, 0.55, 0.35))
    axes = np.atleast_1d(
        fig.subplots(len(hands), 1, sharex=True, squeeze=False, gridspec_kw={"hspace": 0.12})[:, 0]
    )
    for ax, hand in zip(axes, hands, strict=True):
        mine = [r for r in rows if r["hand"] == hand]
        for ok, colour, label in ((True, _OK, "held"), (False, _BAD, "failed")):
            v = _finite(100 * (r["max_slide_m"] or 0) for r in mine if bool(r["success"]) == ok)
            v = np.minimum(v, top * 0.999)
            if len(v):
                ax.hist(v, bins=bins, color=colour, alpha=0.75, label=f"{label} ({len(v)})")
        if not mine:
            _no_data(ax, "nothing scored")
        ax.axvline(limit, color="black", ls="--", lw=1)
        ax.text(limit, ax.get_ylim()[1] * 0.95, f" {limit:g} cm limit", va="top", fontsize=8)
        ax.set_ylabel(f"{hand}: episodes" if len(hands) > 1 else "episodes")
        ax.yaxis.set_major_locator(_integer_ticks())
        ax.set_xlim(0, top)
        if mine:
            ax.legend(fontsize=8)
    last = "" if largest < 3 * limit else f"; last bin: >= {top:.3g}"
    axes[-1].set_xlabel(f"largest slide of the object relative to the hand (cm{last})")
    axes[0].set_title("Slide distribution")
    fig.savefig(path)


def plot_failures(summary: Mapping[str, Any], path: Path) -> None:
    """Bar chart of why episodes failed, per hand."""
    hands = list(summary["hands"])
    reasons = sorted({f for h in hands for f in summary["by_hand"][h]["failures"]})
    fig = _figure(7, 0.9 + 0.35 * max(1, len(reasons)) * max(1, len(hands)))
    ax = fig.add_subplot()
    if not reasons:
        ax.text(0.5, 0.5, "no failures", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
    else:
        height = 0.8 / len(hands)
        for k, hand in enumerate(hands):
            counts = [summary["by_hand"][hand]["failures"].get(f, 0) for f in reasons]
            y = np.arange(len(reasons)) + (k - (len(hands) - 1) / 2) * height
            ax.barh(y, counts, height=height * 0.9, color=_COLOURS.get(hand, "grey"), label=hand)
        ax.set_yticks(np.arange(len(reasons)), reasons)
        ax.invert_yaxis()
        ax.set_xlabel("episodes")
        ax.xaxis.set_major_locator(_integer_ticks())
        if len(hands) > 1:
            fig.legend(loc="outside lower center", ncols=len(hands))
    ax.set_title("Failure reasons")
    fig.savefig(path)


def plot_physical_metrics(records: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Histograms of the three physical metrics over grasps, one row per hand. Degenerate
    data (no values, one value, all equal, NaN) is drawn and said as such."""
    per_grasp = list({(r["id"], r["hand"]): r for r in _scored(records)}.values())
    hands = _hands(per_grasp)
    fig = _figure(10, 0.3 + 2.9 * len(hands), margins=(0.7, 0.15, 0.55, 0.3))
    axes = fig.subplots(
        len(hands), len(METRICS), squeeze=False, gridspec_kw={"hspace": 0.55, "wspace": 0.22}
    )
    labels = {
        "penetration_cm": "penetration depth (cm)",
        "intersection_cm3": "intersection volume (cm³)",
        "displacement_cm": "simulation displacement (cm)",
    }
    for row, hand in zip(axes, hands, strict=True):
        mine = [r for r in per_grasp if r["hand"] == hand]
        for ax, m in zip(row, METRICS, strict=True):
            given = [r.get(m) for r in mine if r.get(m) is not None]
            v = _finite(given)
            if not given:
                _no_data(ax, "not measured")
            else:
                note = _hist(ax, v, colour=_COLOURS.get(hand, "#7a7ab0"))
                if len(v):
                    ax.axvline(float(np.mean(v)), color="black", ls="--", lw=1)
                    title = f"{hand}: mean {np.mean(v):.2f} (n = {len(v)})"
                    ax.set_title(f"{title}; {note}" if note else title, fontsize=9)
                    ax.yaxis.set_major_locator(_integer_ticks())
                else:
                    _no_data(ax, f"{len(given)} value(s), none finite")
            ax.set_xlabel(labels[m])
        row[0].set_ylabel(f"{hand}: grasps" if len(hands) > 1 else "grasps")
    fig.savefig(path)


def plot_all(
    records: Sequence[Mapping[str, Any]],
    summary: Mapping[str, Any],
    out_dir: str | os.PathLike,
    *,
    threshold_m: float = 0.04,
    failed: dict[str, str] | None = None,
) -> list[str]:
    """Write every plot of :data:`PLOTS` into ``out_dir/plots``; return the paths of those
    written, relative to ``out_dir``.

    A plot that fails for any reason (its data, matplotlib missing, a full disk) is left
    out and its error put into ``failed`` ({plot file: message}); it never raises.
    """
    folder = Path(out_dir) / "plots"
    makers = (
        lambda p: plot_success_by_object(summary, p),
        lambda p: plot_max_slide(records, p, threshold_m),
        lambda p: plot_failures(summary, p),
        lambda p: plot_physical_metrics(records, p),
    )
    written = []
    for name, make in zip(PLOTS, makers, strict=True):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            make(folder / name)
        except Exception as exc:  # a plot is a help: never the reason a report is missing
            text = str(exc).strip().splitlines()
            message = f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__
            if failed is not None:
                failed[name] = message
            try:
                (folder / name).unlink(missing_ok=True)  # no half-written picture
            except OSError:
                pass
            continue
        written.append(f"plots/{name}")
    return written


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def _ci(ci: Sequence[float]) -> str:
    return f"[{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] %"


def _num(x: float | None, fmt: str = ".2f") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def _md(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _rate_table(rows: Mapping[str, Mapping[str, Any]], head: str) -> list[str]:
    lines = [f"| {head} | n | held | success | 95 % interval |", "|---|---:|---:|---:|---|"]
    for key, r in rows.items():
        lines.append(
            f"| {_md(key)} | {r['n']} | {r['successes']} | {_pct(r['success_rate'])} | "
            f"{_ci(r['ci95'])} |"
        )
    return lines


def _cm(x: Any, scale: float = 100.0) -> str:
    try:
        value = float(x) * scale
    except (TypeError, ValueError):
        return "–"
    return f"{value:.2f}" if math.isfinite(value) else "–"


def _digits(names: Sequence[str] | None) -> str:
    return ", ".join(names) if names else "none"


def describe_failure(record: Mapping[str, Any], max_penetration_cm: float | None = None) -> str:
    """Why an episode failed, when and how, in a few words (empty for a success), e.g.
    ``"slid 4.1 cm in the lift, 0.42 s after release; lost thumb, index (touching at
    release: thumb, index, middle)"``."""
    if record.get("status") == "rejected":
        return str(record.get("failure") or "rejected")
    if record.get("status") == "error":
        return str(record.get("failure") or "error")
    if record.get("success"):
        return ""
    failure = str(record.get("failure") or "failed")
    phase, when = record.get("failure_phase"), record.get("failure_s")
    slide = record.get("max_slide_m")
    if failure == "penetrating":
        depth = record.get("grasp_penetration_cm")
        rule = f" (rule: at most {max_penetration_cm:g} cm)" if max_penetration_cm else ""
        return f"held, but the grasp as given is {_cm(depth, 1.0)} cm inside the object{rule}"
    lift = record.get("lift_m")
    head = failure
    if failure == "slid" and slide is not None:
        head = f"slid {_cm(slide)} cm relative to the hand"
    elif failure == "dropped" and slide is not None:
        fell = (
            f"ended {_cm(-float(lift))} cm below its release height"
            if isinstance(lift, (int, float)) and lift < 0
            else f"rose only {_cm(lift)} cm"
        )
        head = f"dropped: slid {_cm(slide)} cm and fell ({fell})"
    elif failure == "not lifted" and lift is not None:
        head = f"not lifted (rose {_cm(lift)} cm)"
    elif failure == "unstable":
        head = "the simulation went unstable"
    parts = [head]
    if phase:
        parts[0] += f" in the {phase}"
    if when is not None:
        parts[0] += f", {float(when):.2f} s after release"
    elif phase in (None, "approach", "close"):
        parts[0] += ", before the release"
    lost, at_release = record.get("contacts_lost"), record.get("contacts_at_release")
    if lost is not None and at_release is not None:
        if lost and set(lost) == set(at_release):
            parts.append(f"lost every contact ({_digits(at_release)} touched it at release)")
        elif lost:
            parts.append(f"lost {_digits(lost)} (touching at release: {_digits(at_release)})")
        elif at_release:
            parts.append(f"still touching with {_digits(at_release)}")
        else:
            parts.append("no digit touched the object at release")
    return "; ".join(parts)


_FACETS = (
    ("intention", re.compile(r"^\s*(\w+(?:\s+up)?)\b", re.I)),
    ("part", re.compile(r"\bby (?:its|the|a) (.+?)(?=\s+(?:with|from|using)\b|[,.;]|$)", re.I)),
    (
        "fingers",
        re.compile(r"\b(?:with|using) (?:the |its |a |an )?(.+?)(?=\s+(?:from|by)\b|[.;]|$)", re.I),
    ),
    ("direction", re.compile(r"\bfrom (?:the )?(.+?)(?=\s+(?:with|by|using)\b|[,.;]|$)", re.I)),
)


def instruction_facets(text: str) -> dict[str, str]:
    """What an instruction asks for, by facet: ``intention`` (its first word), ``part``
    ("by its handle"), ``fingers`` ("with the thumb and index finger"), ``direction``
    ("from above"), each where the text has it. CapGrasp's instructions, e.g. "grasp the
    mug by its handle with the whole hand from the side", have all four."""
    out = {}
    for name, pattern in _FACETS:
        m = pattern.search(text)
        if m:
            out[name] = " ".join(m.group(1).lower().split())
    return out


def _instruction_lines(hand: str, scored: Sequence[Mapping[str, Any]], by_text) -> list[str]:
    """The instruction section of one hand: one row per instruction when there are few or
    each has several episodes; else grouped by facet."""
    if not by_text:
        return []
    counts = [r["n"] for r in by_text.values()]
    if len(by_text) <= _INSTRUCTION_ROWS or statistics.median(counts) >= _DENSE_N:
        return [f"## By instruction ({hand})", "", *_rate_table(by_text, "instruction"), ""]
    L = [
        f"## By instruction ({hand})",
        "",
        f"{len(by_text)} different instructions, most with fewer than {_DENSE_N} episodes "
        f"(median {statistics.median(counts):g}): too few for a rate each "
        "(`summary.json`'s `by_text` has them). Grouped by what they ask for:",
        "",
    ]
    texts = [r for r in scored if r.get("text")]
    for facet, _ in _FACETS:
        groups: dict[str, list] = defaultdict(list)
        for r in texts:
            value = instruction_facets(str(r["text"])).get(facet)
            if value is not None:
                groups[value].append(r)
        if len(groups) < 2 or sum(map(len, groups.values())) < len(texts) / 2:
            continue
        ordered = sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0]))
        rows: dict[str, dict] = {}
        rest: list = []
        for value, group in ordered:
            if len(rows) < 10 and len(group) >= 2:
                rows[value] = group
            else:
                rest += group
        if rest:
            rows["(others)"] = rest
        L += [f"### {facet} ({hand})", ""]
        table = {k: _rate_of(v) for k, v in rows.items()}
        L += [*_rate_table(table, facet), ""]
    return L


def _rate_of(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    from semgrasp_env.scoring.summary import wilson_interval

    n = len(records)
    k = sum(bool(r["success"]) for r in records)
    return {
        "n": n,
        "successes": k,
        "success_rate": k / n if n else None,
        "ci95": wilson_interval(k, n),
    }


def _grasp_rows(records: Sequence[Mapping[str, Any]], hand: str) -> list[dict[str, Any]]:
    """One row per grasp of ``hand`` (its trials together), failures first (the most
    failed trials, then the largest slide), then successes."""
    by_grasp: dict[str, list] = defaultdict(list)
    for r in records:
        if r["hand"] == hand and r["status"] == "scored":
            by_grasp[str(r["id"])].append(r)
    rows = []
    for gid, trials in by_grasp.items():
        trials.sort(key=lambda r: int(r["trial"]))
        held = sum(bool(r["success"]) for r in trials)
        first_failed = next((r for r in trials if not r["success"]), None)
        slides = _finite(r.get("max_slide_m") for r in trials)
        rows.append(
            {
                "id": gid,
                "record": first_failed or trials[0],
                "trials": len(trials),
                "held": held,
                "slide": float(slides.max()) if len(slides) else None,
            }
        )
    rows.sort(key=lambda g: (g["held"] / g["trials"], -(g["slide"] or 0.0), g["id"]))
    return rows


def _grasp_table(
    rows: Sequence[dict[str, Any]],
    hand: str,
    pictures: Mapping[tuple[str, str], Picture],
    max_penetration_cm: float | None,
    limit: int,
) -> list[str]:
    L = [
        "| grasp | object | instruction | verdict | reason | slide (cm) | formation error (cm) "
        "| penetration (cm) | picture |",
        "|---|---|---|---|---|---:|---:|---:|---|",
    ]
    for g in rows[:limit]:
        r = g["record"]
        if g["trials"] == 1:
            verdict = "held" if g["held"] else "**failed**"
        else:
            verdict = f"held {g['held']}/{g['trials']}"
            verdict = verdict if g["held"] == g["trials"] else f"**{verdict}**"
        pic = pictures.get((hand, g["id"]))
        link = f"[before]({pic.reference}) · [after]({pic.lifted})" if pic else ""
        L.append(
            f"| `{_md(g['id'])}` | {_md(r.get('object'))} | {_md(r.get('text') or '')} | "
            f"{verdict} | {_md(describe_failure(r, max_penetration_cm))} | {_cm(g['slide'])} | "
            f"{_cm(r.get('formation_error_m'))} | {_cm(r.get('penetration_cm'), 1.0)} | {link} |"
        )
    return L


def write_grasp_table(
    out_dir: str | os.PathLike,
    records: Sequence[Mapping[str, Any]],
    pictures: Sequence[Picture] = (),
    max_penetration_cm: float | None = None,
) -> Path:
    """Write ``out_dir/grasps.csv``: every scored or failed-to-score episode, failures
    first, with the reason of :func:`describe_failure`; return its path.

    Raises:
        ResultsError: The file cannot be written.
    """
    shown = {(p.hand, p.id): p for p in pictures}
    rows = [r for r in records if r["status"] != "rejected"]
    rows.sort(
        key=lambda r: (
            str(r["hand"]),
            r["status"] == "scored" and bool(r["success"]),
            -float(r.get("max_slide_m") or 0.0),
            str(r["id"]),
            int(r.get("trial") or 0),
        )
    )
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        [
            "hand", "id", "entry", "object", "instruction", "trial", "status", "verdict",
            "failure", "reason", "failure_phase", "failure_s", "contacts_lost", "slide_cm",
            "lift_cm", "formation_error_cm", "penetration_cm", "picture",
        ]
    )  # fmt: skip
    for r in rows:
        pic = shown.get((str(r["hand"]), str(r["id"]))) if r.get("trial") == 0 else None
        w.writerow(
            [
                r["hand"], r["id"], r.get("entry"), r.get("object"), r.get("text") or "",
                r.get("trial"), r["status"],
                "held" if r["status"] == "scored" and r["success"] else "failed",
                r.get("failure") or "", describe_failure(r, max_penetration_cm),
                r.get("failure_phase") or "",
                "" if r.get("failure_s") is None else f"{float(r['failure_s']):.3f}",
                " ".join(r.get("contacts_lost") or ()),
                _cm(r.get("max_slide_m")).replace("–", ""),
                _cm(r.get("lift_m")).replace("–", ""),
                _cm(r.get("formation_error_m")).replace("–", ""),
                _cm(r.get("penetration_cm"), 1.0).replace("–", ""),
                pic.lifted if pic else "",
            ]
        )  # fmt: skip
    path = Path(out_dir) / GRASPS_CSV
    write_text_atomic(path, buf.getvalue())
    return path


def write_report(
    out_dir: str | os.PathLike,
    summary: Mapping[str, Any],
    plots: Sequence[str],
    pictures: Sequence[Picture] = (),
    *,
    pictures_note: str | None = None,
    command: str | None = None,
    records: Sequence[Mapping[str, Any]] = (),
    plots_failed: Mapping[str, str] | None = None,
) -> Path:
    """Write ``out_dir/report.md``; return its path.

    Args:
        out_dir: The run's folder.
        summary: From :func:`~semgrasp_env.scoring.summary.summarize`.
        plots: Plot paths (relative to ``out_dir``) from :func:`plot_all`.
        pictures: The rendered pictures.
        pictures_note: Why there are no (or fewer) pictures.
        command: The command line, quoted.
        records: The result lines: for the per-grasp tables and the instruction groups.
        plots_failed: {plot file: why it is missing}.

    Raises:
        ResultsError: The file cannot be written.
    """
    out_dir = Path(out_dir)
    s = summary
    rule = s.get("max_penetration_cm")
    L: list[str] = ["# Grasp scoring report", ""]
    if command:
        L += [f"Command: `{command}`", ""]
    L += [
        f"Hand **{s['hand']}**, policy **{s['policy']}**, protocol **{s['protocol']}**, "
        f"seed {s['seed']}, {s['trials']} trial(s) per grasp.",
        "",
        f"**Lift success: {_pct(s['success_rate'])}** ({s['successes']} of {s['n']} episodes "
        f"over {s['n_grasps']} grasps; Wilson 95 % interval {_ci(s['ci95'])}).",
        "",
    ]
    if rule is not None:
        L += [
            "Success also needs the grasp as given to reach at most "
            f"{rule:g} cm into the object (the MANO-like hand at the "
            "reference; `--max-penetration`): a held lift of a deeper grasp counts as failed, "
            '"penetrating".',
            "",
        ]
    if s["rejected"] or s["errors"]:
        L += [
            f"Not scored: {s['rejected']} rejected entr{'y' if s['rejected'] == 1 else 'ies'}, "
            f"{s['errors']} episode(s) with errors (listed below; not in the rate).",
            "",
        ]
    if s.get("not_retried"):
        L += [
            f"{s['not_retried']} episode(s) ended in an error {s.get('max_attempts', 3)} times "
            "and are no longer retried by a rerun (see Not scored; fix the cause, then "
            "score them into another folder).",
            "",
        ]
    L += [
        "| hand | n | held | success | 95 % interval | mean slide (cm) | formation error (cm) "
        "| penetration (cm) | intersection (cm³) | displacement (cm) |",
        "|---|---:|---:|---:|---|---:|---:|---:|---:|---:|",
    ]
    for hand, b in s["by_hand"].items():
        m = b["metrics"]
        slide = b["max_slide_m"]["mean"]
        formed = b["formation_error_m"]["median"]
        L.append(
            f"| {hand} | {b['n']} | {b['successes']} | {_pct(b['success_rate'])} | "
            f"{_ci(b['ci95'])} | {_num(None if slide is None else 100 * slide)} | "
            f"{_num(None if formed is None else 100 * formed)} | "
            f"{_num(m['penetration_cm']['mean'])} | {_num(m['intersection_cm3']['mean'])} | "
            f"{_num(m['displacement_cm']['mean'])} |"
        )
    L += [
        "",
        "Formation error: the median over episodes of how far the hand's keypoints were from "
        "the grasp it was given when the close ended (the verdict does not judge the pose; a "
        "large value under a lift means the hand held the object with another grasp).",
    ]
    settings = s.get("metrics_settings")
    if settings:
        L += [
            "",
            "Physical metrics are means over grasps at the reference pose: the deepest "
            "hand-object overlap, the object volume inside the hand (voxels of "
            f"{1000 * settings['voxel_m']:g} mm), and how far the object moves in "
            f"{settings['displacement_s']:.3g} s under gravity with no table, released from "
            "the grasp the scripted close formed, the hand held (GraspTTA's simulation "
            "displacement; a free fall covers "
            f"{100 * 9.81 * settings['displacement_s'] ** 2 / 2:.3g} cm in that time).",
        ]
    L.append("")
    shown = {(p.hand, p.id): p for p in pictures}
    scored = [r for r in records if r["status"] == "scored"]
    if scored:
        L += [
            "## Which grasps held",
            "",
            "Failures first. Reason: how the lift failed (slid: the object moved more than "
            f"{100 * float(s.get('slide_threshold_m') or 0.04):g} cm relative to the hand; "
            "dropped: and fell), in which phase and how long after the object's release, "
            "and which digits touched the object at release but not when it failed. Slide: "
            "the largest over the trials; formation error: how far the hand was from the "
            "grasp given when the close ended; penetration: the deepest hand-object overlap "
            f"at the reference. Every episode: `{GRASPS_CSV}`.",
            "",
        ]
        for hand in s["hands"]:
            rows = _grasp_rows(records, hand)
            if not rows:
                continue
            failed = sum(g["held"] < g["trials"] for g in rows)
            L += [f"### {hand}: {len(rows) - failed} of {len(rows)} grasps held every trial", ""]
            L += _grasp_table(rows, hand, shown, rule, GRASP_ROWS)
            if len(rows) > GRASP_ROWS:
                L.append("")
                L.append(f"{len(rows) - GRASP_ROWS} more grasps (all held): `{GRASPS_CSV}`."
                         if all(g["held"] == g["trials"] for g in rows[GRASP_ROWS:])
                         else f"{len(rows) - GRASP_ROWS} more grasps: `{GRASPS_CSV}`.")  # fmt: skip
            L.append("")
    titles = {
        "success_by_object.png": "Success by object",
        "max_slide.png": "How far objects slid",
        "failures.png": "Why lifts failed",
        "physical_metrics.png": "Physical metrics",
    }
    for p in plots:
        L += [f"## {titles.get(Path(p).name, Path(p).stem)}", "", f"![{Path(p).stem}]({p})", ""]
    if plots_failed:
        L += ["## Plots not drawn", ""]
        for name, why in plots_failed.items():
            L.append(f"- `{name}`: {_md(why)}")
        L.append("")
    if pictures or pictures_note:
        L += ["## Pictures", ""]
        if pictures_note:
            L += [pictures_note, ""]
        if pictures:
            L += ["| grasp | verdict | at the reference | after the lift |", "|---|---|---|---|"]
            for pic in pictures:
                verdict = "held" if pic.success else f"failed: {pic.failure}"
                L.append(
                    f"| {pic.hand} / {_md(pic.object)} / `{_md(pic.id)}` | {verdict} | "
                    f"![]({pic.reference}) | ![]({pic.lifted}) |"
                )
            L.append("")
    for hand, b in s["by_hand"].items():
        L += [f"## By object ({hand})", "", *_rate_table(b["by_object"], "object"), ""]
        mine = [r for r in scored if r["hand"] == hand]
        L += _instruction_lines(hand, mine, b["by_text"])
    if s["not_scored"] or s.get("not_scored_by_reason"):
        L += _not_scored_lines(s)
    L += [
        "## Files",
        "",
        "- `results.jsonl`: one line per grasp, hand and trial (rerun the command to resume)",
        f"- `{GRASPS_CSV}`: every episode with its verdict and reason, failures first",
        "- `summary.json`: the numbers above",
        "- `run.json`: the settings these results belong to",
        "- `score.log`: MuJoCo warnings and error tracebacks",
        "",
    ]
    path = out_dir / REPORT_NAME
    write_text_atomic(path, "\n".join(L) + "\n")
    return path


def _not_scored_lines(s: Mapping[str, Any]) -> list[str]:
    L = ["## Not scored", ""]
    groups = s.get("not_scored_by_reason") or []
    total = s.get("not_scored_total", len(s["not_scored"]))
    if groups:
        L += [
            f"{total} entr{'y' if total == 1 else 'ies'} or episode(s), by reason (every one "
            "is a line of `results.jsonl`):",
            "",
            "| reason | status | count | examples (entry: id) |",
            "|---|---|---:|---|",
        ]
        for g in groups:
            ex = ", ".join(f"{e['entry']}: `{_md(e['id'])}`" for e in g["examples"])
            L.append(f"| {_md(g['reason'])} | {g['status']} | {g['count']} | {ex} |")
        L.append("")
    listed = s["not_scored"]
    if listed:
        more = total - len(listed)
        head = "The first " + str(len(listed)) if more > 0 else "All"
        L += [
            f"{head}, with their full reasons:",
            "",
            "| entry | id | status | reason |",
            "|---:|---|---|---|",
        ]
        for r in listed:
            L.append(f"| {r['entry']} | {_md(r['id'])} | {r['status']} | {_md(r['reason'])} |")
        if more > 0:
            L.append(f"| … | | | {more} more in `results.jsonl` |")
        L.append("")
    return L
