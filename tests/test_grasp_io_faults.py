"""Grasp files that cannot be read at all (issue 19): truncated or corrupt .npz, random
bytes under every suffix, Latin-1 text. Each is one GraspFileError naming the file and
what is wrong, from the loaders, from `gym.make(grasps=...)` and from the CLI (exit 2)."""

from __future__ import annotations

import json
import os

import gymnasium as gym
import numpy as np
import pytest
from scoring_grasps import can_grasps

import semgrasp_env  # noqa: F401  (registers the environments)
from semgrasp_env.cli import main
from semgrasp_env.errors import GraspFileError
from semgrasp_env.grasp_io import load_grasps, load_grasps_partial, save_grasps
from semgrasp_env.scoring.envs import HAND_ENV_IDS


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("broken")
    rng = np.random.default_rng(0)
    save_grasps(d / "good.npz", can_grasps(2))
    good = (d / "good.npz").read_bytes()
    out = {}

    def put(name, data):
        (d / name).write_bytes(data)
        out[name] = d / name

    put("truncated.npz", good[: len(good) // 2])
    corrupt = bytearray(good)
    corrupt[200:260] = rng.integers(0, 256, 60, dtype=np.uint8).tobytes()
    put("corrupt.npz", bytes(corrupt))
    noise = rng.integers(0, 256, 4096, dtype=np.uint8).tobytes()
    for name in ("random.npz", "random.json", "random.jsonl"):
        put(name, noise)
    put("high.json", bytes(range(0x80, 0x100)) * 4)  # no NUL byte, not UTF-8
    save_grasps(d / "text.json", can_grasps(1))
    text = (d / "text.json").read_text().replace("hold the can", "tenir la canette à café")
    put("latin1.json", text.encode("latin-1"))
    put(
        "latin1.jsonl",
        json.dumps(json.loads(text)[0], ensure_ascii=False).encode("latin-1") + b"\n",
    )
    put("empty.npz", b"")
    buf = d / "array.npy"
    np.save(buf, np.zeros(3))
    put("array.npz", buf.read_bytes())
    bom = b"\xef\xbb\xbf" + (d / "text.json").read_bytes()
    put("bom.json", bom)
    return out


EXPECTED = {
    "truncated.npz": "a truncated or corrupt .npz archive",
    "corrupt.npz": "a truncated or corrupt .npz archive",
    "random.npz": "not an .npz file",
    "random.json": "a binary file",
    "random.jsonl": "a binary file",
    "high.json": "not UTF-8 text",
    "latin1.json": "looks like Latin-1",
    "latin1.jsonl": "looks like Latin-1",
    "empty.npz": "an empty file",
    "array.npz": "a single .npy array",
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_an_unreadable_file_is_one_clear_error(files, name):
    for load in (load_grasps, load_grasps_partial):
        with pytest.raises(GraspFileError) as info:
            load(files[name])
        message = str(info.value)
        assert EXPECTED[name] in message, message
        assert str(files[name]) in message and "\n" not in message
        assert "Python object arrays" not in message  # the old wrong reason for noise


def test_a_utf8_file_with_a_bom_loads(files):
    assert [g.id for g in load_grasps(files["bom.json"])] == ["can0"]


def test_gym_make_with_a_latin1_file_raises_the_same_error(files):
    with pytest.raises(GraspFileError, match="looks like Latin-1"):
        gym.make(HAND_ENV_IDS["mano"], grasps=str(files["latin1.json"]))


def test_an_unreadable_file_given_to_score_is_exit_2_and_one_line(files, tmp_path, capsys):
    for name in ("corrupt.npz", "random.jsonl", "latin1.json"):
        out = tmp_path / name
        code = main(["score", str(files[name]), "--out", str(out), "--quiet", "--pictures", "0"])
        err = capsys.readouterr().err
        assert code == 2, err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert str(files[name]) in err and EXPECTED[name] in err
        assert not out.exists()  # nothing was started, nothing pinned


def test_an_unreadable_grasp_file_is_a_clear_error(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root reads every file")
    path = tmp_path / "secret.json"
    path.write_text("[]")
    path.chmod(0)
    with pytest.raises(GraspFileError, match="cannot read the grasp file"):
        load_grasps(path)
