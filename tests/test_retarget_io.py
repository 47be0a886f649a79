"""The fits file (save_fits / load_fits) and the ``semgrasp-env retarget`` command."""

from __future__ import annotations

import json

import numpy as np
import pytest
from semgrasp_env.retarget import FitsFileError
from semgrasp_env.retarget.samples import natural_mano_grasps

from semgrasp_env import retarget
from semgrasp_env.cli import main
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.grasp_io import save_grasps
from semgrasp_env.mano.kinematics import euler_to_rotvec
from semgrasp_env.paths import data_dir
from semgrasp_env.shadow.constants import JOINT_NAMES


@pytest.fixture(scope="module")
def fits():
    kp, _, _ = natural_mano_grasps(4, seed=4)
    out = retarget.to_shadow(kp)
    out[1] = out[1]._replace(id="second", object="mug")
    return out


def test_fits_round_trip_through_the_file(tmp_path, fits):
    path = retarget.save_fits(tmp_path / "fits.npz", fits)
    back = retarget.load_fits(path)
    assert len(back) == len(fits)
    assert [f.id for f in back] == ["0", "second", "2", "3"]
    assert back[1].object == "mug" and back[0].object is None
    for a, b in zip(fits, back, strict=True):
        np.testing.assert_array_equal(a.qpos, b.qpos)
        np.testing.assert_array_equal(a.residuals, b.residuals)
        np.testing.assert_array_equal(a.keypoints, b.keypoints)
        assert (a.iterations, a.unreachable) == (b.iterations, b.unreachable)
        assert a.max_limit_violation == b.max_limit_violation
    with np.load(path) as data:
        assert tuple(data["joint_names"]) == JOINT_NAMES
        assert json.loads(str(data["config"]))["max_iterations"] == 8
    assert retarget.load_fits(retarget.save_fits(tmp_path / "empty.npz", [])) == []


def test_bad_fits_files_are_clear_errors(tmp_path, fits):
    with pytest.raises(FitsFileError, match="no such fits file"):
        retarget.load_fits(tmp_path / "missing.npz")
    with pytest.raises(FitsFileError, match=r"\.npz"):
        retarget.save_fits(tmp_path / "fits.json", fits)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(FitsFileError, match="not a readable"):
        retarget.load_fits(junk)
    grasps = tmp_path / "grasps.npz"
    np.savez(grasps, joints=np.zeros((2, 21, 3)))
    with pytest.raises(FitsFileError, match="not a fitted-Shadow-grasps file"):
        retarget.load_fits(grasps)
    good = retarget.save_fits(tmp_path / "good.npz", fits)
    with np.load(good) as data:
        arrays = dict(data)
    broken = dict(arrays, qpos=arrays["qpos"][:, :27])
    np.savez(tmp_path / "broken.npz", **broken)
    with pytest.raises(FitsFileError, match="'qpos' has shape"):
        retarget.load_fits(tmp_path / "broken.npz")
    other = dict(arrays, joint_names=arrays["joint_names"][::-1])
    np.savez(tmp_path / "other.npz", **other)
    with pytest.raises(FitsFileError, match="another Shadow joint layout"):
        retarget.load_fits(tmp_path / "other.npz")
    nan = dict(arrays, qpos=np.where(np.arange(28) == 3, np.nan, arrays["qpos"]))
    np.savez(tmp_path / "nan.npz", **nan)
    with pytest.raises(FitsFileError, match="NaN"):
        retarget.load_fits(tmp_path / "nan.npz")


def _register(name: str, monkeypatch, tmp_path) -> None:
    """A registry entry for the CLI to name, in a registry of the test's own (one left in
    the session's registry, without a mesh, breaks later tests that list it)."""
    monkeypatch.setenv("SEMGRASP_ENV_DATA", str(tmp_path / "registry"))
    folder = data_dir("objects", name)
    (folder / "meta.json").write_text(json.dumps({"name": name}))


def test_cli_retargets_a_grasp_file(tmp_path, capsys, monkeypatch):
    _register("testbox", monkeypatch, tmp_path)
    _, euler, _ = natural_mano_grasps(3, seed=6)
    grasps = [
        ReferenceGrasp(
            id=f"g{i}",
            object="testbox",
            global_orient=np.array([0.1 * i, 0.2, 0.3]),
            transl=np.array([0.0, 0.01 * i, 0.02]),
            hand_pose=euler_to_rotvec(euler[i]).reshape(45),
        )
        for i in range(3)
    ]
    src = save_grasps(tmp_path / "grasps.json", grasps)
    out = tmp_path / "out" / "fits.npz"
    code = main(["retarget", str(src), "--out", str(out), "--quiet"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "retargeted 3 grasp(s)" in text and "fingertip residual" in text
    fits = retarget.load_fits(out)
    assert [f.id for f in fits] == ["g0", "g1", "g2"]
    assert all(f.object == "testbox" for f in fits)
    direct = retarget.to_shadow(grasps)
    for a, b in zip(direct, fits, strict=True):
        np.testing.assert_allclose(a.qpos, b.qpos, atol=1e-12)


def test_cli_bad_input_exits_2_with_a_message(tmp_path, capsys, monkeypatch):
    assert main(["retarget", str(tmp_path / "none.json"), "--out", str(tmp_path / "f.npz")]) == 2
    assert "no such grasp file" in capsys.readouterr().err
    _register("testbox", monkeypatch, tmp_path)
    src = save_grasps(
        tmp_path / "g.json", [ReferenceGrasp(id="a", object="testbox", joints=np.ones((21, 3)))]
    )
    assert main(["retarget", str(src), "--out", str(tmp_path / "f.txt")]) == 2
    assert ".npz" in capsys.readouterr().err
    assert main(["retarget", str(src), "--out", str(tmp_path / "f.npz"), "--max-iterations", "0"])
    assert "--max-iterations must be" in capsys.readouterr().err  # the CLI spelling
