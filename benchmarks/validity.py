"""Does scoring tell good grasps from broken ones? The bundled grasps against perturbed copies.

For each hand (``mano``, ``shadow``) it scores, with the
scripted policy (or ``--policy``):

- the bundled default grasps (``assets/grasps/default.npz``, or ``--grasps FILE``);
- perturbed copies from ``semgrasp_env.synthesis.perturb``: the wrist moved 3 cm in a
  random direction ("offset", the issue's perturbation), 3 cm back along the negative palm
  normal ("back", away from the object), the fingers opened ("open"), and offset and
  opened together ("both");

and prints the success rate of each set (targets, issue 8: originals >= 80 %, broken
copies <= 10 %, for both hands) under the default rule (the lift verdict) and under
``max_penetration_cm=0.5`` (``--max-penetration 0.5``: a held lift of a grasp whose pose,
as given, is more than 5 mm inside the object fails; Grasp-as-You-Say's success rule), the
ROC AUC of the largest slide between the originals
and each broken set (1.0: every original slid less than every broken copy), the median
formation error (mean keypoint distance from the grasp given, when the close ends:
``formation_error_m``) and its ROC AUC, the share that lifted *and* ended the close within
1.5 cm of the grasp given (reported only: the success rule does not judge the pose), and
the success of the random offsets by direction (away from the object, sideways, into it),
and the Shadow originals' success split by whether the retargeter reached every fingertip.

    .venv/bin/python benchmarks/validity.py
    .venv/bin/python benchmarks/validity.py --hand mano --workers 2 --out /tmp/validity
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

#: Formation error (m) under which "held+formed" counts a lift as the grasp given.
FORMED_M = 0.015
#: The penetration rule scored beside the default (cm): Grasp-as-You-Say's 5 mm.
MAX_PENETRATION_CM = 0.5

#: Perturbations: name -> keyword arguments of ``perturb``.
OFFSET_M = 0.03
PERTURBATIONS = {
    "offset": {"translation_m": OFFSET_M, "rotation_rad": 0.0, "finger_open": 0.0},
    "back": {
        "translation_m": OFFSET_M,
        "rotation_rad": 0.0,
        "finger_open": 0.0,
        "direction": "back",
    },
    "open": {"translation_m": 0.0, "rotation_rad": 0.0, "finger_open": 1.0},
    "both": {"translation_m": OFFSET_M, "rotation_rad": 0.0, "finger_open": 1.0},
}


def roc_auc(positive, negative) -> float:
    """ROC AUC of telling ``positive`` from ``negative`` by a *lower* score (Mann-Whitney:
    P(pos < neg) + P(tie) / 2)."""
    p = np.asarray(positive, dtype=float)[:, None]
    n = np.asarray(negative, dtype=float)[None, :]
    if not p.size or not n.size:
        return float("nan")
    return float(np.mean((p < n) + 0.5 * (p == n)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--grasps", default=str(REPO / "assets" / "grasps" / "default.npz"))
    parser.add_argument("--hand", choices=("mano", "shadow", "both"), default="both")
    parser.add_argument("--policy", default="scripted")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="keep the scoring folders here")
    args = parser.parse_args()

    from semgrasp_env import score_grasps
    from semgrasp_env.errors import ConfigError
    from semgrasp_env.grasp_io import load_grasps
    from semgrasp_env.mano.kinematics import palm_normal
    from semgrasp_env.scoring.envs import resolve_hands
    from semgrasp_env.scoring.summary import wilson_interval

    if not Path(args.grasps).exists():
        print(
            f"validity: {args.grasps} does not exist (the bundled default set is made by "
            "the synthesis part of the project); pass --grasps FILE",
            file=sys.stderr,
        )
        return 2
    try:
        from semgrasp_env.synthesis import perturb
    except ImportError as exc:
        print(f"validity: semgrasp_env.synthesis.perturb is not available ({exc})", file=sys.stderr)
        return 2
    hands = []
    for h in ("mano", "shadow") if args.hand == "both" else (args.hand,):
        try:
            hands += list(resolve_hands(h))
        except ConfigError as exc:
            print(f"validity: skipping {h}: {exc}")
    grasps = load_grasps(args.grasps)
    sets = {"original": grasps}
    for name, kwargs in PERTURBATIONS.items():
        sets[name] = list(perturb(grasps, seed=args.seed, **kwargs))
    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="semgrasp-validity-"))
    print(f"{len(grasps)} grasps from {args.grasps}; policy {args.policy}; folders in {root}")
    print()
    print(
        f"{'hand':<7} {'set':<9} {'n':>4} {'success':>8} {'95 % CI':>15} {'target':>7} "
        f"{'pen<=0.5':>8} {'target':>7} {'pen cm':>6} {'AUC(slide)':>10} {'formed cm':>9} "
        f"{'AUC(form)':>9} {'held+formed':>11}"
    )
    # Share of each random offset along the palm normal (+1: straight into the object).
    toward = {
        b.id: float((b.transl - a.transl) @ palm_normal(a.keypoints())) / OFFSET_M
        for a, b in zip(grasps, sets["offset"], strict=True)
    }
    ok = ok_pen = True
    by_direction, originals_held = {}, {}
    for hand in hands:
        slides, formed = {}, {}
        for name, group in sets.items():
            out = root / f"{hand}_{name}"
            s = score_grasps(
                group,
                out,
                hand=hand,
                policy=args.policy,
                workers=args.workers,
                seed=args.seed,
                metrics=False,
                max_penetration_cm=MAX_PENETRATION_CM,
                pictures=0,
                progress=False,
            )
            rows = [json.loads(x) for x in (out / "results.jsonl").open()]
            scored = [r for r in rows if r["status"] == "scored"]
            # The default rule: the lift verdict alone ("penetrating" lifts held).
            for r in scored:
                r["held"] = r["success"] or r["failure"] == "penetrating"
            slides[name] = [r["max_slide_m"] for r in scored]
            # An episode that ended before the release has no formation error: count it as
            # far from the grasp (inf) for the AUC.
            formed[name] = [
                np.inf if r["formation_error_m"] is None else r["formation_error_m"] for r in scored
            ]
            held_formed = np.mean(
                [r["held"] and f <= FORMED_M for r, f in zip(scored, formed[name], strict=True)]
            )
            if name == "offset":
                by_direction[hand] = [(toward[r["id"]], r["held"]) for r in scored]
            if name == "original":
                originals_held[hand] = {r["id"]: r["held"] for r in scored}
            n = len(scored)
            held = sum(r["held"] for r in scored)
            rate = held / n if n else 0.0
            rate_pen = s["success_rate"] or 0.0
            target = rate >= 0.8 if name == "original" else rate <= 0.1
            target_pen = rate_pen >= 0.8 if name == "original" else rate_pen <= 0.1
            ok &= target
            ok_pen &= target_pen
            auc = "" if name == "original" else f"{roc_auc(slides['original'], slides[name]):.3f}"
            auc_formed = (
                "" if name == "original" else f"{roc_auc(formed['original'], formed[name]):.3f}"
            )
            lo, hi = wilson_interval(held, n)
            print(
                f"{hand:<7} {name:<9} {n:>4} {100 * rate:>7.1f}% "
                f"[{100 * lo:5.1f}, {100 * hi:5.1f}] {'ok' if target else 'MISSED':>7} "
                f"{100 * rate_pen:>7.1f}% {'ok' if target_pen else 'MISSED':>7} "
                f"{np.median([r['grasp_penetration_cm'] for r in scored]):>6.2f} {auc:>10} "
                f"{100 * np.median(formed[name]):>9.2f} {auc_formed:>9} "
                f"{100 * held_formed:>10.1f}%"
            )
    print()
    print(
        "targets: originals >= 80 %, broken copies <= 10 % (each hand); success: the lift "
        f"verdict (default); pen<={MAX_PENETRATION_CM:g}: with max_penetration_cm="
        f"{MAX_PENETRATION_CM:g} (held, and the grasp as given at most {MAX_PENETRATION_CM:g} cm "
        "inside the object)"
    )
    print(
        f"targets met: default rule {'yes' if ok else 'no'}; "
        f"pen<={MAX_PENETRATION_CM:g} {'yes' if ok_pen else 'no'}"
    )
    print(
        "pen cm: median depth of the grasp as given inside the object (MANO-like hand at the "
        "reference, grasp_penetration_cm)"
    )
    print(
        f"formed cm: median formation error; held+formed: lifted and ended the close within "
        f"{100 * FORMED_M:g} cm of the grasp given (not a target: the success rule does not "
        "judge the pose)"
    )
    print()
    print("random 3 cm offsets by direction (c = offset along the palm normal / 3 cm):")
    bins = (("away, c < -0.5", -2.0, -0.5), ("sideways", -0.5, 0.5), ("into, c > 0.5", 0.5, 2.0))
    for hand, pairs in by_direction.items():
        cells = []
        for label, lo, hi in bins:
            lifted = [success for c, success in pairs if lo <= c < hi]
            rate = f"{100 * np.mean(lifted):.0f} %" if lifted else "-"
            cells.append(f"{label}: {rate} of {len(lifted)}")
        print(f"  {hand:<7} " + "; ".join(cells))
    if "shadow" in originals_held:
        _shadow_by_reach(grasps, originals_held["shadow"])
    return 0 if ok else 1


def _shadow_by_reach(grasps, held: dict) -> None:
    """Shadow originals split by whether the retargeter reached every fingertip (the fits
    the lift environment makes: default config, the object's hulls)."""
    from semgrasp_env import objects, retarget

    hulls = {
        name: [np.asarray(h.vertices) for h in objects.load_object(name).hulls]
        for name in sorted({g.object for g in grasps})
    }
    fits = retarget.to_shadow(grasps, object=hulls)
    tip = 100 * retarget.RetargetConfig().unreachable_tip_m
    print()
    print(f"shadow originals by retargeting (all fingertips within {tip:g} cm of their targets):")
    for label, want in (("reached", False), ("not reached", True)):
        ids = [f.id for f in fits if f.unreachable == want and f.id in held]
        rate = f"{100 * np.mean([held[i] for i in ids]):.1f} %" if ids else "-"
        print(f"  {label}: {rate} of {len(ids)} held")


if __name__ == "__main__":
    sys.exit(main())
