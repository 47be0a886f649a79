"""Quality and speed of the MANO -> Shadow retargeter, side by side with plain mink IK.

Prints, for the retargeter (``retarget.to_shadow`` defaults) and for the baseline:

1. Round trip: random Shadow poses inside the joint ranges with the distal coupling kept
   (``retarget.samples.random_shadow_poses``) -> their keypoints -> retarget from the
   neutral start: median / p95 / max keypoint error over all 21 keypoints.
   Targets: median <= 2 mm, p95 <= 5 mm.
2. Natural MANO grasps (``retarget.samples.natural_mano_grasps``: six built prototypes
   and random blends of them, every MANO hinge inside ``mano.constants.JOINT_RANGES``):
   median / p95 fingertip residual, the largest joint-limit violation (target: none
   beyond 1e-3 rad), the coupling (target: every coupling tendon inside its range; we
   count fits within 1e-6 m of it), joints left within 0.01 rad of a limit (where the
   model's own joint-limit margin already acts), unreachable fits.
3. Time per grasp: wall clock and CPU time of this process (the CPU time is what the
   machine's load from other processes disturbs least). Target: <= 2 ms per grasp.

Baseline ("plain mink IK"): the same targets, wrist initialisation, start posture,
palm-orientation FrameTask, posture task and iteration budget, but the keypoints as 21
stock position-only ``mink.FrameTask`` s (orientation cost 0, target rotation identity,
as one would write it), mink's default limits (``ConfigurationLimit``) and no joint-limit
loss, no coupling task, no coupling limit. A third row switches off only the limit loss
and the coupling in the retargeter itself, to separate their effect from the task
implementation.

4. DexYCB (``--dexycb``; D-Grasp's training labels from ``../shared/data/dgrasp-dexycb/``,
   imported with ``semgrasp_env.importers.import_dgrasp``): the fits the Shadow lift makes
   (``semgrasp_env.envs.hands.retarget_grasps``) without and with the contact stage, measured
   against the objects' hulls: how many MANO contacts (parts within 3 mm) end with their
   Shadow links within 1 mm of the surface, penetration, fingertip error where the digit's
   distal part is not in contact, ms per grasp; and the contacts the Shadow hand can reach
   alone (each part's contact task the only one, weight 20, 32 iterations, ends within 1
   mm with full or with half steps), the issue's denominator, with the share of them the
   stage puts within 1 mm (also per half of the objects, split as ``benchmarks/dexycb.py``
   does).
   ``--lift`` adds the scripted Shadow lift of
   both fits (0.3 kg) on the labels and on the bundled default set.
5. Sequences (``--sequence RECORDING``: dex-retargeting's ``example/profiling/
   human_joint_right.pkl``, 621 frames of a right hand): ``retarget.to_shadow_sequence``
   beside independent fits and beside dex-retargeting 0.5.0 run in its own venv
   (``--peer-python``; ``python3 -m venv /work/peer-dex && /work/peer-dex/bin/pip install
   torch==2.13.0 dex_retargeting==0.5.0 six trimesh``; its Shadow URDF from the dex-urdf
   repository, ``--peer-urdf-dir`` holding ``shadow_hand/shadow_hand_right.urdf``): mean
   change of the 22 finger joints per frame, frames with a jump over 0.2 rad, fingertip
   error median (ours: pad sites to their targets; the peer's: its tip links to the MANO
   tips it is given), ms per frame. Targets: <= 0.016 rad, <= 2 mm, <= 5 ms.

    .venv/bin/python benchmarks/retargeting.py            # N = 500 per set
    .venv/bin/python benchmarks/retargeting.py --n 100    # quicker
    .venv/bin/python benchmarks/retargeting.py --n 0 --dexycb --lift
    .venv/bin/python benchmarks/retargeting.py --n 0 --sequence human_joint_right.pkl \
        --peer-urdf-dir dex-urdf/robots/hands
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import tempfile
import time
from pathlib import Path

import mink
import numpy as np
from semgrasp_env.retarget import RetargetConfig, Retargeter
from semgrasp_env.retarget.keypoint_map import keypoint_weights
from semgrasp_env.retarget.samples import (
    natural_mano_grasps,
    random_shadow_poses,
    shadow_keypoints,
)

from semgrasp_env import retarget


class PlainMinkIK(Retargeter):
    """The baseline: stock mink FrameTasks, default limits, no limit loss, no coupling."""

    def __init__(self, config: RetargetConfig) -> None:
        super().__init__(
            dataclasses.replace(config, limit_weight=0.0, coupling_weight=0.0, hard_coupling=False)
        )
        self.frames = [
            mink.FrameTask(site, "site", position_cost=w, orientation_cost=0.0)
            for site, w in zip(config.keypoint_sites, keypoint_weights(config), strict=True)
        ]
        self.tasks = [*self.frames, self.palm_task, self.posture_task]
        self.limits = [mink.ConfigurationLimit(self.model)]

    def set_targets(self, targets: np.ndarray) -> None:
        super().set_targets(targets)  # the keypoint task only measures the residuals here
        for frame, t in zip(self.frames, targets, strict=True):
            frame.set_target(mink.SE3.from_translation(t))


SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "dgrasp-dexycb"

# dex-retargeting on the recording, run by the peer's venv: argv = URDF dir, recording.
PEER_SEQUENCE = r"""
import json, sys, time
import numpy as np
from dex_retargeting.retargeting_config import RetargetingConfig
RetargetingConfig.set_default_urdf_dir(sys.argv[1])
kp = np.asarray(np.load(sys.argv[2], allow_pickle=True))
tips = ["thtip", "fftip", "mftip", "rftip", "lftip"]
links = tips + ["thmiddle", "ffmiddle", "mfmiddle", "rfmiddle", "lfmiddle"]
human = [4, 8, 12, 16, 20, 2, 6, 10, 14, 18]
urdf = "shadow_hand/shadow_hand_right.urdf"
modes = {
    "position (offline)": dict(type="position", urdf_path=urdf, target_link_names=links,
        target_link_human_indices=human, add_dummy_free_joint=True, low_pass_alpha=1),
    "vector (teleop, low-pass 0.2)": dict(type="vector", urdf_path=urdf,
        target_origin_link_names=["palm"] * 10, target_task_link_names=links,
        scaling_factor=1.2, target_link_human_indices=[[0] * 10, human], low_pass_alpha=0.2),
}
out = {}
for name, cfg in modes.items():
    r = RetargetingConfig.from_dict(cfg).build()
    idx = r.optimizer.target_link_human_indices
    robot = r.optimizer.robot
    finger = [i for i, n in enumerate(robot.dof_joint_names)
              if not n.startswith("dummy") and "WR" not in n]
    tip_ids = [robot.get_link_index(t) for t in tips]
    qs, errs, seconds = [], [], 0.0
    for k in kp:
        ref = k[idx] if cfg["type"] == "position" else k[idx[1]] - k[idx[0]]
        t0 = time.perf_counter()
        q = r.retarget(ref)
        seconds += time.perf_counter() - t0
        qs.append(q[finger])
        if cfg["type"] == "position":
            robot.compute_forward_kinematics(q)
            pos = np.array([robot.get_link_pose(i)[:3, 3] for i in tip_ids])
            errs.append(np.linalg.norm(pos - k[[4, 8, 12, 16, 20]], axis=1))
    dq = np.abs(np.diff(np.array(qs), axis=0))
    out[name] = dict(change=float(dq.mean()), jumps=float(np.mean(dq.max(1) > 0.2)),
                     tip=float(np.median(errs)) if errs else None,
                     ms=1000 * seconds / len(kp), joints=len(finger))
print(json.dumps(out))
"""


def _contact_figures(fits) -> dict:
    gaps = np.concatenate([f.contact_gaps[f.contacts] for f in fits])
    pen = np.array([f.penetration for f in fits])
    distal = [3, 6, 9, 12, 15]  # contact parts of the five distal phalanges
    free_tips = [
        f.tip_residuals[i] for f in fits for i, p in enumerate(distal) if not f.contacts[p]
    ]
    return {
        "contacts": gaps.size,
        "within": 100 * np.mean(np.abs(gaps) <= 0.001),
        "deep": 100 * np.mean(gaps < -0.001),
        "pen50": 1000 * np.median(pen),
        "pen95": 1000 * np.percentile(pen, 95),
        "tip": 1000 * np.median([f.tip_residuals for f in fits]),
        "free_tip": 1000 * np.median(free_tips),
    }


def _reachable_alone(grasps, fits, assets) -> tuple[np.ndarray, np.ndarray]:
    """Per MANO contact of ``fits``: can the Shadow hand put that part alone within 1 mm of
    the surface, and did the fit put it there? "Alone": its contact task the only one
    active, weight 20, 32 iterations, and either full Gauss-Newton steps or half steps
    puts it there (each reaches contacts the other misses). The denominator of the issue's
    ">= 90 % of the contacts the Shadow hand can reach"."""
    from semgrasp_env.retarget import as_signed_distance

    solvers = [
        RetargetConfig(contact_weight=20.0, contact_iterations=32, contact_step=step).build()
        for step in (1.0, 0.5)
    ]
    sdfs = {
        name: as_signed_distance([np.asarray(h.vertices) for h in asset.hulls])
        for name, asset in assets.items()
    }
    reach, within = [], []
    for g, fit in zip(grasps, fits, strict=True):
        for part in np.flatnonzero(fit.contacts):
            only = np.zeros_like(fit.contacts)
            only[part] = True
            reach.append(
                any(
                    abs(s.fit(g.keypoints(), sdfs[g.object], contacts=only).contact_gaps[part])
                    <= 0.001
                    for s in solvers
                )
            )
            within.append(abs(fit.contact_gaps[part]) <= 0.001)
    return np.array(reach), np.array(within)


def dexycb_section(labels: Path, meshes: Path, lift: bool, workers: int | None) -> None:
    from semgrasp_env import score_grasps
    from semgrasp_env.envs.hands import retarget_grasps
    from semgrasp_env.importers import import_dgrasp

    out = Path(tempfile.mkdtemp(prefix="retarget-bench-"))
    grasps = import_dgrasp(labels, meshes, out / "labels.npz", overwrite=True).grasps
    print(f"4. DexYCB: {len(grasps)} labels of {labels.name}; fits measured on the objects' hulls")
    from semgrasp_env.objects import load_object

    assets = {name: load_object(name) for name in sorted({g.object for g in grasps})}
    measured_only = RetargetConfig(contact_iterations=0)  # the keypoint fit, measured
    print(f"   {'':22} {'contacts':>8} {'<=1mm':>6} {'>1mm in':>7} {'pen p50':>7} {'pen p95':>7} "
          f"{'tip med':>7} {'free tip':>8} {'ms':>6}")  # fmt: skip
    # Once first, untimed: loads the contact stage's compiled kernels from numba's cache
    # (compiled into it on a machine's first run, a few seconds).
    retarget_grasps(grasps[:1], with_object=True, assets=assets)
    for name, config in (("keypoints only", measured_only), ("contact stage", None)):
        t0 = time.perf_counter()
        fits = retarget_grasps(grasps, with_object=True, config=config, assets=assets)
        ms = 1000 * (time.perf_counter() - t0) / len(grasps)
        f = _contact_figures(fits)
        print(f"   {name:22} {f['contacts']:8d} {f['within']:5.1f}% {f['deep']:6.1f}% "
              f"{f['pen50']:7.2f} {f['pen95']:7.2f} {f['tip']:7.2f} {f['free_tip']:8.2f} "
              f"{ms:6.2f}")  # fmt: skip
    print(
        "   <=1mm: MANO contacts whose Shadow links end within 1 mm of the surface (all "
        "contacts, reachable or not); >1mm in: deeper than 1 mm; pen: deepest probe, mm; "
        "free tip: fingertips whose distal phalanx is not in contact, mm"
    )
    t0 = time.perf_counter()
    reach, within = _reachable_alone(grasps, fits, assets)
    objects = sorted(assets)
    half = np.array([objects.index(g.object) % 2 for g in grasps])
    per_contact = np.concatenate(
        [np.full(f.contacts.sum(), h) for f, h in zip(fits, half, strict=True)]
    )
    shares = [100 * within[reach & (per_contact == h)].mean() for h in (0, 1)]
    print(
        f"   reachable alone: {100 * reach.mean():.1f} % of the {reach.size} contacts (the "
        "part's own contact task, weight 20, 32 full or half steps, ends within 1 mm); the "
        f"contact stage puts {100 * within[reach].mean():.1f} % of those within 1 mm "
        f"(objects split A / B as in benchmarks/dexycb.py: {shares[0]:.1f} / {shares[1]:.1f} "
        f"%; {time.perf_counter() - t0:.0f} s)"
    )
    print(
        "   targets: <=1mm >= 90 % of reachable contacts, pen p95 <= 2 mm, free tip <= 5 mm, "
        "<= 10 ms per grasp"
    )
    if not lift:
        return
    from semgrasp_env.paths import grasp_file

    print("   scripted Shadow lift, 0.3 kg (success %):")
    for set_name, batch in (("DexYCB labels", grasps), ("bundled default set", None)):
        cells = []
        for with_object in (False, True):
            folder = out / f"lift-{len(cells)}-{set_name.split()[0]}"
            summary = score_grasps(
                batch if batch is not None else grasp_file("default"), folder, hand="shadow",
                policy="scripted", workers=workers, metrics=False, pictures=0, progress=False,
                env_kwargs={"object_mass": 0.3, "fit_with_object": with_object},
            )  # fmt: skip
            cells.append(f"{100 * summary['success_rate']:.1f}")
        print(f"     {set_name:22} keypoints only {cells[0]} %, contact stage {cells[1]} %")


def sequence_section(recording: Path, peer_python: Path, urdf_dir: Path | None) -> None:
    kp = np.asarray(np.load(recording, allow_pickle=True), dtype=float)
    print(f"5. sequence: {recording.name}, {len(kp)} frames; 22 finger joints")
    config = RetargetConfig()
    solver = config.build()
    solver.fit(kp[0])
    rows = {}
    for name, fit in (
        (f"to_shadow_sequence (velocity_weight {config.velocity_weight})",
         lambda: solver.fit_sequence(kp)),
        ("independent fits (to_shadow)", lambda: [solver.fit(k) for k in kp]),
    ):  # fmt: skip
        t0 = time.perf_counter()
        fits = fit()
        ms = 1000 * (time.perf_counter() - t0) / len(kp)
        dq = np.abs(np.diff([f.qpos[6:] for f in fits], axis=0))
        tip = float(np.median([f.tip_residuals for f in fits]))
        rows[name] = dict(change=dq.mean(), jumps=np.mean(dq.max(1) > 0.2), tip=tip, ms=ms)
    if urdf_dir is not None and peer_python.exists():
        done = subprocess.run(
            [str(peer_python), "-c", PEER_SEQUENCE, str(urdf_dir), str(recording)],
            capture_output=True, text=True, check=False,
        )  # fmt: skip
        if done.returncode == 0:
            peer = json.loads(done.stdout.strip().splitlines()[-1])
            rows.update({f"dex-retargeting 0.5.0 {k}": v for k, v in peer.items()})
        else:
            print(f"   dex-retargeting failed: {done.stderr.strip().splitlines()[-1:]}")
    else:
        print("   dex-retargeting: skipped (pass --peer-python and --peer-urdf-dir)")
    print(f"   {'':48} {'rad/frame':>9} {'jumps':>6} {'tip mm':>7} {'ms':>6}")
    for name, r in rows.items():
        tip = "-" if r["tip"] is None else f"{1000 * r['tip']:.2f}"
        print(f"   {name:48} {r['change']:9.4f} {100 * r['jumps']:5.1f}% {tip:>7} {r['ms']:6.2f}")
    print("   targets: <= 0.016 rad per frame, fingertip median <= 2 mm, <= 5 ms per frame")


def run(solver: Retargeter, keypoints: np.ndarray):
    solver.fit(keypoints[0])  # warm-up (first-call allocations)
    wall, cpu = time.perf_counter(), time.process_time()
    fits = [solver.fit(k) for k in keypoints]
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return fits, 1000 * wall / len(keypoints), 1000 * cpu / len(keypoints)


def near_limit_share(solver: Retargeter, fits) -> float:
    m = solver.model
    lim = m.jnt_limited.astype(bool)
    q = np.array([f.qpos for f in fits])[:, m.jnt_qposadr[lim]]
    lo, hi = m.jnt_range[lim].T
    return float(np.mean(np.minimum(q - lo, hi - q) < 0.01))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=500, help="grasps per set (default 500)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dexycb", action="store_true", help="section 4: DexYCB labels")
    parser.add_argument("--labels", default=str(SHARED / "dexycb_train_labels.pkl"))
    parser.add_argument("--meshes", default=str(SHARED / "meshes"))
    parser.add_argument("--lift", action="store_true", help="section 4: the scripted lift too")
    parser.add_argument("--workers", type=int, default=None, help="lift scoring workers")
    parser.add_argument("--sequence", default=None, metavar="RECORDING", help="section 5")
    parser.add_argument("--peer-python", default="/work/peer-dex/bin/python")
    parser.add_argument("--peer-urdf-dir", default=None)
    args = parser.parse_args()
    if args.n > 0:
        grasp_sections(args)
    if args.dexycb:
        if Path(args.labels).is_file():
            print()
            dexycb_section(Path(args.labels), Path(args.meshes), args.lift, args.workers)
        else:
            print(f"\n4. DexYCB: skipped (no label file at {args.labels}; pass --labels)")
    if args.sequence:
        print()
        urdf = Path(args.peer_urdf_dir) if args.peer_urdf_dir else None
        sequence_section(Path(args.sequence), Path(args.peer_python), urdf)


def grasp_sections(args: argparse.Namespace) -> None:

    config = RetargetConfig()
    solvers = {
        "retarget (defaults)": retarget.retargeter(config),
        "plain mink IK": PlainMinkIK(config),
        "retarget, no limit loss/coupling": RetargetConfig(
            limit_weight=0.0, coupling_weight=0.0, hard_coupling=False
        ).build(),
    }
    model = solvers["retarget (defaults)"].model
    q = random_shadow_poses(model, args.n, seed=args.seed)
    round_trip = shadow_keypoints(model, q, config)
    natural, _, _ = natural_mano_grasps(args.n, seed=args.seed + 1)

    load = os.getloadavg()
    print(f"retarget benchmark: {args.n} grasps per set, seed {args.seed}")
    print(
        f"config: max_iterations={config.max_iterations}, step_tol={config.step_tol_rad} rad, "
        f"solver={config.solver}; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} "
        f"on {os.cpu_count()} CPUs"
    )
    print()
    print("1. round trip (random Shadow poses -> keypoints -> retarget), all 21 keypoints, mm")
    cols = f"{'median':>7} {'p95':>7} {'max':>7} {'iters':>6} {'wall ms':>8} {'cpu ms':>7}"
    print(f"   {'':34} {cols}")
    for name, solver in solvers.items():
        fits, wall, cpu = run(solver, round_trip)
        res = 1000 * np.concatenate([f.residuals for f in fits])
        iters = np.mean([f.iterations for f in fits])
        print(
            f"   {name:34} {np.median(res):7.3f} {np.percentile(res, 95):7.3f} {res.max():7.2f} "
            f"{iters:6.2f} {wall:8.3f} {cpu:7.3f}"
        )
    print("   targets: median <= 2 mm, p95 <= 5 mm, <= 2 ms per grasp")
    print()
    print("2. natural MANO grasps (built prototypes and blends, inside JOINT_RANGES)")
    head = (
        f"   {'':34} {'tip med':>7} {'tip p95':>7} {'all med':>7} {'lim max':>9} "
        f"{'lim>1e-3':>8} {'coupled':>8} {'coup max':>9} {'near lim':>8} {'unreach':>7} "
        f"{'wall ms':>8} {'cpu ms':>7}"
    )
    print(head)
    print(
        f"   {'':34} {'mm':>7} {'mm':>7} {'mm':>7} {'rad':>9} {'fits':>8} {'fits':>8} "
        f"{'m':>9} {'joints':>8} {'fits':>7}"
    )
    for name, solver in solvers.items():
        fits, wall, cpu = run(solver, natural)
        tips = 1000 * np.array([f.tip_residuals for f in fits])
        res = 1000 * np.array([f.residuals for f in fits])
        lim = np.array([f.max_limit_violation for f in fits])
        coup = np.array([f.coupling_violation for f in fits])
        print(
            f"   {name:34} {np.median(tips):7.2f} {np.percentile(tips, 95):7.2f} "
            f"{np.median(res):7.2f} {lim.max():9.1e} {np.sum(lim > 1e-3):8d} "
            f"{100 * np.mean(coup <= 1e-6):7.1f}% {coup.max():9.1e} "
            f"{100 * near_limit_share(solver, fits):7.1f}% {sum(f.unreachable for f in fits):7d} "
            f"{wall:8.3f} {cpu:7.3f}"
        )
    print(
        "   targets: no joint beyond its range by > 1e-3 rad, coupling kept (coupled = fits "
        "whose coupling tendons are all within 1e-6 m of their range), <= 2 ms per grasp"
    )
    print(
        f"   near lim = finger joints within 0.01 rad of a range end; unreach = a fingertip "
        f"off by > {1000 * config.unreachable_tip_m:.0f} mm"
    )


if __name__ == "__main__":
    main()
