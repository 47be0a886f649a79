"""Speed of the lift environments against raw MuJoCo and against gymnasium-robotics.

1. For each hand: episodes with the scripted controller, timed through ``env.step`` with
   their recorded actions, and the same controls replayed with bare ``mj_step`` on the
   same compiled model from the same reset states; each side's fastest of ``--repeats``
   alternating passes counts. Prints physics steps/s of both and their ratio (target
   >= 0.9): the cost of the environment's observation, reward and bookkeeping.
2. ShadowLift against gymnasium-robotics' HandManipulateBlock-v1, physics steps/s side by
   side (the peer: ``--peer-steps`` random actions, fastest of ``--repeats`` passes).
   HandManipulateBlock crashes at reset with MuJoCo >= 3.17, so it runs in a separate
   venv with mujoco==3.2.7 (``--peer-python``; create it with
   ``python3 -m venv /work/peer-venv && /work/peer-venv/bin/pip install mujoco==3.2.7
   gymnasium-robotics``). Skipped with a note when that interpreter is missing.

    .venv/bin/python benchmarks/env_speed.py [--episodes 24] [--repeats 3] [--peer-python PATH]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

import semgrasp_env  # noqa: F401
from semgrasp_env.controllers import ScriptedGrasp
from semgrasp_env.paths import assets_dir

PEER = r"""
import json, sys, time
import gymnasium as gym, gymnasium_robotics, mujoco, numpy as np
gym.register_envs(gymnasium_robotics)
env = gym.make("HandManipulateBlock-v1")
u = env.unwrapped
n_steps, repeats = int(sys.argv[1]), int(sys.argv[2])
actions = np.random.default_rng(0).uniform(-1, 1, (n_steps, *env.action_space.shape))
best = np.inf
for _ in range(repeats):  # the same episode each time; the fastest pass counts
    env.reset(seed=0)
    t = 0.0
    for a in actions:
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        t += time.perf_counter() - t0
        if term or trunc:
            env.reset()
    best = min(best, t)
print(json.dumps({"steps": n_steps, "seconds": best, "substeps": u.n_substeps,
                  "timestep": u.model.opt.timestep, "mujoco": mujoco.__version__}))
"""


def grasp_file() -> Path:
    default = assets_dir() / "grasps" / "default.npz"
    if default.exists():
        return default
    return Path(__file__).resolve().parents[1] / "tests" / "data" / "can_power.json"


def record_episode(env, controller, seed: int, options: dict) -> tuple[list, list]:
    """Play one episode with ``controller``; return its actions and, per step, the
    (ctrl, eq_active) the env set, for :func:`replay_seconds`."""
    u = env.unwrapped
    obs, _ = env.reset(seed=seed, options=options)
    actions, controls = [], []
    done = False
    while not done:
        actions.append(controller(obs))
        obs, _, terminated, truncated, _ = env.step(actions[-1])
        controls.append((u.data.ctrl.copy(), u.data.eq_active.copy()))
        done = terminated or truncated
    return actions, controls


def replay_seconds(env, controls, seed: int, options: dict) -> float:
    """Seconds of one bare ``mj_step`` replay of recorded controls from the same reset."""
    u = env.unwrapped
    env.reset(seed=seed, options=options)
    m, d = u.model, u.data
    t0 = time.perf_counter()
    for ctrl, eq in controls:
        d.eq_active[:] = eq
        d.ctrl[:] = ctrl
        mujoco.mj_step(m, d, nstep=u.frame_skip)
    return time.perf_counter() - t0


def measure(env_id: str, episodes: int, repeats: int) -> dict:
    """Each episode is played once with the scripted controller to record its actions, then
    ``repeats`` times through ``env.step`` and ``repeats`` times as a bare mj_step replay
    of the controls the env set, alternating (so machine load hits both alike) and
    keeping each side's fastest pass (as ``timeit`` does: the least disturbed one)."""
    env = gym.make(env_id, grasps=str(grasp_file()))
    u = env.unwrapped
    controller = ScriptedGrasp(env)
    n_grasps = len(u.grasps)
    env_time = raw_time = 0.0
    steps = 0
    for ep in range(episodes):
        options = {"grasp_index": ep % n_grasps}
        actions, controls = record_episode(env, controller, ep, options)
        final = u.data.qpos.copy()
        best_env = best_raw = np.inf
        for _ in range(repeats):
            env.reset(seed=ep, options=options)
            t0 = time.perf_counter()
            for action in actions:
                env.step(action)
            best_env = min(best_env, time.perf_counter() - t0)
            if not np.array_equal(u.data.qpos, final):
                raise RuntimeError(f"{env_id}: episode {ep} is not deterministic")
            best_raw = min(best_raw, replay_seconds(env, controls, ep, options))
            if not np.allclose(u.data.qpos, final, atol=1e-6):
                raise RuntimeError(f"{env_id}: the replay of episode {ep} diverged from the env")
        env_time += best_env
        raw_time += best_raw
        steps += len(actions)
    env.close()
    physics_steps = steps * u.frame_skip
    return {
        "env_id": env_id,
        "physics_steps": physics_steps,
        "env_rate": physics_steps / env_time,
        "raw_rate": physics_steps / raw_time,
        "ratio": raw_time / env_time,
        "env_steps_per_s": steps / env_time,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=24)
    parser.add_argument("--repeats", type=int, default=3, help="timed passes per episode")
    parser.add_argument("--peer-python", default="/work/peer-venv/bin/python")
    parser.add_argument("--peer-steps", type=int, default=1000)
    args = parser.parse_args()
    print(f"grasps: {grasp_file()}")
    print(
        f"{'env':<26} {'env phys steps/s':>17} {'raw mj_step/s':>14} {'ratio':>6} "
        f"{'env steps/s':>12}"
    )
    shadow = None
    for env_id in ("SemGrasp/MANOLift-v1", "SemGrasp/ShadowLift-v2"):
        r = measure(env_id, args.episodes, args.repeats)
        shadow = r if "Shadow" in env_id else shadow
        print(
            f"{env_id:<26} {r['env_rate']:17.0f} {r['raw_rate']:14.0f} {r['ratio']:6.3f} "
            f"{r['env_steps_per_s']:12.0f}"
        )
    peer = Path(args.peer_python)
    if not peer.exists():
        print(f"\nHandManipulateBlock-v1: skipped ({peer} missing; see this script's docstring)")
        return
    out = subprocess.run(
        [str(peer), "-c", PEER, str(args.peer_steps), str(args.repeats)],
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        print(f"\nHandManipulateBlock-v1 failed:\n{out.stderr[-2000:]}")
        return
    p = json.loads(out.stdout.strip().splitlines()[-1])
    peer_rate = p["steps"] * p["substeps"] / p["seconds"]
    print(
        f"\nper physics step (timestep {p['timestep']} s both): "
        f"ShadowLift-v2 {shadow['env_rate']:.0f}/s (mujoco {mujoco.__version__}) vs "
        f"HandManipulateBlock-v1 {peer_rate:.0f}/s (mujoco {p['mujoco']}, "
        f"{p['substeps']} substeps per step): ratio {shadow['env_rate'] / peer_rate:.2f}"
    )


if __name__ == "__main__":
    sys.exit(main())
