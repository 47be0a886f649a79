"""A policy trained for one hand is refused for the other before anything runs."""

from __future__ import annotations

import json
import zipfile

import pytest

from semgrasp_env.errors import ConfigError
from semgrasp_env.scoring import score_grasps
from semgrasp_env.scoring.policy import policy_hand, resolve_policy


def _model(folder, action_size, hand=None):
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "model.zip"
    data = {"action_space": {":type:": "Box", "_shape": [action_size]}}
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("data", json.dumps(data))
        zf.writestr("policy.pth", b"weights")
    if hand is not None:
        (folder / "policy.json").write_text(json.dumps({"hand": hand}))
    return path


def test_the_hand_is_told_by_policy_json_or_the_action_size(tmp_path):
    assert policy_hand(resolve_policy(_model(tmp_path / "a", 51), "mano")) == "mano"
    assert policy_hand(resolve_policy(_model(tmp_path / "b", 24), "shadow")) == "shadow"
    # policy.json wins over the action size; an unknown size cannot be told.
    assert policy_hand(resolve_policy(_model(tmp_path / "c", 7, hand="shadow"), "shadow")) == (
        "shadow"
    )
    assert policy_hand(resolve_policy(_model(tmp_path / "d", 7), "mano")) is None


def test_a_checkpoint_is_told_by_its_run_folders_policy_json(tmp_path):
    """policies.load reads policy.json beside the model or one folder up (a checkpoint or
    best/ model of a run folder); the hand check reads the same file."""
    from semgrasp_env.policies import layout

    run = tmp_path / "run"
    best = _model(run / layout.BEST_DIR, 7)  # an action size that tells nothing
    (run / layout.METADATA).write_text(json.dumps({"hand": "shadow"}))
    assert policy_hand(resolve_policy(best, "shadow")) == "shadow"
    files = layout.policy_files(best)
    assert files.metadata_file() == run / layout.METADATA
    assert files.existing() == (best, run / layout.METADATA)
    (best.parent / layout.METADATA).write_text(json.dumps({"hand": "mano"}))  # nearer wins
    assert policy_hand(resolve_policy(best, "mano")) == "mano"


def test_a_policy_of_the_other_hand_is_a_usage_error_before_any_work(tmp_path):
    mano_run = _model(tmp_path / "runs" / "mano", 51, hand="mano").parent
    with pytest.raises(ConfigError, match=r"trained for the mano hand.*--hand shadow"):
        resolve_policy(mano_run, "shadow")
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match="trained for the mano hand"):
        score_grasps("default", out, hand="shadow", policy=str(mano_run), progress=False)
    assert not (out / "results.jsonl").exists()  # nothing ran
