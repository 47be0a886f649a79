"""Small grasp sets for PPO pilot runs, made from the hand-fitted can grasp.

Until the bundled sets (``assets/grasps/default.npz``, ``heldout.npz``) exist, pilots of
``semgrasp-env train`` need grasps; this writes variations of ``tests/data/can_power.json``
(a power grasp around the can's side):

- ``pilot_train.json``: the can grasp shifted along the can's axis (dz) and tilted about
  the palm normal through the can's axis (tilt), 9 grasps;
- ``pilot_heldout.json``: the same grasp family on the bottle (an object not seen in
  training, whose body has the can's 33 mm radius), moved down onto the bottle's body.

The MANO parameters are moved exactly: a rigid motion x -> R x + t of the grasp's
keypoints is global_orient' = R * global_orient and transl' = R (J0 + transl) + t - J0
(the global rotation turns about the wrist joint J0).

    .venv/bin/python benchmarks/pilot_grasps.py --out /tmp/pilot
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from semgrasp_env import load_grasps, save_grasps
from semgrasp_env.mano.constants import REST_JOINTS
from semgrasp_env.mano.kinematics import palm_normal

REPO = Path(__file__).resolve().parents[1]
SOURCE = REPO / "tests" / "data" / "can_power.json"


def moved(grasp, R: np.ndarray, t: np.ndarray, **changes):
    """The grasp after the rigid motion x -> R x + t of its object-frame keypoints."""
    j0 = np.asarray(REST_JOINTS[0])
    go = (Rotation.from_matrix(R) * Rotation.from_rotvec(np.array(grasp.global_orient))).as_rotvec()
    transl = R @ (j0 + grasp.transl) + t - j0
    return grasp.replace(global_orient=go, transl=transl, **changes)


def variations(grasp, obj: str, dzs, tilts_deg, prefix: str):
    kp = grasp.keypoints()
    n = palm_normal(kp)
    pivot = np.array([0.0, 0.0, kp[:, 2].mean()])
    out = []
    for dz in dzs:
        for tilt in tilts_deg:
            R = Rotation.from_rotvec(np.radians(tilt) * n).as_matrix()
            t = pivot - R @ pivot + np.array([0.0, 0.0, dz])
            out.append(
                moved(
                    grasp, R, t, id=f"{prefix}_dz{1000 * dz:+.0f}mm_tilt{tilt:+.0f}",
                    object=obj, text=f"hold the {obj} (pilot variation of can_power)",
                )
            )  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for the two files")
    args = parser.parse_args()
    (base,) = load_grasps(SOURCE)
    train = variations(base, "can", (-0.005, 0.0, 0.005), (-10, 0, 10), "can")
    heldout = variations(base, "bottle", (-0.045, -0.035), (-10, 0, 10), "bottle")
    args.out.mkdir(parents=True, exist_ok=True)
    save_grasps(args.out / "pilot_train.json", train)
    save_grasps(args.out / "pilot_heldout.json", heldout)
    print(f"{len(train)} training grasps, {len(heldout)} held-out grasps -> {args.out}")


if __name__ == "__main__":
    main()
