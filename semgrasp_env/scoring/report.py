"""``report.md`` and its PNG plots: what a person looks at after a scoring run.

Plots (matplotlib, object API, no display needed): success rate by object with Wilson
95 % intervals, the distribution of the largest slide with the threshold, the failure
reasons, and the physical metrics. Pictures of a few grasps come from
:mod:`semgrasp_env.scoring.pictures`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from semgrasp_env.scoring.pictures import Picture
from semgrasp_env.scoring.summary import METRICS

__all__ = ["PLOTS", "REPORT_NAME", "plot_all", "preload", "write_report"]

REPORT_NAME = "report.md"
#: Plot files written into ``DIR/plots/``.
PLOTS = ("success_by_object.png", "max_slide.png", "failures.png", "physical_metrics.png")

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


def _figure(w: float, h: float):
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=100, layout="constrained")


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


def plot_max_slide(
    records: Sequence[Mapping[str, Any]], path: Path, threshold_m: float = 0.04
) -> None:
    """Histogram of the largest slide (cm), held vs failed, with the threshold line."""
    rows = _scored(records)
    top = 3 * 100 * threshold_m
    bins = np.linspace(0, top, 31)
    fig = _figure(7, 3.6)
    ax = fig.add_subplot()
    for ok, colour, label in ((True, _OK, "held"), (False, _BAD, "failed")):
        v = [min(100 * (r["max_slide_m"] or 0), top * 0.999) for r in rows if r["success"] == ok]
        ax.hist(v, bins=bins, color=colour, alpha=0.75, label=f"{label} ({len(v)})")
    ax.axvline(100 * threshold_m, color="black", ls="--", lw=1)
    ax.text(
        100 * threshold_m,
        ax.get_ylim()[1] * 0.95,
        f" {100 * threshold_m:g} cm limit",
        va="top",
        fontsize=8,
    )
    ax.set_xlabel(f"largest slide of the object relative to the hand (cm; last bin: >= {top:g})")
    ax.set_ylabel("episodes")
    ax.yaxis.set_major_locator(_integer_ticks())
    ax.set_title("Slide distribution")
    ax.legend()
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
    """Histograms of the three physical metrics over grasps."""
    per_grasp = list({(r["id"], r["hand"]): r for r in _scored(records)}.values())
    fig = _figure(10, 3.2)
    axes = fig.subplots(1, len(METRICS))
    labels = {
        "penetration_cm": "penetration depth (cm)",
        "intersection_cm3": "intersection volume (cm³)",
        "displacement_cm": "simulation displacement (cm)",
    }
    for ax, m in zip(axes, METRICS, strict=True):
        v = np.array([r.get(m) for r in per_grasp if r.get(m) is not None], dtype=float)
        if len(v):
            ax.hist(v, bins=20, color="#7a7ab0")
            ax.axvline(float(np.mean(v)), color="black", ls="--", lw=1)
            ax.set_title(f"mean {np.mean(v):.2f}", fontsize=9)
        else:
            ax.text(0.5, 0.5, "not measured", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(labels[m])
    axes[0].set_ylabel("grasps")
    for ax in axes:
        ax.yaxis.set_major_locator(_integer_ticks())
    fig.savefig(path)


def plot_all(
    records: Sequence[Mapping[str, Any]],
    summary: Mapping[str, Any],
    out_dir: str | os.PathLike,
    *,
    threshold_m: float = 0.04,
) -> list[str]:
    """Write every plot of :data:`PLOTS` into ``out_dir/plots``; return their paths
    relative to ``out_dir``."""
    folder = Path(out_dir) / "plots"
    folder.mkdir(parents=True, exist_ok=True)
    plot_success_by_object(summary, folder / PLOTS[0])
    plot_max_slide(records, folder / PLOTS[1], threshold_m)
    plot_failures(summary, folder / PLOTS[2])
    plot_physical_metrics(records, folder / PLOTS[3])
    return [f"plots/{p}" for p in PLOTS]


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


def write_report(
    out_dir: str | os.PathLike,
    summary: Mapping[str, Any],
    plots: Sequence[str],
    pictures: Sequence[Picture] = (),
    *,
    pictures_note: str | None = None,
    command: str | None = None,
) -> Path:
    """Write ``out_dir/report.md``; return its path."""
    out_dir = Path(out_dir)
    s = summary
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
    if s.get("max_penetration_cm") is not None:
        L += [
            "Success also needs the grasp as given to reach at most "
            f"{s['max_penetration_cm']:g} cm into the object (the MANO-like hand at the "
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
            f"{settings['displacement_s']:.3g} s under gravity with the hand held still and no "
            "table (GraspTTA's simulation displacement; a free fall covers "
            f"{100 * 9.81 * settings['displacement_s'] ** 2 / 2:.3g} cm in that time).",
        ]
    L.append("")
    titles = {
        "success_by_object.png": "Success by object",
        "max_slide.png": "How far objects slid",
        "failures.png": "Why lifts failed",
        "physical_metrics.png": "Physical metrics",
    }
    for p in plots:
        L += [f"## {titles.get(Path(p).name, Path(p).stem)}", "", f"![{Path(p).stem}]({p})", ""]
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
        if b["by_text"]:
            L += [f"## By instruction ({hand})", "", *_rate_table(b["by_text"], "instruction"), ""]
    if s["not_scored"]:
        L += ["## Not scored", "", "| entry | id | status | reason |", "|---:|---|---|---|"]
        for r in s["not_scored"]:
            L.append(f"| {r['entry']} | {_md(r['id'])} | {r['status']} | {_md(r['reason'])} |")
        L.append("")
    L += [
        "## Files",
        "",
        "- `results.jsonl`: one line per grasp, hand and trial (rerun the command to resume)",
        "- `summary.json`: the numbers above",
        "- `run.json`: the settings these results belong to",
        "- `score.log`: MuJoCo warnings and error tracebacks",
        "",
    ]
    path = out_dir / REPORT_NAME
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text("\n".join(L) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path
