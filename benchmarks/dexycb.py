"""Real human grasps: lift success on D-Grasp's DexYCB labels, both hands, scripted and PPO.

DexYCB recorded real people grasping YCB objects; D-Grasp ships MANO fits of the frame at
which each object started to move (the grasp was already lifting it). A verdict that is
right about real grasps lifts most of them and fails broken copies of them. This script
imports a label file (``semgrasp-env import dgrasp``: grasps + registered ``ycb_*``
objects), scores it through ``score_grasps`` (the CLI's path) and prints, side by side:

- per hand (mano, shadow) and policy (scripted; the shipped PPO policy): lift success at
  0.3 kg (the SemGrasp lift test's mass) and at the objects' real masses;
- the broken copies, at 0.3 kg: fingers opened half way (``perturb(finger_open=0.5)``)
  and the wrist 3 cm back along the negative palm normal (``direction="back"``);
- each figure for the two halves of a split by object (A: objects 0, 2, 4, ... in name
  order; B: the others; settings were developed on the whole training file, so report
  both) and for all labels;
- the simulation displacement (scripted, 0.3 kg): median and quartiles, cm;
- reference lines: D-Grasp's all-object policy holds 77.7 % of these training labels in
  its table-drop test (RaiSim, ~4.4e8 training steps); the SemGrasp paper's static test
  gives ground-truth grasps a displacement of 0.94 cm.

    .venv/bin/python benchmarks/dexycb.py                 # the training labels in ../shared
    .venv/bin/python benchmarks/dexycb.py --labels dexycb_test_labels.pkl --meshes DIR
    .venv/bin/python benchmarks/dexycb.py --hand mano --policy scripted --no-broken
    .venv/bin/python benchmarks/dexycb.py --levers      # what each setting of v1 buys
    .venv/bin/python benchmarks/dexycb.py --forces      # the grip at the release
    .venv/bin/python benchmarks/dexycb.py --insets      # Shadow fingertip insets
    .venv/bin/python benchmarks/dexycb.py --contact-stage  # Shadow fits with the object

``--levers`` runs the scripted MANO-like hand (0.3 kg) with one setting of the ``-v1``
physics or close turned back at a time (and the broken copies for the ones that repair
grasps): the measurement behind each default (``ManoHandConfig``, ``CloseConfig``,
``PhysicsConfig``).

``--forces`` runs the scripted hands (``--hand``; 0.3 kg) and reads the grip the close formed,
at the release (the lift's own ``ReleaseState``, the object still held by the weld): per
label the hand-object contacts, the sum of their forces and the share of it that does not
cancel out (|net force| / sum of |forces|: 0 for a balanced squeeze, 1 when every digit
pushes the same way), each against the verdict.

``--insets`` runs the scripted Shadow hand (0.3 kg) under the retargeter's fingertip insets
(``RetargetConfig.tip_inset_m``, through ``ShadowLiftEnv(retarget_kwargs=...)``): those of
``-v1``, the thumb's swept from 24.2 to 10 mm with the fingers' as in ``-v1``, and those of
``-v2`` (``shadow.PAD_TO_TIP_M``, the Shadow fingertip ending where MANO's does) with and
without a 10 mm thumb; labels and broken copies, each for split A / B / all, and the
per-label best of the settings (an oracle). ``--contact-stage`` does the same for the
Shadow fits from the keypoints alone (the default) and with the retargeter's contact stage
on the object (``ShadowLiftEnv(fit_with_object=True)``).

Objects are registered in the user registry (``$SEMGRASP_ENV_DATA``); the first run
decomposes the 20 YCB meshes (minutes), later runs reuse them.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "dgrasp-dexycb"

#: Figures the results are read against.
DGRASP_TRAIN_SUCCESS = 0.777
SEED_GT_DISPLACEMENT_CM = 0.94
#: The targets of the real-grasps issue (training labels).
TARGETS = {"mano": 0.80, "shadow": 0.70, "broken": 0.10, "displacement_cm": 2.0}


def _rate(records, ids) -> tuple[float, int]:
    picked = [r["success"] for r in records if r["id"] in ids]
    return (float(np.mean(picked)) if picked else float("nan")), len(picked)


def _cell(records, halves) -> str:
    parts = []
    for ids in halves:
        rate, _n = _rate(records, ids)
        parts.append(f"{100 * rate:5.1f}")
    return " / ".join(parts)


#: --levers: name -> (MANOLiftEnv kwargs builder, run the broken copies too).
def _levers():
    from semgrasp_env.envs.grasp_close import CloseConfig
    from semgrasp_env.envs.physics import PhysicsConfig
    from semgrasp_env.mano.model import ManoHandConfig

    return {
        "v1 defaults": ({}, True),
        "v0 servos (kp 2, 1.5 N m at every hinge)": (
            {"hand_config": ManoHandConfig(finger_kp=2.0, finger_force=1.5, thumb_force=1.5)},
            False,
        ),
        "finger kp 10": ({"hand_config": ManoHandConfig(finger_kp=10.0)}, False),
        "finger kp 25": ({"hand_config": ManoHandConfig(finger_kp=25.0)}, False),
        "torque limits x1.5": (
            {
                "hand_config": ManoHandConfig(
                    finger_force=(1.5, 0.9, 0.525), thumb_force=(2.25, 1.5, 0.9)
                )
            },
            False,
        ),
        "hand friction 1.5": ({"hand_config": ManoHandConfig(friction=(1.5, 0.01, 1e-4))}, True),
        "no press": ({"grasp_close": CloseConfig(press_m=0.0)}, True),
        "press 8 mm": ({"grasp_close": CloseConfig(press_m=0.008)}, False),
        "press 18 mm": ({"grasp_close": CloseConfig(press_m=0.018)}, False),
        "press reach 3 mm": ({"grasp_close": CloseConfig(press_reach_m=0.003)}, True),
        "press reach 8 mm": ({"grasp_close": CloseConfig(press_reach_m=0.008)}, True),
        "press reach 12 mm": ({"grasp_close": CloseConfig(press_reach_m=0.012)}, True),
        "no thumb pre-shape (flat open hand)": (
            {"grasp_close": CloseConfig(preshape_m=0.0)},
            True,
        ),
        "no press, no pre-shape, ScriptedGrasp squeeze 0.3 (the v0 close)": (
            {"grasp_close": CloseConfig(press_m=0.0, preshape_m=0.0), "squeeze": 0.3},
            True,
        ),
        "impratio 10 (v0)": ({"physics": PhysicsConfig(impratio=10.0)}, False),
        "impratio 10 + 5 no-slip iterations": (
            {"physics": PhysicsConfig(impratio=10.0, noslip_iterations=5)},
            False,
        ),
    }


def _lever_group(job):
    """Worker: scripted episodes of one object's grasps under one lever."""
    grasps, kwargs = job
    from semgrasp_env.controllers import ScriptedGrasp
    from semgrasp_env.envs.mano_lift import MANOLiftEnv
    from semgrasp_env.scoring.episode import run_episode

    kwargs = dict(kwargs)
    squeeze = kwargs.pop("squeeze", 0.0)
    env = MANOLiftEnv(grasps=grasps, object_mass=0.3, **kwargs)
    policy = ScriptedGrasp(env, squeeze=squeeze)
    out = [run_episode(env, policy, i, 0).success for i in range(len(grasps))]
    env.close()
    return out


def _per_object(worker, grasps, arg, workers) -> list[tuple]:
    """``worker((grasps of one object, arg))`` -> one result per grasp, run for each object
    in a spawned pool; returns (grasp, result) pairs, object by object."""
    import multiprocessing

    groups: dict[str, list] = {}
    for g in grasps:
        groups.setdefault(g.object, []).append(g)
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        done = pool.map(worker, [(gs, arg) for gs in groups.values()])
    return [pair for gs, res in zip(groups.values(), done, strict=True)
            for pair in zip(gs, res, strict=True)]  # fmt: skip


def _run_levers(grasps, broken, split, workers) -> None:
    def rate(batch, kwargs):
        return {g.id: s for g, s in _per_object(_lever_group, batch, kwargs, workers)}

    print("\nLevers (MANO-like hand, scripted, 0.3 kg): success A / B / all (%)")
    print("| setting | labels | opened half way | wrist 3 cm back |")
    print("| --- | --- | --- | --- |")
    opened, back = broken["opened half way"], broken["wrist 3 cm back"]
    source = {c.id: g.id for copies in (opened, back) for c, g in zip(copies, grasps,
                                                                       strict=True)}  # fmt: skip
    # Per grasp, whether any setting lifted it: a ceiling of the scripted close over them.
    union = {"labels": {}, "opened": {}, "back": {}}
    best = ("", -1.0)
    for name, (kwargs, with_broken) in _levers().items():
        t0 = time.perf_counter()
        ok = rate(grasps, kwargs)
        cells = [_halves(ok, split, lambda i: i)]
        _merge(union["labels"], ok)
        if np.mean(list(ok.values())) > best[1]:
            best = (name, float(np.mean(list(ok.values()))))
        for key, copies in (("opened", opened), ("back", back)):
            if with_broken:
                okc = rate(copies, kwargs)
                cells.append(_halves(okc, split, lambda i: source[i]))
                _merge(union[key], okc)
            else:
                cells.append("")
        print(f"| {name} | {' | '.join(cells)} |  <!-- {time.perf_counter() - t0:.0f} s -->",
              flush=True)  # fmt: skip
    n_broken = sum(with_broken for _kwargs, with_broken in _levers().values())
    print(
        f"\nbest single setting: {best[0]} ({100 * best[1]:.1f} %)\n"
        f"some setting lifts it (union over the {len(_levers())} settings, a per-grasp "
        f"ceiling of the scripted close): labels {_halves(union['labels'], split, lambda i: i)}"
        f" %; over the {n_broken} settings run on the broken copies: opened half way "
        f"{_halves(union['opened'], split, lambda i: source[i])} %, wrist 3 cm back "
        f"{_halves(union['back'], split, lambda i: source[i])} %"
    )


#: A digit this close to the object at the reference is "on" it (the press's reach, m).
_ON_OBJECT_M = 0.005


def _forces_group(job):
    """Worker: scripted episodes of one object's grasps; per grasp the verdict, the grip at
    the release (contacts, sum of forces, unbalanced share) and per digit whether it is
    within 5 mm of the object at the reference and whether it touches at the release."""
    import mujoco

    from semgrasp_env.controllers import ScriptedGrasp
    from semgrasp_env.envs.grasp_close import HandChains, digit_contacts
    from semgrasp_env.envs.mano_lift import MANOLiftEnv
    from semgrasp_env.envs.shadow_lift import ShadowLiftEnv
    from semgrasp_env.scoring.episode import run_episode
    from semgrasp_env.scoring.physical import PhysicalProbe

    grasps, hand_name = job
    env = (MANOLiftEnv if hand_name == "mano" else ShadowLiftEnv)(grasps=grasps, object_mass=0.3)
    policy = ScriptedGrasp(env)
    probe = PhysicalProbe(env)
    digit_of_link = {link: name for name, (links, _) in env.hand.digits.items() for link in links}
    out = []
    force = np.zeros(6)
    for i in range(len(grasps)):
        scene, posed = probe.reference_data(i)
        chains = HandChains(env.hand.digits, scene.link_of_geom, scene.hand_qpos,
                            scene.hand_qvel, env.hand.coupled)  # fmt: skip
        near = {name for name, c in digit_contacts(scene.model, posed, chains,
                                                   scene.object_geoms).items()
                if c.distance < _ON_OBJECT_M}  # fmt: skip
        held = bool(run_episode(env, policy, i, 0).success)
        m, d = scene.model, scene.data
        mujoco.mj_setState(m, d, env.release_state.state, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(m, d)
        obj = {int(g) for g in scene.object_geoms}
        hand = {int(g) for g in np.flatnonzero(scene.link_of_geom >= 0)}
        net, total, n, touching = np.zeros(3), 0.0, 0, set()
        for k in range(d.ncon):
            c = d.contact[k]
            g1, g2 = int(c.geom1), int(c.geom2)
            if not ((g1 in obj and g2 in hand) or (g2 in obj and g1 in hand)):
                continue
            mujoco.mj_contactForce(m, d, k, force)  # in the contact frame, on geom2
            on_object = c.frame.reshape(3, 3).T @ force[:3] * (-1.0 if g1 in obj else 1.0)
            net += on_object
            total += float(np.linalg.norm(on_object))
            n += 1
            digit = digit_of_link.get(int(scene.link_of_geom[g2 if g1 in obj else g1]))
            if digit is not None:
                touching.add(digit)
        share = float(np.linalg.norm(net)) / total if total > 0 else 1.0
        out.append((held, n, total, share, near, touching))
    env.close()
    return out


def _run_forces(grasps, hand, workers) -> None:
    results = [r for _g, r in _per_object(_forces_group, grasps, hand, workers)]
    rows = np.array([r[:4] for r in results], dtype=float)
    held = rows[:, 0] == 1
    print(f"\nThe grip at the release ({hand} hand, scripted, 0.3 kg; medians)")
    print("| | labels | contacts | sum of contact forces (N) | unbalanced share |")
    print("| --- | --- | --- | --- | --- |")
    for name, pick in (("held", held), ("dropped or slid", ~held)):
        print(f"| {name} | {pick.sum()} | {np.median(rows[pick, 1]):.0f} | "
              f"{np.median(rows[pick, 2]):.1f} | {np.median(rows[pick, 3]):.2f} |")  # fmt: skip
    print("\n| unbalanced share | labels | held |")
    print("| --- | --- | --- |")
    for lo, hi in ((0.0, 0.2), (0.2, 0.4), (0.4, 0.6), (0.6, 0.8), (0.8, 1.01)):
        pick = (rows[:, 3] >= lo) & (rows[:, 3] < hi)
        rate = f"{100 * rows[pick, 0].mean():.1f} %" if pick.any() else "-"
        print(f"| {lo:.1f}-{min(hi, 1.0):.1f} | {pick.sum()} | {rate} |")
    digits = list(dict.fromkeys(d for r in results for d in sorted(r[4] | r[5])))
    thumb_off = np.array(["thumb" not in r[4] for r in results])
    if thumb_off.any() and (~thumb_off).any():
        print(f"\nthumb more than {1000 * _ON_OBJECT_M:.0f} mm from the object at the "
              f"reference: {thumb_off.sum()} labels, {100 * held[thumb_off].mean():.1f} % held "
              f"(the others {100 * held[~thumb_off].mean():.1f} %)")  # fmt: skip
    print(f"digits within {1000 * _ON_OBJECT_M:.0f} mm at the reference that no longer touch at "
          "the release (held | dropped or slid):")  # fmt: skip
    for digit in digits:
        cells = []
        for pick in (held, ~held):
            on = [r for r, p in zip(results, pick, strict=True) if p and digit in r[4]]
            lost = sum(digit not in r[5] for r in on)
            cells.append(f"{lost} of {len(on)}")
        print(f"  {digit:6s} {cells[0]:>10s} | {cells[1]}")


def _inset_settings() -> list[tuple[str, list[float]]]:
    from semgrasp_env.retarget import TIP_INSET_V1_M

    from semgrasp_env.shadow import PAD_TO_TIP_M

    v1_fingers, v2_fingers = list(TIP_INSET_V1_M[1:]), list(PAD_TO_TIP_M[1:])
    rows = [("-v1 (thumb 24.2 mm)", list(TIP_INSET_V1_M))]
    for thumb in (0.020, 0.0175, PAD_TO_TIP_M[0], 0.0125, 0.010):
        rows.append((f"-v1 fingers, thumb {1000 * thumb:.2f} mm", [thumb, *v1_fingers]))
    rows.append(("-v2 (PAD_TO_TIP_M, the default)", list(PAD_TO_TIP_M)))
    rows.append(("-v2 fingers, thumb 10.00 mm", [0.010, *v2_fingers]))
    return rows


def _run_insets(grasps, broken, split, out, workers, with_broken) -> None:
    settings = [
        (name, {"retarget_kwargs": {"tip_inset_m": insets}}) for name, insets in _inset_settings()
    ]
    _run_shadow_settings("by fingertip insets", settings, grasps, broken, split, out, workers,
                         with_broken)  # fmt: skip


def _run_contact_stage(grasps, broken, split, out, workers, with_broken) -> None:
    settings = [
        ("keypoints only (the default)", {"fit_with_object": False}),
        ("contact stage (fit_with_object=True)", {"fit_with_object": True}),
    ]
    _run_shadow_settings("by retargeting", settings, grasps, broken, split, out, workers,
                         with_broken)  # fmt: skip


def _run_shadow_settings(title, settings, grasps, broken, split, out, workers, with_broken):
    """The scripted Shadow hand (0.3 kg) under each (name, env kwargs) of ``settings``, on
    the labels and (``with_broken``) the broken copies; then the per-label best (an oracle)."""
    from semgrasp_env import score_grasps

    sets = [("labels", grasps)]
    if with_broken:
        sets += list(broken.items())
    print(f"\nScripted Shadow hand, 0.3 kg, {title} (success A / B / all, %)")
    print("| setting | " + " | ".join(name for name, _ in sets) + " |")
    print("| --- |" + " --- |" * len(sets))
    best: dict[str, bool] = {}
    tag = title.split()[-1]
    for k, (name, setting) in enumerate(settings):
        cells = []
        for set_name, batch in sets:
            folder = out / f"{tag}-{k}-{set_name.replace(' ', '_')}"
            kwargs = {"object_mass": 0.3, **setting}
            score_grasps(batch, folder, hand="shadow", policy="scripted", workers=workers,
                         metrics=False, pictures=0, env_kwargs=kwargs, progress=False)  # fmt: skip
            records = _scored(folder)
            if set_name == "labels":
                _merge(best, {r["id"]: bool(r["success"]) for r in records})
                cells.append(_cell(records, split))
            else:
                cells.append(_cell(records, _split_of(batch, grasps, split)))
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    oracle = 100 * np.mean(list(best.values()))
    print(f"per-label best of these settings (an oracle): {oracle:.1f} %")


def _scored(folder: Path) -> list[dict]:
    """The scored records of a scoring folder's results.jsonl."""
    lines = (folder / "results.jsonl").read_text().splitlines()
    return [r for r in map(json.loads, lines) if r["status"] == "scored"]


def _split_of(copies, grasps, split) -> list[set[str]]:
    """The split of broken ``copies`` (one per grasp, in order): each copy goes with the
    half of the grasp it was made from."""
    by_source = {c.id: g.id for c, g in zip(copies, grasps, strict=True)}
    return [{c for c, g in by_source.items() if g in ids} for ids in split]


def _merge(into: dict, ok: dict) -> None:
    for key, held in ok.items():
        into[key] = into.get(key, False) or bool(held)


def _halves(ok: dict, split, source) -> str:
    parts = []
    for ids in split:
        picked = [s for i, s in ok.items() if source(i) in ids]
        parts.append(f"{100 * np.mean(picked):.1f}" if picked else "-")
    return " / ".join(parts)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--labels", default=str(SHARED / "dexycb_train_labels.pkl"))
    parser.add_argument("--meshes", default=str(SHARED / "meshes"))
    parser.add_argument("--hand", choices=("mano", "shadow", "both"), default="both")
    parser.add_argument("--policy", choices=("scripted", "ppo", "both"), default="both")
    parser.add_argument("--no-broken", action="store_true", help="skip the broken copies")
    parser.add_argument("--no-real-mass", action="store_true", help="skip the real masses")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--out", default=None, help="keep the grasp file and scoring folders")
    parser.add_argument("--levers", action="store_true", help="the v1 settings one at a time")
    parser.add_argument("--forces", action="store_true", help="the grip at the release")
    parser.add_argument("--insets", action="store_true", help="Shadow fingertip insets")
    parser.add_argument(
        "--contact-stage", action="store_true", help="Shadow fits without / with the object"
    )
    args = parser.parse_args()

    labels = Path(args.labels)
    if not labels.is_file():
        print(f"no label file at {labels}: pass --labels (D-Grasp's dexycb_*_labels.pkl)")
        return 0

    from semgrasp_env import score_grasps
    from semgrasp_env.importers import import_dgrasp
    from semgrasp_env.synthesis import perturb

    out = Path(args.out or tempfile.mkdtemp(prefix="dexycb-bench-"))
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    imported = import_dgrasp(labels, args.meshes, out / "labels.npz", overwrite=True)
    grasps = imported.grasps
    objects = sorted(imported.objects)
    half = {o: i % 2 for i, o in enumerate(objects)}
    split = [
        {g.id for g in grasps if half[g.object] == 0},
        {g.id for g in grasps if half[g.object] == 1},
        {g.id for g in grasps},
    ]
    print(f"{labels.name}: {len(grasps)} grasps of {len(objects)} objects (import "
          f"{time.perf_counter() - start:.0f} s); split A = {', '.join(objects[0::2])}; "
          f"B = {', '.join(objects[1::2])}")  # fmt: skip
    broken = {
        "opened half way": perturb(grasps, finger_open=0.5, seed=0),
        "wrist 3 cm back": perturb(grasps, translation_m=0.03, direction="back", seed=0),
    }

    if args.insets:
        _run_insets(grasps, broken, split, out, args.workers, not args.no_broken)
        return 0
    if args.contact_stage:
        _run_contact_stage(grasps, broken, split, out, args.workers, not args.no_broken)
        return 0

    if args.levers or args.forces:
        import os

        workers = args.workers or len(os.sched_getaffinity(0))
        if args.levers:
            _run_levers(grasps, broken, split, workers)
        if args.forces:
            for hand in ("mano", "shadow") if args.hand == "both" else (args.hand,):
                _run_forces(grasps, hand, workers)
        return 0

    hands = ("mano", "shadow") if args.hand == "both" else (args.hand,)
    policies = ("scripted", "ppo") if args.policy == "both" else (args.policy,)
    rows = []
    displacement = None
    for hand in hands:
        for policy in policies:
            name = "scripted" if policy == "scripted" else hand  # the shipped PPO policy
            runs = [("labels, 0.3 kg", grasps, {"object_mass": 0.3}, split)]
            if not args.no_real_mass:
                runs.append(("labels, real masses", grasps, {}, split))
            if not args.no_broken:
                for label, copies in broken.items():
                    runs.append((label + ", 0.3 kg", copies, {"object_mass": 0.3},
                                 _split_of(copies, grasps, split)))  # fmt: skip
            for label, batch, env_kwargs, halves in runs:
                metrics = policy == "scripted" and label == "labels, 0.3 kg"
                t0 = time.perf_counter()
                folder = out / f"{hand}-{policy}-{label.replace(' ', '_').replace(',', '')}"
                summary = score_grasps(
                    batch, folder, hand=hand, policy=name, workers=args.workers,
                    metrics=metrics, pictures=0, env_kwargs=env_kwargs, progress=False,
                )  # fmt: skip
                records = _scored(folder)
                if metrics and hand == "mano":
                    d = [r["displacement_cm"] for r in records if r.get("displacement_cm")]
                    displacement = np.percentile(d, [25, 50, 75]) if d else None
                formed = np.nanmedian([r.get("formation_error_m") or np.nan for r in records])
                rows.append((hand, policy, label, _cell(records, halves),
                             summary.get("n"), 100 * formed, time.perf_counter() - t0))  # fmt: skip
                print(f"  {hand:6s} {policy:8s} {label:26s} A / B / all: {rows[-1][3]} %  "
                      f"(formation error median {rows[-1][5]:.2f} cm; {rows[-1][6]:.0f} s)",
                      flush=True)  # fmt: skip

    print()
    print("| hand | policy | set | success A / B / all (%) |")
    print("| --- | --- | --- | --- |")
    for hand, policy, label, cell, _n, _f, _s in rows:
        print(f"| {hand} | {policy} | {label} | {cell} |")
    if displacement is not None:
        lo, mid, hi = displacement
        print(f"\nsimulation displacement (MANO, scripted, 0.3 kg): median {mid:.2f} cm "
              f"(quartiles {lo:.2f}-{hi:.2f})")  # fmt: skip
    print(f"reference: D-Grasp's policy holds {100 * DGRASP_TRAIN_SUCCESS:.1f} % of its DexYCB "
          f"training labels (RaiSim table drop); the SemGrasp paper's ground-truth "
          f"displacement {SEED_GT_DISPLACEMENT_CM} cm")  # fmt: skip
    print(f"targets: MANO scripted >= {100 * TARGETS['mano']:.0f} %, Shadow scripted >= "
          f"{100 * TARGETS['shadow']:.0f} % (0.3 kg), broken copies <= "
          f"{100 * TARGETS['broken']:.0f} %, displacement median <= "
          f"{TARGETS['displacement_cm']} cm; {time.perf_counter() - start:.0f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
