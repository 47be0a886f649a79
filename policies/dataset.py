"""Training data at scale: synthesized references on procedural objects and real grasps, by object.

``build_dataset(out, DatasetConfig(...))`` writes, under ``out``:

- ``refs/<object>.npz``: the synthesized references of each procedural object
  (:mod:`semgrasp_env.objects.procedural`, registered as user objects), made with the
  MANO-like hand's synthesizer under its geometric checks only (``physics_check="none"``:
  no lift filter, so the scripted controller does not hold every reference by
  construction and a policy has something to add). One file per object: an interrupted
  build resumes where it stopped; an object whose synthesis fails is listed, not fatal.
- ``dexycb.npz``: D-Grasp's DexYCB labels, imported (``import_dgrasp``) when given.
- ``train.npz``, ``val.npz``, ``test.npz``: the splits, by object, never sharing one:
  procedural objects by index (the first ``train_objects``, then ``val_objects``, then
  ``test_objects``; the families cycle, so each split has all of them); the DexYCB
  objects by a seeded shuffle of their names; the bundled ``train`` set goes to training
  and the bundled ``heldout`` set (objects the bundled training set lacks) to the test
  split.
- ``dataset.json``: the config, every split's objects and counts, failures and timings.

Deterministic: the same config gives the same files.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from semgrasp_env.policies.errors import ConfigError

from semgrasp_env.errors import SemGraspError
from semgrasp_env.synthesis.config import SynthesisConfig

__all__ = ["SPLITS", "DatasetConfig", "DatasetSummary", "build_dataset", "split_objects"]

#: The split names, in order.
SPLITS = ("train", "val", "test")


@dataclasses.dataclass(frozen=True)
class DatasetConfig:
    """What :func:`build_dataset` makes.

    Attributes:
        seed: Seed of the procedural objects, the synthesis and the DexYCB object split.
        train_objects: Procedural objects for training.
        val_objects: Procedural objects for validation (checkpoint choice).
        test_objects: Procedural objects for the test split.
        train_per_object: References per training object.
        val_per_object: References per validation object.
        test_per_object: References per test object.
        dexycb_val_objects: DexYCB objects whose labels go to validation.
        dexycb_test_objects: DexYCB objects whose labels go to the test split.
        bundled: Add the bundled ``train`` set to training and ``heldout`` to the test split.
        synthesis: Synthesizer settings; None: ``SynthesisConfig(physics_check="none")``.
    """

    seed: int = 0
    train_objects: int = 48
    val_objects: int = 6
    test_objects: int = 8
    train_per_object: int = 22
    val_per_object: int = 16
    test_per_object: int = 20
    dexycb_val_objects: int = 3
    dexycb_test_objects: int = 5
    bundled: bool = True
    synthesis: SynthesisConfig | None = None

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name == "bundled":
                if not isinstance(value, bool):
                    raise ConfigError(f"DatasetConfig.bundled must be a bool, got {value!r}")
                continue
            if field.name == "synthesis":
                if value is not None and not isinstance(value, SynthesisConfig):
                    raise ConfigError(
                        f"DatasetConfig.synthesis must be a SynthesisConfig or None, got {value!r}"
                    )
                continue
            lowest = 1 if field.name.endswith("per_object") or field.name == "train_objects" else 0
            if isinstance(value, bool) or not isinstance(value, int) or value < lowest:
                raise ConfigError(
                    f"DatasetConfig.{field.name} must be an integer >= {lowest}, got {value!r}"
                )

    @property
    def n_objects(self) -> int:
        """Procedural objects in all splits."""
        return self.train_objects + self.val_objects + self.test_objects


class DatasetSummary(NamedTuple):
    """What :func:`build_dataset` wrote.

    Attributes:
        folder: The output folder.
        counts: References per split.
        objects: Objects per split.
        failed: Procedural objects whose synthesis failed, with the reason.
        seconds: Wall time of this call (s).
    """

    folder: Path
    counts: dict[str, int]
    objects: dict[str, list[str]]
    failed: dict[str, str]
    seconds: float


def split_objects(names: Sequence[str], n_val: int, n_test: int, seed: int) -> dict[str, list[str]]:
    """Split object ``names`` into train / val / test by a seeded shuffle of the sorted names.

    Raises:
        ConfigError: Fewer than ``n_val + n_test + 1`` names.
    """
    names = sorted(set(names))
    if len(names) < n_val + n_test + 1:
        raise ConfigError(
            f"{len(names)} objects cannot be split into {n_val} validation, {n_test} test and "
            "at least one training object; lower dexycb_val_objects / dexycb_test_objects"
        )
    order = [names[i] for i in np.random.default_rng(seed).permutation(len(names))]
    return {
        "val": sorted(order[:n_val]),
        "test": sorted(order[n_val : n_val + n_test]),
        "train": sorted(order[n_val + n_test :]),
    }


def _synthesize_object(name: str, n: int, seed: int, config: SynthesisConfig, path: Path) -> None:
    from semgrasp_env.grasp_io import save_grasps
    from semgrasp_env.synthesis import synthesize

    result = synthesize(name, n=n, seed=seed, config=config, id_prefix=name)
    tmp = path.with_name(path.stem + ".partial.npz")
    save_grasps(tmp, result.grasps)
    tmp.replace(path)


def build_dataset(
    out: str | Path,
    config: DatasetConfig | None = None,
    *,
    dexycb_labels: str | Path | None = None,
    dexycb_meshes: str | Path | None = None,
    progress: bool = True,
) -> DatasetSummary:
    """Build (or resume) the training data described in the module docstring.

    Args:
        out: Output folder (created; files already there are reused).
        config: What to make (default :class:`DatasetConfig`).
        dexycb_labels: D-Grasp's ``dexycb_train_labels.pkl``; None: no real grasps.
        dexycb_meshes: Its YCB mesh folder (required with ``dexycb_labels``).
        progress: Show progress (tqdm).

    Returns:
        A :class:`DatasetSummary`.

    Raises:
        ConfigError: ``dexycb_labels`` without ``dexycb_meshes``; an unusable DexYCB split.
        SemGraspError: Unreadable labels or meshes (from the importer).
    """
    from tqdm.auto import tqdm

    from semgrasp_env.grasp_io import load_grasps, save_grasps
    from semgrasp_env.objects.procedural import procedural_objects, register_procedural
    from semgrasp_env.paths import grasp_file

    start = time.perf_counter()
    config = config or DatasetConfig()
    if (dexycb_labels is None) != (dexycb_meshes is None):
        raise ConfigError("give both dexycb_labels and dexycb_meshes, or neither")
    out = Path(out)
    refs = out / "refs"
    refs.mkdir(parents=True, exist_ok=True)

    objs = procedural_objects(config.n_objects, config.seed)
    register_procedural(objs, progress=progress)
    a, b = config.train_objects, config.train_objects + config.val_objects
    proc_split = {"train": objs[:a], "val": objs[a:b], "test": objs[b:]}
    per_object = {
        "train": config.train_per_object,
        "val": config.val_per_object,
        "test": config.test_per_object,
    }
    synthesis = config.synthesis or SynthesisConfig(physics_check="none")
    failed: dict[str, str] = {}
    todo = [(s, o) for s in SPLITS for o in proc_split[s] if not (refs / f"{o.name}.npz").is_file()]
    for split, obj in tqdm(todo, desc="synthesize references", unit="object", disable=not progress):
        try:
            _synthesize_object(
                obj.name,
                per_object[split],
                config.seed + obj.index,
                synthesis,
                refs / f"{obj.name}.npz",
            )
        except SemGraspError as exc:
            failed[obj.name] = str(exc).splitlines()[0]

    grasps: dict[str, list] = {s: [] for s in SPLITS}
    objects: dict[str, list[str]] = {s: [] for s in SPLITS}
    for split in SPLITS:
        for obj in proc_split[split]:
            path = refs / f"{obj.name}.npz"
            if path.is_file():
                grasps[split] += load_grasps(path)
                objects[split].append(obj.name)

    if dexycb_labels is not None:
        from semgrasp_env.importers import import_dgrasp

        real = out / "dexycb.npz"
        if not real.is_file():
            import_dgrasp(dexycb_labels, dexycb_meshes, real, progress=progress)
        labels = load_grasps(real)
        by_object = split_objects(
            [g.object for g in labels],
            config.dexycb_val_objects,
            config.dexycb_test_objects,
            config.seed,
        )
        for split in SPLITS:
            chosen = set(by_object[split])
            grasps[split] += [g for g in labels if g.object in chosen]
            objects[split] += by_object[split]
    if config.bundled:
        for split, name in (("train", "train"), ("test", "heldout")):
            bundled = load_grasps(grasp_file(name))
            grasps[split] += bundled
            objects[split] += sorted({g.object for g in bundled})

    for split in SPLITS:
        if grasps[split]:
            save_grasps(out / f"{split}.npz", grasps[split])
    counts = {s: len(grasps[s]) for s in SPLITS}
    seconds = time.perf_counter() - start
    record = {
        "config": dataclasses.asdict(config),
        "counts": counts,
        "objects": objects,
        "failed": failed,
        "dexycb_labels": str(dexycb_labels) if dexycb_labels is not None else None,
        "seconds_last_call": round(seconds, 1),
    }
    (out / "dataset.json").write_text(json.dumps(record, indent=2) + "\n")
    return DatasetSummary(out, counts, objects, failed, seconds)
