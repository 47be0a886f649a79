"""`semgrasp-env demo`: the bundled default grasps beside broken copies, in a named folder."""

from __future__ import annotations

import json

from semgrasp_env.cli import main
from semgrasp_env.cli.demo import BROKEN_COPIES, DEFAULT_OUT, demo_grasps


def test_demo_grasps_are_originals_then_one_broken_copy_each():
    grasps = demo_grasps(4)
    originals, copies = grasps[:4], grasps[4:]
    assert [c.id.split("~")[0] for c in copies] == [g.id for g in originals]
    assert [c.id.split("~")[1] for c in copies] == ["open50", "t30mm", "open50", "t30mm"]
    assert set(BROKEN_COPIES) == {"open50", "t30mm"}


def test_demo_writes_into_the_folder_it_names_and_shows_both_verdicts(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    argv = ["demo", "--limit", "2", "--workers", "1", "--pictures", "0", "--no-progress"]
    assert main(argv) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    folder = tmp_path / DEFAULT_OUT
    assert {"results.jsonl", "summary.json", "report.md"} <= {p.name for p in folder.iterdir()}
    rows = [json.loads(x) for x in (folder / "results.jsonl").read_text().splitlines()]
    assert len(rows) == 4 and json.loads((folder / "summary.json").read_text())["n"] == 4
    assert "originals" in out and "fingers opened half way" in out
    assert "wrist 3 cm back from the object" in out and f"report: {DEFAULT_OUT}/report.md" in out
    # A newcomer sees both verdicts (the broken copies are made to fail).
    assert {r["success"] for r in rows} == {True, False}
    # Another demo into the same folder is refused, with the way out; --force starts over.
    assert main([*argv[:2], "1", *argv[3:]]) == 2
    assert "--force to empty that one" in capsys.readouterr().err
    assert main([*argv[:2], "1", *argv[3:], "--force", "--out", DEFAULT_OUT]) == 0
    rows = (folder / "results.jsonl").read_text().splitlines()
    assert len(rows) == 2
