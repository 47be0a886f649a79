"""Trained PPO lift policies against the scripted controller and its ceiling, on a test split.

The evaluation protocol of issue 16, on a data set of ``semgrasp-env dataset`` (its
``test.npz``: references on objects never trained on, and never used to choose a
checkpoint; ``val.npz`` chooses the checkpoint during training and, here, the best scripted
variant). Per hand, one deterministic episode per test reference, under the nominal physics
(the verdict's: no randomisation, so every policy meets the same physics):

- the scripted controller (``ScriptedGrasp``, the env's close);
- the 15 scripted variants (squeeze 0 / 0.15 / 0.3 / 0.6 / 1.0 x the wrist 1 cm towards
  or away from the object along the palm normal, or at the reference): the best single
  variant chosen on the validation split, and the per-reference union (the best-of-15
  ceiling: a reference counts if any variant lifts it);
- each policy run given (e.g. three training seeds), loaded from its ``best/`` checkpoint
  when it has one (chosen on its evaluation set, which must not be the test split);
- broken copies of the test references (wrist 3 and 5 cm back along the palm normal,
  fingers opened half way): each policy's rate next to the scripted controller's;
- for a run trained as residuals on a squeezing scripted controller (``env_wrapper``
  ``{ScriptedResidual: {squeeze: S}}``), that controller too, on the test references and
  the broken copies: what PPO adds to its own base.

Figures: success with Wilson 95 % intervals, per part of the test split (procedural
objects, DexYCB objects, the bundled held-out set) and overall; each policy's margin over
the scripted controller with McNemar's exact p-value on the paired verdicts; the targets
(PPO >= scripted + 10 points at p < 0.05 and >= the best-of-15 ceiling; broken copies
within 5 points of the scripted rate; <= 10 M training steps).

    .venv/bin/python benchmarks/policy_eval.py --dataset DIR --mano RUN [RUN ...] \\
        [--shadow RUN ...] [--workers 2] [--no-variants] [--no-broken] [--png curve.png] \\
        [--json verdicts.json]

Without a run for a hand, only the scripted figures are printed for it. The objects the
data set names must be registered (``semgrasp-env dataset`` registers them;
``$SEMGRASP_ENV_DATA`` selects the registry).
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from semgrasp_env.policies import layout

from semgrasp_env import load_grasps
from semgrasp_env.mano.kinematics import palm_normal
from semgrasp_env.synthesis import perturb

TARGET_MARGIN = 0.10
TARGET_P = 0.05
TARGET_BROKEN = 0.05
TARGET_STEPS = 10_000_000
SQUEEZES = (0.0, 0.15, 0.3, 0.6, 1.0)
#: Wrist offsets along the palm normal (m): + towards the object, - away from it.
OFFSETS = (-0.01, 0.0, 0.01)
BROKEN = {
    "3 cm back": dict(translation_m=0.03, direction="back"),
    "5 cm back": dict(translation_m=0.05, direction="back"),
    "opened half way": dict(finger_open=0.5),
}


def moved(grasps, offset_m: float):
    """The grasps with the wrist moved ``offset_m`` along the palm normal (ids kept)."""
    if offset_m == 0.0:
        return list(grasps)
    return [g.replace(transl=g.transl + offset_m * palm_normal(g.keypoints())) for g in grasps]


def part_of(grasp) -> str:
    if grasp.object.startswith("proc_"):
        return "procedural"
    if grasp.object.startswith("ycb_"):
        return "dexycb"
    return "bundled"


def _job(job) -> tuple[str, dict[str, bool], float]:
    """One controller on one grasp list, in a worker process: {grasp id: success}."""
    key, hand, actor, grasps, squeeze = job
    from semgrasp_env.policies import evaluate, load

    from semgrasp_env.controllers import ScriptedGrasp
    from semgrasp_env.scoring.envs import make_env
    from semgrasp_env.scoring.episode import run_episode

    start = time.perf_counter()
    if actor == "scripted":
        env = make_env(hand, grasps)
        try:
            controller = ScriptedGrasp(env, squeeze=squeeze)
            ok = {g.id: run_episode(env, controller, i, i).success for i, g in enumerate(grasps)}
        finally:
            env.close()
    else:
        result = evaluate(load(actor), grasps, hand=hand)
        ok = {o.id: o.success for o in result.outcomes}
    return key, ok, time.perf_counter() - start


def wilson(k: int, n: int) -> tuple[float, float]:
    from semgrasp_env.policies.evaluation import _wilson

    return _wilson(k, n)


def cell(ok: dict[str, bool], ids) -> str:
    ids = list(ids)
    if not ids:
        return "-"
    k = sum(ok[i] for i in ids)
    lo, hi = wilson(k, len(ids))
    return f"{100 * k / len(ids):5.1f} [{100 * lo:.0f}-{100 * hi:.0f}]"


def mcnemar_p(a: dict[str, bool], b: dict[str, bool]) -> tuple[int, int, float]:
    from semgrasp_env.policies.evaluation import EvalResult, GraspOutcome, mcnemar

    def result(ok):
        return EvalResult(
            "", "", tuple(GraspOutcome(i, "", s, None, 0, 0, 0, 0) for i, s in ok.items()), 0.0
        )

    t = mcnemar(result(a), result(b))
    return t.only_a, t.only_b, t.p_value


def run_source(run: str) -> str:
    """The checkpoint a run is judged by: its best-on-evaluation model if it has one."""
    best = Path(run) / layout.BEST_DIR / layout.BEST_MODEL
    return str(best) if best.is_file() else run


def base_squeeze(run: str) -> float:
    """The squeeze of the scripted controller a run's residuals are added to (0: none)."""
    meta = json.loads((Path(run) / "policy.json").read_text())
    return float(meta.get("scripted_squeeze") or 0.0)


def plot_curves(runs: dict[str, list[str]], png: Path) -> None:
    """Validation success against training steps of each run (its eval/evaluations.npz)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for hand, folders in runs.items():
        for run in folders:
            log = Path(run) / "eval" / "evaluations.npz"
            if not log.is_file():
                continue
            with np.load(log) as ev:
                if "successes" not in ev:
                    continue
                success = 100 * ev["successes"].mean(axis=1)
                ax.plot(ev["timesteps"] / 1e6, success, marker="o", ms=3,
                        label=f"{hand} {Path(run).name}")  # fmt: skip
    ax.set(xlabel="training steps (M)", ylabel="validation success (%)", ylim=(-2, 102))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle("PPO lift policies: success on the validation split during training")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True, help="a semgrasp-env dataset OUT")
    parser.add_argument("--mano", nargs="*", default=[], help="MANO policy runs (or 'mano')")
    parser.add_argument("--shadow", nargs="*", default=[], help="Shadow policy runs")
    parser.add_argument("--hands", default="mano,shadow")
    parser.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    parser.add_argument("--no-variants", action="store_true", help="skip the 15 variants")
    parser.add_argument("--no-broken", action="store_true", help="skip the broken copies")
    parser.add_argument("--limit", type=int, default=None, help="first N references per split")
    parser.add_argument("--png", type=Path, default=None, help="learning curves of the runs")
    parser.add_argument(
        "--json", type=Path, default=None, help="write every verdict: {hand: {row: {id: bool}}}"
    )
    args = parser.parse_args()
    test_file, val_file = args.dataset / "test.npz", args.dataset / "val.npz"
    for f in (test_file, val_file):
        if not f.is_file():
            print(f"{f} missing: build the data set with `semgrasp-env dataset`", file=sys.stderr)
            return 2
    test = load_grasps(test_file)[: args.limit]
    val = load_grasps(val_file)[: args.limit]
    names = ("procedural", "dexycb", "bundled")
    part = {g.id: part_of(g) for g in test}
    parts = {p: [i for i, q in part.items() if q == p] for p in names}
    print(
        f"test split: {len(test)} references on {len({g.object for g in test})} objects "
        f"({', '.join(f'{p} {len(v)}' for p, v in parts.items())}); validation {len(val)}"
    )

    verdicts: dict[str, dict[str, dict[str, bool]]] = {}
    for hand in args.hands.split(","):
        runs = list(getattr(args, hand))
        test_sha = hashlib.sha256(test_file.read_bytes()).hexdigest()
        for run in runs:
            meta = json.loads((Path(run) / "policy.json").read_text())
            if (meta.get("eval_grasps") or {}).get("sha256") == test_sha:
                print(
                    f"{run}: its checkpoints were chosen on the test split; refusing",
                    file=sys.stderr,
                )
                return 2
        jobs = [("scripted", hand, "scripted", test, 0.0)]
        if not args.no_variants:
            for s, o in itertools.product(SQUEEZES, OFFSETS):
                jobs.append((f"variant {s} {o:+.2f} test", hand, "scripted", moved(test, o), s))
                jobs.append((f"variant {s} {o:+.2f} val", hand, "scripted", moved(val, o), s))
        jobs += [(f"ppo {run}", hand, run_source(run), test, 0.0) for run in runs]
        base_of = {run: base_squeeze(run) for run in runs}
        bases = sorted({s for s in base_of.values() if s != 0.0})
        jobs += [(f"scripted {s}", hand, "scripted", test, s) for s in bases]
        if not args.no_broken:
            for name, kw in BROKEN.items():
                copies = perturb(test, seed=0, **kw)
                part.update({c.id: part_of(c) for c in copies})
                jobs.append((f"broken {name} scripted", hand, "scripted", copies, 0.0))
                jobs += [
                    (f"broken {name} scripted {s}", hand, "scripted", copies, s) for s in bases
                ]
                jobs += [
                    (f"broken {name} {run}", hand, run_source(run), copies, 0.0) for run in runs
                ]
        start = time.perf_counter()
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            results = {key: ok for key, ok, _ in pool.map(_job, jobs)}
        verdicts[hand] = results
        if args.json is not None:  # written per hand: a later failure loses nothing
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(verdicts, indent=1))
        print(f"\n== {hand}: {len(jobs)} evaluations in {time.perf_counter() - start:.0f} s")
        header = f"{'':34s}" + "".join(f"{p:>18s}" for p in [*names, "all"])
        print(header)

        def row(label, ok):
            cells = [cell(ok, [i for i in ok if part[i] == p]) for p in names]
            cells.append(cell(ok, ok.keys()))
            print(f"{label:34s}" + "".join(f"{c:>18s}" for c in cells))

        scripted = results["scripted"]
        row("scripted", scripted)
        if not args.no_variants:
            keys = [(s, o) for s, o in itertools.product(SQUEEZES, OFFSETS)]
            on_val = {
                k: np.mean(list(results[f"variant {k[0]} {k[1]:+.2f} val"].values())) for k in keys
            }
            best = max(keys, key=lambda k: on_val[k])
            row(
                f"best variant on val ({best[0]}, {100 * best[1]:+.0f} cm)",
                results[f"variant {best[0]} {best[1]:+.2f} test"],
            )
            union = {
                g.id: any(results[f"variant {s} {o:+.2f} test"][g.id] for s, o in keys)
                for g in test
            }
            row("best-of-15 ceiling (union)", union)
        for run in runs:
            ok = results[f"ppo {run}"]
            row(f"PPO {Path(run).name}", ok)
            a, b, p = mcnemar_p(ok, scripted)
            margin = (a - b) / len(test)
            meta = json.loads((Path(run) / "policy.json").read_text())
            steps, wall = int(meta.get("timesteps") or 0), meta.get("wall_time_s")
            if not meta.get("complete") and (latest := layout.latest_checkpoint(run)):
                # stopped before its end: the steps and wall time of its last checkpoint
                record = json.loads(layout.checkpoint_record(latest).read_text())
                steps, wall = int(record["timesteps"]), record["wall_time_s"]
            source = run_source(run)  # the model evaluated above
            chosen = (
                steps
                if source == run
                else json.loads((Path(source).parent / layout.BEST_RECORD).read_text())["timesteps"]
            )
            met = margin >= TARGET_MARGIN and p < TARGET_P and chosen <= TARGET_STEPS
            if not args.no_variants:
                met = met and np.mean(list(ok.values())) >= np.mean(list(union.values()))
            print(
                f"  vs scripted: {100 * margin:+.1f} points (only PPO {a}, only scripted {b}; "
                f"McNemar p = {p:.3g}); checkpoint of {chosen:,} steps, run "
                f"{'' if meta.get('complete') else 'stopped at '}{steps:,} steps in "
                f"{wall or float('nan'):.0f} s; target "
                f"{'MET' if met else 'NOT met'}"
            )
            if base_of[run] != 0.0:
                own = results[f"scripted {base_of[run]}"]
                a, b, p = mcnemar_p(ok, own)
                print(
                    f"  vs its base (scripted, squeeze {base_of[run]}: "
                    f"{cell(own, own.keys()).strip()}): {100 * (a - b) / len(test):+.1f} points "
                    f"(only PPO {a}, only the base {b}; McNemar p = {p:.3g})"
                )
        if not args.no_broken:
            for name in BROKEN:
                base = results[f"broken {name} scripted"]
                row(f"{name}: scripted", base)
                for sq in bases:
                    row(f"{name}: squeeze {sq}", results[f"broken {name} scripted {sq}"])
                for run in runs:
                    ok = results[f"broken {name} {run}"]
                    gap = np.mean(list(ok.values())) - np.mean(list(base.values()))
                    row(f"{name}: PPO {Path(run).name} ({100 * gap:+.1f})", ok)
    if args.png is not None:
        plot_curves({h: getattr(args, h) for h in args.hands.split(",")}, args.png)
        print(f"learning curves: {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
