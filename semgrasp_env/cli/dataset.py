"""``semgrasp-env dataset OUT``: training data at scale, split by object (policies.dataset)."""

from __future__ import annotations

import argparse

from semgrasp_env.cli._common import add_no_progress, handler

__all__ = ["register"]


def register(subparsers) -> None:
    """Add the ``dataset`` subcommand."""
    parser = subparsers.add_parser(
        "dataset",
        help="build PPO training data: procedural objects, synthesized references, splits",
        description=(
            "Register procedurally varied objects (boxes, cylinders, ellipsoids, frusta, bowls, "
            "tools with a head; 0.05-0.6 kg), synthesize references of each with the MANO-like "
            "hand under the geometric checks only (no lift filter), optionally import D-Grasp's "
            "DexYCB labels, and write OUT/train.npz, val.npz and test.npz, split by object "
            "(validation chooses checkpoints; the test split is never trained or chosen on), "
            "with OUT/dataset.json. One file per object under OUT/refs: rerun to resume."
        ),
    )
    parser.add_argument("out", metavar="OUT", help="output folder (created; reused on a rerun)")
    parser.add_argument("--seed", type=int, default=0, help="seed of objects, synthesis, split")
    parser.add_argument("--train-objects", type=int, default=48, help="default 48")
    parser.add_argument("--val-objects", type=int, default=6, help="default 6")
    parser.add_argument("--test-objects", type=int, default=8, help="default 8")
    parser.add_argument(
        "--per-object", type=int, default=22, help="references per training object (default 22)"
    )
    parser.add_argument(
        "--dexycb",
        metavar="LABELS.pkl",
        default=None,
        help="D-Grasp's dexycb_train_labels.pkl (needs --meshes)",
    )
    parser.add_argument(
        "--meshes", metavar="DIR", default=None, help="the YCB mesh folder of --dexycb"
    )
    parser.add_argument(
        "--no-bundled",
        action="store_true",
        help="leave out the bundled train (training) and heldout (test) sets",
    )
    add_no_progress(parser)
    parser.set_defaults(run=handler(_run, parser))


def _run(args: argparse.Namespace) -> int:
    from semgrasp_env.errors import SemGraspError
    from semgrasp_env.policies.dataset import DatasetConfig, build_dataset

    for flag, value, lowest in (("--train-objects", args.train_objects, 1),
                                ("--val-objects", args.val_objects, 0),
                                ("--test-objects", args.test_objects, 0),
                                ("--per-object", args.per_object, 1)):  # fmt: skip
        if value < lowest:
            raise SemGraspError(f"{flag} must be at least {lowest}, got {value}")
    if (args.dexycb is None) != (args.meshes is None):
        raise SemGraspError("--dexycb and --meshes go together: give both, or neither")
    config = DatasetConfig(
        seed=args.seed,
        train_objects=args.train_objects,
        val_objects=args.val_objects,
        test_objects=args.test_objects,
        train_per_object=args.per_object,
        bundled=not args.no_bundled,
    )
    summary = build_dataset(
        args.out,
        config,
        dexycb_labels=args.dexycb,
        dexycb_meshes=args.meshes,
        progress=not args.no_progress,
    )
    for split in ("train", "val", "test"):
        print(
            f"{split:5s} {summary.counts[split]:5d} references on "
            f"{len(summary.objects[split])} objects -> {summary.folder / (split + '.npz')}"
        )
    for name, reason in summary.failed.items():
        print(f"failed: {name}: {reason}")
    return 1 if summary.failed else 0
