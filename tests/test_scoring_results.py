"""results.jsonl (resume, torn lines, no duplicates), run.json, and the summary."""

from __future__ import annotations

import json

import pytest

from semgrasp_env.scoring.results import (
    RECORD_FIELDS,
    ResultsError,
    ResultsStore,
    check_manifest,
)
from semgrasp_env.scoring.summary import summarize, wilson_interval


def rec(gid, trial=0, *, hand="mano", success=True, obj="can", text=None, **kw):
    r = {
        "id": gid,
        "entry": int(gid[1:]) if gid[1:].isdigit() else 0,
        "object": obj,
        "text": text,
        "hand": hand,
        "policy": "scripted",
        "protocol": "semgrasp",
        "trial": trial,
        "seed": trial,
        "status": "scored",
        "success": success,
        "lift_m": 0.1 if success else 0.0,
        "max_slide_m": 0.01 if success else 0.08,
        "failure": None if success else "slid",
        "seconds": 0.1,
    }
    r.update(kw)
    return r


def test_store_appends_resumes_and_skips_duplicates(tmp_path):
    with ResultsStore.open(tmp_path) as store:
        assert store.append(rec("g0"))
        assert store.append(rec("g1", success=False))
        assert not store.append(rec("g0"))  # same grasp, hand, trial: skipped
        assert store.append(rec("g0", trial=1))
    with ResultsStore.open(tmp_path) as store:
        assert store.repaired == 0
        assert store.done() == {("g0", "mano", 0), ("g1", "mano", 0), ("g0", "mano", 1)}
        assert not store.append(rec("g1", success=True))
        assert store.append(rec("g1", hand="shadow"))
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert len(lines) == 4
    rows = [json.loads(line) for line in lines]
    assert all(list(r) == list(RECORD_FIELDS) for r in rows)
    assert rows[1]["success"] is False and rows[1]["failure"] == "slid"


def test_torn_last_line_is_cut_and_redone(tmp_path):
    with ResultsStore.open(tmp_path) as store:
        store.append(rec("g0"))
        store.append(rec("g1"))
    path = tmp_path / "results.jsonl"
    good = path.read_bytes()
    path.write_bytes(good + b'{"id": "g2", "entry": 2, "obj')  # a writer killed mid-line
    with ResultsStore.open(tmp_path) as store:
        assert store.repaired == len(b'{"id": "g2", "entry": 2, "obj')
        assert len(store) == 2
        assert store.append(rec("g2"))
    assert [json.loads(x)["id"] for x in path.read_text().splitlines()] == ["g0", "g1", "g2"]
    # A complete JSON line that lost only its newline is also redone, not kept twice.
    path.write_bytes(path.read_bytes()[:-1])
    with ResultsStore.open(tmp_path) as store:
        assert len(store) == 2 and store.append(rec("g2"))
    assert len(path.read_text().splitlines()) == 3


def test_a_foreign_file_is_refused(tmp_path):
    (tmp_path / "results.jsonl").write_text('{"id": "g0"}\nnot json\n{"a": 1}\n')
    with pytest.raises(ResultsError, match="line 1: not a result line"):
        ResultsStore.open(tmp_path)


def test_nan_is_written_as_null(tmp_path):
    with ResultsStore.open(tmp_path) as store:
        store.append(rec("g0", displacement_cm=float("nan")))
        with pytest.raises(ValueError, match="unknown result fields"):
            store.append(rec("g1", colour="red"))
    assert json.loads((tmp_path / "results.jsonl").read_text())["displacement_cm"] is None


def test_manifest_refuses_another_run(tmp_path):
    check_manifest(tmp_path, {"policy": "scripted", "seed": 0})
    check_manifest(tmp_path, {"policy": "scripted", "seed": 0})  # a rerun: fine
    with pytest.raises(ResultsError, match=r"seed: 0 there, 1 now.*another --out"):
        check_manifest(tmp_path, {"policy": "scripted", "seed": 1})


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(0, 4) == (0.0, pytest.approx(0.4899, abs=1e-4))
    assert wilson_interval(5, 5)[1] == 1.0
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(500, 1000)
    assert (lo, hi) == (pytest.approx(0.4691, abs=1e-4), pytest.approx(0.5309, abs=1e-4))
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_summary_groups_rates_and_means():
    records = [
        rec("g0", text="hold it", penetration_cm=0.2, intersection_cm3=1.0, displacement_cm=2.0),
        rec(
            "g0",
            trial=1,
            success=False,
            text="hold it",
            penetration_cm=0.2,
            intersection_cm3=1.0,
            displacement_cm=2.0,
        ),
        rec("g1", obj="mug", penetration_cm=0.6, intersection_cm3=3.0, displacement_cm=None),
        rec("g1", obj="mug", hand="shadow", success=False),
        rec("g9", trial=5),  # beyond the trials asked for: ignored
        {
            **rec("e3"),
            "status": "rejected",
            "trial": None,
            "success": False,
            "failure": "invalid: bad transl",
        },
        {
            **rec("e3", hand="shadow"),
            "status": "rejected",
            "trial": None,
            "success": False,
            "failure": "invalid: bad transl",
        },
        {**rec("g4"), "status": "error", "success": False, "failure": "error: boom"},
    ]
    s = summarize(records, hands=["mano"], policy="scripted", protocol="semgrasp", seed=0, trials=2)
    assert (s["n"], s["successes"], s["n_grasps"]) == (3, 2, 2)
    assert s["success_rate"] == pytest.approx(2 / 3)
    assert s["ci95"] == pytest.approx(list(wilson_interval(2, 3)))
    assert s["by_object"]["can"]["n"] == 2 and s["by_object"]["mug"]["success_rate"] == 1.0
    assert s["by_text"] == {
        "hold it": {
            "n": 2,
            "successes": 1,
            "success_rate": 0.5,
            "ci95": list(wilson_interval(1, 2)),
        }
    }
    assert s["failures"] == {"slid": 1}
    # Metrics are per grasp (g0 counts once although it has two trials).
    assert s["metrics"]["penetration_cm"]["mean"] == pytest.approx(0.4)
    assert s["metrics"]["intersection_cm3"]["mean"] == pytest.approx(2.0)
    assert s["metrics"]["displacement_cm"]["mean"] == pytest.approx(2.0)
    assert s["metrics"]["displacement_unstable"] == 1
    assert (s["rejected"], s["errors"]) == (1, 1)
    assert [r["status"] for r in s["not_scored"]] == ["rejected", "error"]
    assert s["hand"] == "mano" and list(s["by_hand"]) == ["mano"]
    both = summarize(
        records, hands=["mano", "shadow"], policy="scripted", protocol="semgrasp", seed=0, trials=2
    )
    assert both["hand"] == "both" and both["n"] == 4 and both["by_hand"]["shadow"]["n"] == 1
    assert both["rejected"] == 1  # one entry, whatever the number of hands
    json.dumps(both, allow_nan=False)


def test_a_short_write_is_cut_off_at_once_and_the_lines_before_stay(tmp_path, monkeypatch):
    """A full disk takes part of a line: the part is cut off again, the error names the
    file and the errno, and the store goes on once there is space."""
    import os

    import semgrasp_env.scoring.results as results_mod

    path = tmp_path / "results.jsonl"
    with ResultsStore.open(tmp_path) as store:
        store.append(rec("g0"))
        before = path.read_bytes()
        real = os.write
        with monkeypatch.context() as patch:
            patch.setattr(
                results_mod.os, "write", lambda fd, data: real(fd, data[: len(data) // 2])
            )
            with pytest.raises(ResultsError) as info:
                store.append(rec("g1"))
        message = str(info.value)
        assert f"{path}: No space left on device (ENOSPC)" in message
        assert "the 1 lines written before are intact" in message
        assert path.read_bytes() == before
        assert store.append(rec("g1"))
    assert [json.loads(x)["id"] for x in path.read_text().splitlines()] == ["g0", "g1"]


def test_a_retried_error_line_supersedes_the_old_one(tmp_path):
    from semgrasp_env.scoring.results import MAX_ATTEMPTS

    error = rec("g1", status="error", success=False, failure="error: worker process died")
    with ResultsStore.open(tmp_path) as store:
        store.extend([rec("g0"), error])
        assert store.finished() == {("g0", "mano", 0)}  # the error line is run again
    for attempt in range(2, MAX_ATTEMPTS + 1):
        with ResultsStore.open(tmp_path) as store:
            assert store.append(error)  # it failed again
            assert store.records()[-1]["attempts"] == attempt
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert len(lines) == 2  # compacted: one line per key
    with ResultsStore.open(tmp_path) as store:
        assert store.finished() == {("g0", "mano", 0), ("g1", "mano", 0)}  # no more retries
        assert [r["id"] for r in store.exhausted()] == ["g1"]
        assert not store.append(rec("g1"))
    # A file with a superseded line left by a killed run is compacted at the next open.
    path = tmp_path / "results.jsonl"
    first = json.loads(lines[1])
    path.write_text(lines[0] + "\n" + json.dumps(dict(first, attempts=1)) + "\n" + lines[1] + "\n")
    with ResultsStore.open(tmp_path) as store:
        assert len(store) == 2 and store.records()[1]["attempts"] == MAX_ATTEMPTS
    assert len(path.read_text().splitlines()) == 2
