"""The report (issue 18, items 2 and 5): no plot can stop it, degenerate data is drawn and
said, and it says which grasps held and why not (per-grasp tables, failures first, when
and how a lift failed), per hand, with sparse instructions grouped."""

from __future__ import annotations

import json
import math

import pytest
from scoring_grasps import can_grasps

from semgrasp_env import score_grasps
from semgrasp_env.scoring import report
from semgrasp_env.scoring.report import (
    PLOTS,
    describe_failure,
    instruction_facets,
    plot_all,
    slide_axis_end,
    write_report,
)
from semgrasp_env.scoring.summary import summarize

FAST = {"workers": 1, "progress": False}


def rec(gid, *, hand="mano", success=True, text=None, obj="can", trial=0, **kw):
    r = {
        "id": gid,
        "entry": 0,
        "object": obj,
        "text": text,
        "hand": hand,
        "policy": "scripted",
        "protocol": "semgrasp",
        "trial": trial,
        "seed": trial,
        "status": "scored",
        "success": success,
        "lift_m": 0.1 if success else 0.002,
        "max_slide_m": 0.01 if success else 0.0415,
        "failure": None if success else "dropped",
        "seconds": 0.1,
        "formation_error_m": 0.01,
        "penetration_cm": 0.3,
        "intersection_cm3": 1.0,
        "displacement_cm": 0.5,
    }
    if not success:
        r.update(
            failure_phase="lift",
            failure_s=0.42,
            contacts_at_release=["thumb", "index", "middle"],
            contacts_lost=["thumb", "index"],
        )
    r.update(kw)
    return r


def _summary(records, hands=("mano",)):
    return summarize(records, hands=hands, policy="scripted", protocol="semgrasp", seed=0, trials=1)


DEGENERATE = {
    "all equal": [rec(f"g{i}", displacement_cm=10.4, penetration_cm=0.0) for i in range(5)],
    "all NaN": [rec(f"g{i}", penetration_cm=math.nan, displacement_cm=None) for i in range(3)],
    "one value": [rec("g0", success=False)],
    "all failed": [rec(f"g{i}", success=False, hand="shadow") for i in range(4)],
    "empty": [],
}


@pytest.mark.parametrize("case", sorted(DEGENERATE))
def test_degenerate_data_gets_every_plot(tmp_path, case):
    records = DEGENERATE[case]
    hands = ("shadow",) if case == "all failed" else ("mano",)
    summary = _summary(records, hands)
    failed = {}
    written = plot_all(records, summary, tmp_path, failed=failed)
    assert failed == {} and written == [f"plots/{p}" for p in PLOTS]
    for p in PLOTS:
        assert (tmp_path / "plots" / p).stat().st_size > 3000


def test_a_plot_that_fails_never_stops_the_summary_and_the_report(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise ValueError("Too many bins for data range. Cannot create 20 finite-sized bins.")

    monkeypatch.setattr(report, "plot_physical_metrics", broken)
    s = score_grasps(can_grasps(1), tmp_path, pictures=0, metrics=False, **FAST)
    assert s["plots_error"] == {"physical_metrics.png": "ValueError: Too many bins for data "
                                "range. Cannot create 20 finite-sized bins."}  # fmt: skip
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["plots_error"] == s["plots_error"]
    text = (tmp_path / "report.md").read_text()
    assert "## Plots not drawn" in text and "Too many bins" in text
    assert "plots/max_slide.png" in text and "plots/physical_metrics.png" not in text
    assert not (tmp_path / "plots" / "physical_metrics.png").exists()


def test_a_real_failure_says_when_and_how(tmp_path):
    # The test grasps of the can do not hold: a real failure, with its details.
    score_grasps(can_grasps(1), tmp_path, pictures=0, metrics=False, **FAST)
    (row,) = [json.loads(x) for x in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert row["status"] == "scored" and not row["success"]
    assert row["failure_phase"] in ("lift", "hold") and 0 < row["failure_s"] < 2.5
    assert row["contacts_at_release"] and set(row["contacts_lost"]) <= set(
        row["contacts_at_release"]
    )
    reason = describe_failure(row)
    assert f"in the {row['failure_phase']}" in reason and "s after release" in reason
    assert "grasps.csv" in (tmp_path / "report.md").read_text()
    csv = (tmp_path / "grasps.csv").read_text().splitlines()
    assert len(csv) == 2 and "after release" in csv[1]


def test_describe_failure():
    assert describe_failure(rec("g")) == ""
    assert describe_failure(rec("g", success=False)) == (
        "dropped: slid 4.15 cm and fell (rose only 0.20 cm) in the lift, 0.42 s after release; "
        "lost thumb, index (touching at release: thumb, index, middle)"
    )
    slid = rec("g", success=False, failure="slid", failure_phase="hold", contacts_lost=[])
    assert describe_failure(slid).startswith("slid 4.15 cm relative to the hand in the hold")
    assert describe_failure(slid).endswith("still touching with thumb, index, middle")
    sank = rec("g", success=False, lift_m=-0.0198)
    assert "fell (ended 1.98 cm below its release height)" in describe_failure(sank)
    early = rec("g", success=False, failure="not lifted", failure_phase="close", failure_s=None)
    assert "before the release" in describe_failure(early)
    unstable = rec("g", success=False, failure="unstable", contacts_lost=None)
    assert describe_failure(unstable).startswith("the simulation went unstable in the lift")
    deep = rec("g", success=False, failure="penetrating", grasp_penetration_cm=1.3)
    assert describe_failure(deep, 0.5) == (
        "held, but the grasp as given is 1.30 cm inside the object (rule: at most 0.5 cm)"
    )


def test_the_report_tables_every_grasp_per_hand_failures_first(tmp_path):
    texts = [
        f"grasp the {o} by its {p} with the whole hand from {d}"
        for o in ("mug", "cup", "pan")
        for p in ("handle", "body")
        for d in ("above", "the side", "below")
    ] + ["hold the mug with the thumb and index finger from above"] * 2
    records = []
    for hand in ("mano", "shadow"):
        for i, text in enumerate(texts):
            ok = (i % 3 != 0) if hand == "mano" else (i % 5 == 0)
            records.append(rec(f"g{i}", hand=hand, text=text, success=ok, obj=text.split()[2]))
    summary = _summary(records, ("mano", "shadow"))
    pictures = [report.Picture("mano", "g3", "mug", False, "dropped", "pictures/a.png", "b.png")]
    write_report(tmp_path, summary, [], pictures, records=records)
    text = (tmp_path / "report.md").read_text()
    for hand in ("mano", "shadow"):
        section = text.split(f"### {hand}: ")[1].split("\n\n")[1]
        rows = [line for line in section.splitlines() if line.startswith("| `g")]
        assert len(rows) == len(texts)  # every grasp
        verdicts = [line.split(" | ")[3] for line in rows]
        first_held = verdicts.index("held")
        assert all(v == "**failed**" for v in verdicts[:first_held])  # failures first
        assert all(v == "held" for v in verdicts[first_held:])
    assert "0.42 s after release; lost thumb, index" in text
    assert "[before](pictures/a.png) · [after](b.png)" in text
    # 19 instructions of n = 1 or 2 per hand: grouped by what they ask for, not 19 rows.
    by_text = text.split("## By instruction (mano)")[1].split("## By object")[0]
    assert "19 different instructions" in by_text
    for facet in ("intention", "part", "fingers", "direction"):
        assert f"### {facet} (mano)" in by_text
    assert "| handle | 9 |" in by_text and "| above | 8 |" in by_text
    assert "| grasp the mug by its handle" not in by_text


def test_instruction_facets():
    assert instruction_facets("grasp the mug by its handle with the whole hand from the side") == {
        "intention": "grasp",
        "part": "handle",
        "fingers": "whole hand",
        "direction": "side",
    }
    assert instruction_facets("pick up the pen") == {"intention": "pick up"}


def test_slide_axis_ends_near_the_largest_slide():
    assert slide_axis_end([4.1, 4.2, 4.4, 0.5], 4.0) == pytest.approx(5.06)
    assert slide_axis_end([0.2, 0.5], 4.0) == 5.0  # the limit line still shows
    assert slide_axis_end([30.0], 4.0) == 12.0  # capped: the last bin holds the rest
    assert slide_axis_end([], 4.0) == 5.0
