"""Every code block of the README and of docs/ runs.

Per page (README.md, docs/**/*.md), in a fresh temporary folder, in the order they appear:

- ```python blocks run in one namespace per page (a block may use what an earlier one made);
- ```bash blocks: each line that starts with ``semgrasp-env`` runs through the CLI's
  ``main`` in this process and must exit 0 (other lines, such as ``make``, are not run);
- a block right after ``<!-- file: NAME -->`` is written to NAME, in the folder of every
  page (so a page may use the example file another page shows);
- ``<!-- skip-test: reason -->`` right before a block skips it (long runs only, sparingly);
  ``<!-- xfail-test: reason -->`` runs it and, if it fails, marks the page as an expected
  failure with that reason once the other blocks have run.

Snippets that simulate use tiny inputs, and scoring runs in this process (one worker), so
the whole file runs in about a minute on two cores.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path
from typing import NamedTuple

import pytest
from conftest import REPO

PAGES = [REPO / "README.md", *sorted(p for p in (REPO / "docs").rglob("*.md"))]
_FENCE = re.compile(r"^```(\w*)\s*$")
_MARKER = re.compile(r"^<!--\s*(skip-test|xfail-test|file):\s*(.+?)\s*-->\s*$")
MAX_SKIPS = 6


class Block(NamedTuple):
    page: Path
    line: int
    lang: str
    code: str
    marker: tuple[str, str] | None


def blocks(page: Path) -> list[Block]:
    """The fenced code blocks of a page, with the marker comment right before each."""
    out: list[Block] = []
    lines = page.read_text(encoding="utf-8").splitlines()
    i, marker = 0, None
    while i < len(lines):
        m = _MARKER.match(lines[i])
        fence = _FENCE.match(lines[i])
        if m:
            marker = (m.group(1), m.group(2))
        elif fence and fence.group(1):
            start = i + 1
            j = start
            while not lines[j].startswith("```"):
                j += 1
            out.append(Block(page, start, fence.group(1), "\n".join(lines[start:j]), marker))
            marker, i = None, j
        elif lines[i].strip():
            marker = None
        i += 1
    return out


def all_blocks() -> list[Block]:
    return [b for page in PAGES for b in blocks(page)]


def _shell_lines(code: str) -> list[list[str]]:
    """``semgrasp-env`` command lines of a bash block, as argument lists."""
    joined = code.replace("\\\n", " ")
    commands = []
    for line in joined.splitlines():
        words = shlex.split(line, comments=True)
        if words and words[0] == "semgrasp-env":
            commands.append(words[1:])
    return commands


def _run(block: Block, namespace: dict) -> None:
    if block.lang == "python":
        exec(compile(block.code, f"{block.page.name}:{block.line}", "exec"), namespace)
    elif block.lang == "bash":
        from semgrasp_env.cli import main

        for argv in _shell_lines(block.code):
            try:
                code = main(argv)
            except SystemExit as exc:  # --help
                code = exc.code
            assert code == 0, f"{block.page.name}:{block.line}: semgrasp-env {shlex.join(argv)}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_code_blocks_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    # The snippets' inputs are a few grasps: scoring them in this process is faster than
    # starting a worker process per core (which is what the default does for users).
    monkeypatch.setattr("semgrasp_env.scoring.score.default_workers", lambda: 1, raising=False)
    for b in all_blocks():
        if b.marker and b.marker[0] == "file":
            (tmp_path / b.marker[1]).write_text(b.code + "\n", encoding="utf-8")
    namespace: dict = {"__name__": "__main__"}
    expected_failures = []
    ran = 0
    for b in blocks(page):
        kind = b.marker[0] if b.marker else None
        if kind == "skip-test" or b.lang not in ("python", "bash"):
            continue
        if kind == "xfail-test":
            try:
                _run(b, namespace)
            except Exception as exc:
                expected_failures.append(f"{b.page.name}:{b.line}: {b.marker[1]} ({exc})")
            continue
        _run(b, namespace)
        ran += 1
    if expected_failures:
        pytest.xfail("; ".join(expected_failures))


def test_markers_are_rare_and_say_why():
    skipped = [b for b in all_blocks() if b.marker and b.marker[0] == "skip-test"]
    assert len(skipped) <= MAX_SKIPS, [f"{b.page.name}:{b.line}" for b in skipped]
    assert all(len(b.marker[1]) > 10 for b in skipped)
    runnable = [b for b in all_blocks() if b.lang in ("python", "bash") and b not in skipped]
    assert len(runnable) >= 20  # the pages are mostly runnable


def test_the_literal_grasp_file_loads_and_is_the_same_everywhere(tmp_path):
    from semgrasp_env import load_grasps

    files = [b for b in all_blocks() if b.marker == ("file", "my_grasps.json")]
    assert {b.page.name for b in files} >= {"README.md", "format.md"}
    assert len({b.code for b in files}) == 1, "the example differs between pages"
    path = tmp_path / "my_grasps.json"
    path.write_text(files[0].code)
    grasps = load_grasps(path)
    assert [g.object for g in grasps] == ["mug", "mug"] and all(g.form == "mano" for g in grasps)
    assert json.loads(files[0].code)[0]["id"] == grasps[0].id


def test_readme_is_short_and_its_links_resolve():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200 and len(text) <= 12_000
    assert "DESIGN.md" not in text
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if "://" not in target:
            assert (REPO / target).exists(), target


def test_docs_name_no_missing_file_or_private_path():
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        assert "shared/DESIGN.md" not in text, page
        assert "from semgrasp_env.envs import PhysicsConfig" not in text, page


def test_the_format_spec_lists_fields_the_scorer_writes():
    from semgrasp_env.scoring.results import RECORD_FIELDS

    spec = (REPO / "docs" / "format.md").read_text(encoding="utf-8")
    table = spec.split("## Scoring output", 1)[1].split("Lines may carry", 1)[0]
    documented = set(re.findall(r"`([a-z_0-9]+)`", table.split("| --- | --- |", 1)[1]))
    documented -= {"scored", "rejected", "error", "failure", "unstable", "dropped", "slid"}
    documented -= {"penetrating"}
    assert documented <= set(RECORD_FIELDS) | {"failure"}, documented - set(RECORD_FIELDS)
