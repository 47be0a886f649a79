"""The CLI's shared conventions: bundled grasp sets by name, partly bad files processed
around their bad entries, help texts, the CLI's own spelling in errors, `objects remove`."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from semgrasp_env import retarget
from semgrasp_env.cli import build_parser, main
from semgrasp_env.cli._common import cli_spelling
from semgrasp_env.errors import GraspFileError
from semgrasp_env.grasp_io import load_grasps, save_grasps
from semgrasp_env.objects import object_names
from semgrasp_env.paths import BUNDLED_GRASP_SETS, asset_path, grasp_file

# The score subcommand belongs to the scoring CLI (semgrasp_env/cli/score.py).
MINE = ("demo", "objects", "retarget", "synthesize", "annotate", "dataset", "train", "distil")


# -- grasp files by name ---------------------------------------------------------------


def test_bundled_sets_resolve_by_name(tmp_path, monkeypatch):
    for name in ("default", "train", "heldout"):
        assert grasp_file(name) == asset_path("grasps", f"{name}.npz")
        assert grasp_file(f"{name}.npz") == grasp_file(name)
        assert load_grasps(grasp_file(name))
    assert set(BUNDLED_GRASP_SETS) == {"default", "train", "heldout"}
    monkeypatch.chdir(tmp_path)
    save_grasps("train.npz", load_grasps(grasp_file("heldout"))[:1])
    assert grasp_file("train.npz").resolve() == tmp_path / "train.npz"  # a file wins


def test_unknown_names_list_the_bundled_sets(tmp_path):
    with pytest.raises(GraspFileError, match="Bundled sets: default, train, heldout"):
        grasp_file("nosuch.npz")
    with pytest.raises(GraspFileError, match="Did you mean the bundled set 'train'"):
        grasp_file("trian")
    with pytest.raises(GraspFileError, match="write just 'heldout'"):
        grasp_file("assets/grasps/heldout.npz")  # a source checkout's path, from elsewhere
    with pytest.raises(GraspFileError, match="not a file"):
        grasp_file(tmp_path)


# -- partly bad files -------------------------------------------------------------------


def _mixed_file(tmp_path, obj="ball", n=2):
    """n good grasps of ``obj`` and two bad entries (a short hand_pose, an unknown object)."""
    good = [g for g in load_grasps(grasp_file("default")) if g.object == obj][:n]
    path = save_grasps(tmp_path / "mixed.json", good)
    entries = json.loads(path.read_text())
    short = dict(entries[0], id="short", hand_pose=entries[0]["hand_pose"][:44])
    teapot = dict(entries[0], id="tea", object="teapot")
    path.write_text(json.dumps([entries[0], short, *entries[1:], teapot]))
    return path, good


def test_retarget_processes_the_good_entries_and_lists_the_bad(tmp_path, capsys):
    path, good = _mixed_file(tmp_path)
    out = tmp_path / "fits.npz"
    code = main(["retarget", str(path), "--out", str(out), "--no-progress"])
    captured = capsys.readouterr()
    assert code == 1, captured.err
    assert [f.id for f in retarget.load_fits(out)] == [g.id for g in good]
    assert "rejected 2 of 4 entries" in captured.err
    assert "entry 1 (short)" in captured.err and "entry 3 (tea)" in captured.err
    assert "teapot" in captured.err and "Traceback" not in captured.err
    # Nothing valid: exit 2, nothing written.
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([json.loads(path.read_text())[1]]))
    assert main(["retarget", str(bad), "--out", str(tmp_path / "none.npz")]) == 2
    assert "none of its 1 entries is valid" in capsys.readouterr().err
    assert not (tmp_path / "none.npz").exists()


def test_retarget_takes_a_bundled_set_by_name(tmp_path, capsys):
    out = tmp_path / "fits.npz"
    assert main(["retarget", "heldout", "--out", str(out), "--quiet"]) == 0  # hidden alias
    assert len(retarget.load_fits(out)) == len(load_grasps(grasp_file("heldout")))
    capsys.readouterr()


def test_annotate_processes_the_good_entries_with_a_progress_bar(tmp_path, capsys):
    path, good = _mixed_file(tmp_path, n=1)
    entries = json.loads(path.read_text())
    joints = {"id": "kp", "object": "ball", "joints": np.zeros((21, 3)).tolist()}
    path.write_text(json.dumps([*entries, joints]))
    notes = tmp_path / "notes.jsonl"
    texts = tmp_path / "texts.json"
    code = main(["annotate", str(path), "--out", str(notes), "--grasps-out", str(texts)])
    captured = capsys.readouterr()
    assert code == 1, captured.err
    assert "annotating" in captured.err  # the progress bar
    assert [json.loads(x)["id"] for x in notes.read_text().splitlines()] == [good[0].id]
    assert [g.id for g in load_grasps(texts)] == [good[0].id]
    assert "rejected 3 of 4 entries" in captured.err
    assert "grasp kp: grasp 'kp' is in the joints form" in captured.err
    assert main(["annotate", str(path), "--no-progress"]) == 1
    assert "annotating" not in capsys.readouterr().err


# -- help -------------------------------------------------------------------------------


def _subparsers(parser):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield name, sub
                for child, subsub in _subparsers(sub):
                    yield f"{name} {child}", subsub


@pytest.mark.parametrize("command", [*MINE, "objects add", "objects remove", "score"])
def test_help_is_complete_and_literal(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*command.split(), "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    if command == "score" and "%%" in text:
        pytest.xfail("semgrasp_env/cli/score.py's description prints a literal '95 %%'")
    assert "%%" not in text and "%(" not in text
    assert "--quiet" not in text  # a hidden alias of --no-progress
    parsers = dict(_subparsers(build_parser()))
    for action in parsers[command]._actions:
        if action.option_strings:
            assert action.help, (command, action.option_strings)  # SUPPRESS: hidden


def test_progress_flag_is_spelt_one_way():
    import argparse

    parsers = dict(_subparsers(build_parser()))
    for name in ("retarget", "synthesize", "annotate", "train", "demo", "objects add", "dataset"):
        actions = {f: a for a in parsers[name]._actions for f in a.option_strings}
        assert actions["--no-progress"].dest == actions["--quiet"].dest == "no_progress", name
        assert actions["--quiet"].help == argparse.SUPPRESS


def test_demo_and_score_render_the_same_number_of_pictures():
    parsers = dict(_subparsers(build_parser()))
    defaults = {n: parsers[n].get_default("pictures") for n in ("demo", "score")}
    assert defaults["demo"] == defaults["score"] == 4


# -- the CLI's spelling in errors -------------------------------------------------------


def test_python_spelling_becomes_the_cli_spelling():
    assert cli_spelling("use scale=0.001 (largest", ["--scale"]) == "use --scale 0.001 (largest"
    assert "objects add MESH --name NAME --scale 0.001" in cli_spelling("use scale=0.001", [])
    msg = "object 'x' is already registered (p); pass overwrite=True (CLI: --force) to replace it"
    assert cli_spelling(msg, ["--force"]).endswith("; use --force to replace it")
    assert cli_spelling("a (2 of 3 entries are invalid; load_grasps_partial() loads the valid "
                        "ones)") == "a (2 of 3 entries are invalid)"  # fmt: skip


def _box_mm(path):
    trimesh.creation.box((60.0, 40.0, 30.0)).export(path)  # millimetres, read as metres


def test_objects_errors_name_the_flags(tmp_path, capsys):
    _box_mm(tmp_path / "box.stl")
    assert main(["objects", "add", str(tmp_path / "box.stl"), "--name", "mm_box"]) == 2
    err = capsys.readouterr().err
    assert "--scale 0.001" in err and "scale=" not in err
    argv = ["objects", "add", str(tmp_path / "box.stl"), "--name", "mm_box", "--scale", "0.001"]
    assert main([*argv, "--no-progress"]) == 0
    capsys.readouterr()
    assert main([*argv, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "use --force to replace it" in err and "overwrite=True" not in err
    assert main([*argv, "--no-progress", "--force"]) == 0
    # synthesize has no --scale: the hint is to register the mesh.
    assert main(["synthesize", str(tmp_path / "box.stl"), "--out", str(tmp_path / "g.json")]) == 2
    assert "semgrasp-env objects add MESH --name NAME --scale 0.001" in capsys.readouterr().err
    assert main(["objects", "remove", "mm_box"]) == 0


def test_objects_remove(tmp_path, capsys, monkeypatch):
    # A registry of its own: the message lists every registered object, and other tests'
    # objects in the session's registry would be listed too.
    monkeypatch.setenv("SEMGRASP_ENV_DATA", str(tmp_path / "data"))
    _box_mm(tmp_path / "box.stl")
    for name in ("rm_a", "rm_b"):
        argv = ["objects", "add", str(tmp_path / "box.stl"), "--name", name, "--scale", "0.001"]
        assert main([*argv, "--no-progress"]) == 0
    assert {"rm_a", "rm_b"} <= set(object_names())
    capsys.readouterr()
    assert main(["objects", "remove", "rm_a", "mug"]) == 2  # checked first: nothing removed
    assert "'mug' is a bundled object" in capsys.readouterr().err
    assert {"rm_a", "rm_b"} <= set(object_names())
    assert main(["objects", "remove", "rm_c"]) == 2
    err = capsys.readouterr().err
    assert "no registered object 'rm_c' (did you mean" in err and "registered: rm_a, rm_b" in err
    assert main(["objects", "remove", "rm_a", "rm_b"]) == 0
    assert "removed 'rm_a'" in capsys.readouterr().out
    assert not {"rm_a", "rm_b"} & set(object_names())
    assert (tmp_path / "box.stl").exists()  # the source mesh is the user's


# -- train checks its files first -------------------------------------------------------


def test_train_checks_the_grasp_files_before_anything_else(tmp_path, capsys):
    code = main(["train", "--hand", "mano", "--grasps", "nosuch.npz", "--out", str(tmp_path)])
    captured = capsys.readouterr()
    assert code == 2 and "training" not in captured.out
    assert "nosuch.npz: no such grasp file" in captured.err and "heldout" in captured.err
    code = main(["train", "--hand", "mano", "--grasps", "train", "--eval-grasps", "heldot",
                 "--out", str(tmp_path / "run")])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 2 and "training" not in captured.out
    assert "Did you mean the bundled set 'heldout'" in captured.err
    assert not (tmp_path / "run").exists()


def test_a_ctrl_c_python_could_not_raise_is_delivered_again(monkeypatch, capsys):
    """A Ctrl-C landing in a ``__del__`` (or an import-lock callback) is not printed as
    "Exception ignored ... KeyboardInterrupt" and lost: the command ends interrupted."""
    import signal
    import sys
    import time

    import semgrasp_env.cli.objects as objects_cli

    class Interrupted:
        def __del__(self):
            raise KeyboardInterrupt

    def run(args):
        Interrupted()  # dropped at once: its KeyboardInterrupt is unraisable
        time.sleep(5.0)  # the re-delivered SIGINT ends this (50 ms later)
        return 0

    monkeypatch.setattr(objects_cli, "_list", run)
    before = sys.unraisablehook
    # Python's handler, as under a terminal: a job a non-interactive shell puts in the
    # background starts with SIGINT ignored, and an ignored SIGINT is delivered to no one.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        assert main(["objects", "list"]) == 130
    finally:  # main ignores SIGINT after one; the later tests need the handler they had
        signal.signal(signal.SIGINT, previous)
    err = capsys.readouterr().err
    assert "Exception ignored" not in err and "KeyboardInterrupt" not in err
    assert err.strip() == "semgrasp-env objects: interrupted"
    assert sys.unraisablehook is before  # put back


def test_dataset_refuses_half_a_dexycb_source_and_bad_counts(tmp_path, capsys):
    assert main(["dataset", str(tmp_path / "d"), "--dexycb", "labels.pkl", "--no-progress"]) == 2
    assert "--dexycb and --meshes go together" in capsys.readouterr().err
    assert main(["dataset", str(tmp_path / "d"), "--per-object", "0", "--no-progress"]) == 2
    assert "--per-object must be at least 1" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()  # nothing was made
