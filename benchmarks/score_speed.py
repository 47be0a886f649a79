"""Scoring throughput: grasps per second of ``score_grasps``, against the physics limit.

Prints, per configuration (workers, physical metrics on/off):

- grasps/s end to end (one ``score_grasps`` call in a fresh interpreter, timed from call
  to return, as a CLI run pays it: worker start, the call's own imports, episodes,
  metrics, summary and plots; no pictures), and the rate once running (from a run of 2
  grasps per worker subtracted);
- the physics limit: the raw ``mujoco.mj_step`` rate over real episodes (one scripted
  episode per object, its controls replayed with bare ``mj_step`` on the same scene)
  divided by the mean physics steps of those episodes, times the workers; and the ratio
  of the two.

Target (issue 8): >= 10 grasps/s on 2 cores with the scripted policy.

``--backend ray`` (issue 20; needs ``pip install semgrasp-env[ray]``) times instead, on the
same grasps in one run: the local pool and the Ray backend side by side per worker count
(Ray: a local instance started by the call, as ``score --backend ray`` without
``--address``; target >= 0.8 x the local pool for 144 grasps), then a simulated
multi-node cluster (``ray.cluster_utils.Cluster``: one raylet of 1 CPU per node, all on
this machine, started before the timed call as an existing cluster is) with 1 and 2
nodes: how throughput grows with nodes, as far as this machine's 2 cores let it show.

Grasps: the bundled default set (``assets/grasps/default.npz``) or ``--grasps FILE``.
Failed lifts end early, so the rate depends on the set: the figure is quoted with the mean
episode length it prints.

    .venv/bin/python benchmarks/score_speed.py                  # 2 workers, metrics on/off
    .venv/bin/python benchmarks/score_speed.py --n 120 --workers 1 2
    .venv/bin/python benchmarks/score_speed.py --backend ray --n 144 --workers 1 2
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _grasps(path: str | None, n: int):
    import dataclasses

    from semgrasp_env.grasp_io import load_grasps

    if path is None and (REPO / "assets" / "grasps" / "default.npz").exists():
        path = str(REPO / "assets" / "grasps" / "default.npz")
    if path is not None:
        base, source = load_grasps(path), path
    else:
        sys.path.insert(0, str(REPO / "tests"))
        from scoring_grasps import can_grasps

        base, source = can_grasps(12), "tests/scoring_grasps.py can grasps (bundled set missing)"
    grasps = [
        dataclasses.replace(base[i % len(base)], id=f"{base[i % len(base)].id}#{i}")
        for i in range(n)
    ]
    return grasps, source


def physics_limit(grasps, hand: str = "mano") -> tuple[float, float, int]:
    """The raw ``mj_step`` rate over real episodes: one scripted episode per object of
    ``grasps`` (its first grasp), whose controls are replayed with bare ``mj_step`` on the
    same scene from the same reset (fastest of 3 passes). Returns (physics steps per
    second, mean physics steps per episode, physics steps of a full episode)."""
    from env_speed import record_episode, replay_seconds  # benchmarks/ is on sys.path

    from semgrasp_env.controllers import ScriptedGrasp
    from semgrasp_env.scoring.envs import make_env

    env = make_env(hand, grasps)
    base = env.unwrapped
    controller = ScriptedGrasp(env)
    first: dict[str, int] = {}
    for i, g in enumerate(grasps):
        first.setdefault(g.object, i)
    steps, seconds = 0, 0.0
    for i in first.values():
        options = {"grasp_index": i}
        _, controls = record_episode(env, controller, 0, options)
        seconds += min(replay_seconds(env, controls, 0, options) for _ in range(3))
        steps += len(controls) * base.frame_skip
    full = base.max_steps * base.frame_skip
    env.close()
    return steps / seconds, steps / len(first), full


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--grasps", default=None, help="grasp file (default: bundled set)")
    parser.add_argument("--n", type=int, default=60, help="grasps scored per run")
    parser.add_argument("--workers", type=int, nargs="+", default=[2])
    parser.add_argument("--hand", choices=("mano", "shadow"), default="mano")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    if args.backend == "ray":
        ray_comparison(args)
        print(f"Load average before the runs: {load_before:.2f}, after: "
              f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")  # fmt: skip
        return

    grasps, source = _grasps(args.grasps, args.n)
    rate, steps, steps_full = physics_limit(grasps, args.hand)
    per_core = rate / steps
    print(f"grasps: {len(grasps)} from {source}; hand {args.hand}, scripted policy")
    print(
        f"raw mj_step over one episode per object: {rate:,.0f} steps/s on one core; "
        f"episodes took {steps:.0f} of {steps_full} physics steps (failures end early) "
        f"-> physics limit {per_core:.1f} grasps/s per core"
    )
    print()
    print(
        f"{'workers':>7} {'metrics':>7} {'grasps/s':>9} {'marginal':>9} {'limit':>7} "
        f"{'ratio':>6} {'fixed s':>7} {'held':>6}"
    )
    for workers in args.workers:
        for metrics in (True, False):
            small = grasps[: 2 * workers]
            t_small, _ = _timed(args.grasps, len(small), workers, metrics, args.hand)
            t_full, s = _timed(args.grasps, len(grasps), workers, metrics, args.hand)
            gps = len(grasps) / t_full
            marginal = (len(grasps) - len(small)) / max(t_full - t_small, 1e-9)
            fixed = max(0.0, t_full - len(grasps) / marginal)
            limit = per_core * workers
            held = 100 * (s["success_rate"] or 0)
            print(
                f"{workers:>7} {'on' if metrics else 'off':>7} {gps:>9.1f} {marginal:>9.1f} "
                f"{limit:>7.1f} {marginal / limit:>6.2f} {fixed:>7.1f} {held:>5.0f}%"
            )
    print()
    print(
        f"grasps/s: end to end (one call in a fresh process, call to return); marginal: the "
        f"rate once running, from a run of {len(grasps)} minus one of 2 per worker; fixed: "
        "what is left (worker start, imports, summary, plots); ratio = marginal / limit."
    )
    print()
    load = os.getloadavg()[0]
    cpus = os.cpu_count()
    print(f"Load average before the runs: {load_before:.2f}, after: {load:.2f} on {cpus} CPUs")


def ray_comparison(args) -> None:
    grasps, source = _grasps(args.grasps, args.n)
    print(f"grasps: {len(grasps)} from {source}; hand {args.hand}, scripted policy, metrics on")
    print(f"{'workers':>7} {'local g/s':>10} {'ray g/s':>8} {'ratio':>6}")
    for workers in args.workers:
        t_local, s_local = _timed(args.grasps, len(grasps), workers, True, args.hand)
        t_ray, s_ray = _timed(args.grasps, len(grasps), workers, True, args.hand, backend="ray")
        assert s_local["success_rate"] == s_ray["success_rate"]
        print(f"{workers:>7} {len(grasps) / t_local:>10.2f} {len(grasps) / t_ray:>8.2f} "
              f"{t_local / t_ray:>6.2f}")  # fmt: skip
    print("target: ray >= 0.8 x the local pool (one call in a fresh process each; Ray's "
          "includes starting its local instance)")  # fmt: skip
    print()
    print("an existing cluster (ray.cluster_utils.Cluster, started before the timed call; "
          "one raylet per node, all on this machine):")  # fmt: skip
    print(f"{'nodes':>7} {'CPUs':>5} {'ray g/s':>8} {'vs 1 node':>9}")
    base = None
    for nodes, cpus in ((1, 1), (2, 1), (1, 2)):
        t, _ = _timed(args.grasps, len(grasps), nodes * cpus, True, args.hand, backend="ray",
                      nodes=nodes, cpus=cpus)  # fmt: skip
        rate = len(grasps) / t
        base = base or rate
        print(f"{nodes:>7} {nodes * cpus:>5} {rate:>8.2f} {rate / base:>9.2f}")
    print("(all nodes share this machine's cores: more nodes than cores cannot add speed; "
          "what is measured is that the chunks spread over nodes and the rate follows the "
          "CPUs they have)")  # fmt: skip


def _timed(grasps_arg, n: int, workers: int, metrics: bool, hand: str, **extra):
    """Wall time of one ``score_grasps`` call in a fresh interpreter (as a CLI run: the
    call's own imports, e.g. matplotlib for the plots, are paid), and its summary."""
    args = {"grasps": grasps_arg, "n": n, "workers": workers, "metrics": metrics, "hand": hand,
            **extra}  # fmt: skip
    out = subprocess.run(
        [sys.executable, __file__, "--child", json.dumps(args)],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "benchmarks")])},
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    return result["wall"], result["summary"]


def _child(spec: str) -> None:
    from semgrasp_env import score_grasps

    args = json.loads(spec)
    grasps, _ = _grasps(args["grasps"], args["n"])
    cluster = None
    address = None
    if args.get("nodes"):
        from ray.cluster_utils import Cluster

        cpus = args.get("cpus", 1)
        cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": cpus})
        for _ in range(args["nodes"] - 1):
            cluster.add_node(num_cpus=cpus)
        cluster.wait_for_nodes()
        address = cluster.address
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        s = score_grasps(
            grasps,
            out,
            hand=args["hand"],
            workers=args["workers"],
            metrics=args["metrics"],
            pictures=0,
            progress=False,
            backend=args.get("backend", "local"),
            address=address,
        )
        wall = time.perf_counter() - t
        if cluster is not None:
            import ray

            ray.shutdown()
            cluster.shutdown()
        rows = [json.loads(x) for x in (Path(out) / "results.jsonl").open()]
    assert len(rows) == len(grasps)
    print(json.dumps({"wall": wall, "summary": {"success_rate": s["success_rate"]}}))


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--child":
        _child(sys.argv[2])
    else:
        main()
