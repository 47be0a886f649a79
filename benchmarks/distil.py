"""Search-then-distil on a data set: a student that picks one scripted variant per episode.

Issue 16's protocol for the learning design of :mod:`semgrasp_env.policies.selector`, on a
data set of ``semgrasp-env dataset`` (train / val / test split by object):

1. the per-reference search: each of the 15 variants (squeeze x wrist offset along the palm
   normal, executed as residual actions) on every train, val and test reference (cached
   under ``--cache``: a rerun resumes);
2. the student, one per seed: regressed on the train labels from the first observation, its
   epoch chosen on val;
3. on test, each student is run (not looked up), next to the scripted controller, the best
   single variant chosen on val, and the per-reference union of the 15 (the ceiling), with
   Wilson intervals and McNemar's exact test against the scripted controller; and on the
   broken copies of the test references (wrist 3 and 5 cm back, fingers opened half way).

    .venv/bin/python benchmarks/distil.py --dataset DIR --cache DIR [--hands mano,shadow] \\
        [--seeds 0 1 2] [--workers 2] [--limit N] [--save DIR]

The objects the data set names must be registered (``$SEMGRASP_ENV_DATA``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from policy_eval import BROKEN, mcnemar_p, wilson  # the same broken copies and statistics
from semgrasp_env.policies import evaluate
from semgrasp_env.policies.selector import (
    SCRIPTED_VARIANT,
    VARIANTS,
    chosen_labels,
    first_observations,
    fit_selector,
    search_variants,
)

from semgrasp_env import load_grasps
from semgrasp_env.synthesis import perturb


def rate(ok) -> str:
    ok = np.asarray(ok, bool)
    lo, hi = wilson(int(ok.sum()), len(ok))
    return f"{100 * ok.mean():5.1f} % [{100 * lo:.0f}-{100 * hi:.0f}]"


def paired(a, b, ids) -> str:
    only_a, only_b, p = mcnemar_p(
        dict(zip(ids, map(bool, a), strict=True)), dict(zip(ids, map(bool, b), strict=True))
    )
    margin = 100 * (only_a - only_b) / len(ids)
    return f"{margin:+.1f} points (only {only_a} vs {only_b}; McNemar p = {p:.2g})"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--cache", type=Path, required=True, help="search labels (resumable)")
    parser.add_argument("--hands", default="mano,shadow")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    parser.add_argument("--limit", type=int, default=None, help="first N references per split")
    parser.add_argument("--no-broken", action="store_true")
    parser.add_argument("--save", type=Path, default=None, help="write each student here")
    args = parser.parse_args()
    splits = {}
    for name in ("train", "val", "test"):
        f = args.dataset / f"{name}.npz"
        if not f.is_file():
            print(f"{f} missing: build the data set with `semgrasp-env dataset`", file=sys.stderr)
            return 2
        splits[name] = load_grasps(f)[: args.limit]
    print(", ".join(f"{k} {len(v)} references" for k, v in splits.items()))
    for hand in args.hands.split(","):
        start = time.perf_counter()
        labels = {
            k: search_variants(g, hand, cache_dir=args.cache / k, workers=args.workers)
            for k, g in splits.items()
        }
        obs = {k: first_observations(g, hand) for k, g in splits.items()}
        print(f"\n== {hand}: search and first observations in {time.perf_counter() - start:.0f} s")
        test, y = splits["test"], labels["test"]
        ids = [g.id for g in test]
        best_single = int(np.argmax(labels["val"].mean(0)))
        for k in ("train", "val", "test"):
            L = labels[k]
            print(f"  {k:5s} scripted {rate(L[:, SCRIPTED_VARIANT])}  best single on it "
                  f"{rate(L[:, int(np.argmax(L.mean(0)))])}  union {rate(L.any(1))}")  # fmt: skip
        print(f"test split ({len(test)} references on {len({g.object for g in test})} objects)")
        print(f"  scripted                     {rate(y[:, SCRIPTED_VARIANT])}")
        print(f"  best variant on val {tuple(VARIANTS[best_single])}  {rate(y[:, best_single])}")
        print(f"  best-of-15 ceiling (union)   {rate(y.any(1))}")
        broken = {}
        if not args.no_broken:
            for name, kw in BROKEN.items():
                copies = perturb(test, seed=0, **kw)
                base = evaluate("scripted", copies, hand=hand)
                broken[name] = (copies, np.mean([o.success for o in base.outcomes]))
        for seed in args.seeds:
            t0 = time.perf_counter()
            fit = fit_selector(hand, obs["train"], labels["train"], obs["val"], labels["val"],
                               seed=seed)  # fmt: skip
            fit_s = time.perf_counter() - t0
            if args.save is not None:
                fit.selector.save(args.save / f"{hand}-seed{seed}.pt")
            run = evaluate(fit.selector, test, hand=hand)
            ok = np.array([o.success for o in run.outcomes])
            lookup = chosen_labels(y, fit.selector.choose(obs["test"]))
            print(f"  student seed {seed}: {rate(ok)} vs scripted "
                  f"{paired(ok, y[:, SCRIPTED_VARIANT], ids)}; vs ceiling "
                  f"{100 * (ok.mean() - y.any(1).mean()):+.1f}; "
                  f"val {100 * fit.selector.metadata['val_success']:.1f} % "
                  f"(epoch {fit.best_epoch}, {fit_s:.0f} s); run = search lookup on "
                  f"{100 * (ok == lookup).mean():.1f} %")  # fmt: skip
            for name, (copies, b) in broken.items():
                mine = evaluate(fit.selector, copies, hand=hand)
                m = np.mean([o.success for o in mine.outcomes])
                print(f"    {name:16s} scripted {100 * b:5.1f} %  student {100 * m:5.1f} % "
                      f"({100 * (m - b):+.1f})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
