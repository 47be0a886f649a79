"""Training data at scale (semgrasp_env.policies.dataset)."""

from __future__ import annotations

import dataclasses

import pytest
from semgrasp_env.policies.dataset import DatasetConfig, build_dataset, split_objects
from semgrasp_env.policies.errors import ConfigError

from semgrasp_env import load_grasps
from semgrasp_env.synthesis import SynthesisConfig


def test_split_objects_is_disjoint_complete_and_seeded():
    names = [f"o{i}" for i in range(20)] + ["o3"]
    split = split_objects(names, 3, 5, seed=0)
    assert [len(split[s]) for s in ("train", "val", "test")] == [12, 3, 5]
    assert sorted(n for part in split.values() for n in part) == sorted(set(names))
    assert split_objects(list(reversed(names)), 3, 5, seed=0) == split
    assert split_objects(names, 3, 5, seed=1) != split
    with pytest.raises(ConfigError, match="cannot be split"):
        split_objects(names[:8], 3, 5, seed=0)


def test_bad_configs_are_named():
    with pytest.raises(ConfigError, match="train_per_object"):
        DatasetConfig(train_per_object=0)
    with pytest.raises(ConfigError, match="synthesis"):
        DatasetConfig(synthesis={"batch": 4})
    with pytest.raises(ConfigError, match="both"):
        build_dataset("unused", DatasetConfig(), dexycb_labels="labels.pkl")


def test_build_writes_splits_by_object_and_resumes(tmp_path):
    # Real synthesis, made small: one training object (2 references), one test object
    # whose synthesis cannot find 40 references in one round of 4 (listed as failed).
    synthesis = SynthesisConfig(physics_check="none", batch=8, iterations=120, max_rounds=1)
    config = DatasetConfig(
        seed=5, train_objects=1, val_objects=0, test_objects=1, train_per_object=2,
        test_per_object=40, bundled=False, synthesis=synthesis,
    )  # fmt: skip
    summary = build_dataset(tmp_path, config, progress=False)
    assert summary.objects == {"train": ["proc_000_box"], "val": [], "test": []}
    assert summary.counts == {"train": 2, "val": 0, "test": 0}
    assert list(summary.failed) == ["proc_001_cylinder"]
    train = load_grasps(tmp_path / "train.npz")
    assert [g.object for g in train] == ["proc_000_box"] * 2
    assert len({g.id for g in train}) == 2
    assert not (tmp_path / "val.npz").exists() and not (tmp_path / "test.npz").exists()
    made = (tmp_path / "refs" / "proc_000_box.npz").stat().st_mtime_ns

    # A rerun keeps what exists and tries the failed object again; with the bundled sets.
    with_bundled = dataclasses.replace(config, bundled=True)
    again = build_dataset(tmp_path, with_bundled, progress=False)
    assert (tmp_path / "refs" / "proc_000_box.npz").stat().st_mtime_ns == made
    assert list(again.failed) == ["proc_001_cylinder"]
    assert again.counts["train"] == 2 + len(load_grasps("train"))
    assert again.counts["test"] == len(load_grasps("heldout"))
    train_objects = {g.object for g in load_grasps(tmp_path / "train.npz")}
    test_objects = {g.object for g in load_grasps(tmp_path / "test.npz")}
    assert train_objects.isdisjoint(test_objects)
