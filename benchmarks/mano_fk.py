"""Speed and exactness of the MANO forward kinematics and the MANO-like hand's qpos.

Prints: time of `mano.keypoints` and `mano.pose.qpos` on a batch of 1000 random poses
inside the joint ranges, and the largest keypoint-site error of the MuJoCo hand against
the FK over those poses.

    .venv/bin/python benchmarks/mano_fk.py
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from semgrasp_env import mano
from semgrasp_env.mano.constants import JOINT_RANGES, KEYPOINT_SITES
from semgrasp_env.mano.kinematics import euler_to_rotvec
from semgrasp_env.mano.model import hand_model
from semgrasp_env.mano.pose import qpos


def best_of(fn, repeats=20):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    rng = np.random.default_rng(0)
    n = 1000
    go = rng.normal(size=(n, 3))
    transl = rng.normal(scale=0.1, size=(n, 3))
    euler = rng.uniform(JOINT_RANGES[..., 0], JOINT_RANGES[..., 1], size=(n, 15, 3))
    hand_pose = euler_to_rotvec(euler).reshape(n, 45)

    t_fk = best_of(lambda: mano.keypoints(go, transl, hand_pose))
    t_q = best_of(lambda: qpos(go, transl, hand_pose))
    print(f"mano.keypoints, batch of {n}: {1000 * t_fk:.2f} ms ({1e6 * t_fk / n:.2f} us/pose)")
    print(f"mano.pose.qpos, batch of {n}: {1000 * t_q:.2f} ms ({1e6 * t_q / n:.2f} us/pose)")

    m = hand_model()
    d = mujoco.MjData(m)
    ids = [m.site(s).id for s in KEYPOINT_SITES]
    kp = mano.keypoints(go, transl, hand_pose)
    q = qpos(go, transl, hand_pose)
    err = 0.0
    for i in range(n):
        d.qpos[:] = q[i]
        mujoco.mj_kinematics(m, d)
        err = max(err, float(np.abs(d.site_xpos[ids] - kp[i]).max()))
    print(f"max |keypoint site - FK| over {n} in-range poses: {err:.2e} m")


if __name__ == "__main__":
    main()
