"""A static hold test in MuJoCo: does the MANO-like hand, at a grasp, carry the object?

The hand (:func:`semgrasp_env.mano.model.hand_spec`, the simulator's own hand) is set to
the grasp and its position actuators track it, so digits that reach into the object
squeeze it; the object, free, starts at its canonical pose. After a short settling phase
without gravity (an unbalanced grasp ejects the object), gravity pulls the object along the
palm normal — the direction it hangs in the lift test, where the palm faces the table.
The grasp holds when the object never moved more than ``max_slide_m`` relative to the
palm. This filters synthesised grasps; the full lift test is the environment's job.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np
import trimesh
from numpy.typing import ArrayLike

from semgrasp_env.errors import AssetError
from semgrasp_env.mano.kinematics import keypoints, palm_normal
from semgrasp_env.mano.model import hand_spec
from semgrasp_env.mano.pose import qpos as mano_qpos

__all__ = ["HoldResult", "HoldTest"]

_GRAVITY = 9.81


class HoldResult(NamedTuple):
    """Outcome of one :class:`HoldTest` run.

    Attributes:
        held: Whether the object stayed within ``max_slide_m`` of its start in the palm frame.
        max_slide_m: Largest displacement of the object relative to the palm, metres.
    """

    held: bool
    max_slide_m: float


class HoldTest:
    """Hold test of grasps of one object (the MuJoCo model is built once).

    Args:
        hulls: Convex pieces of the object (its collision geometry), object frame, metres.
        mass_kg: Object mass.
        friction: Sliding friction of the object (MuJoCo uses the larger of the pair's
            coefficients; the hand's is 1.0).
        timestep: Simulation step, seconds.
        impratio: Ratio of frictional to normal constraint impedance (elliptic friction
            cones); MuJoCo's advice for grasping is about 10, which stops the slow creep
            of soft friction under a sustained load.

    Raises:
        AssetError: No hulls, or hulls without volume.
    """

    def __init__(
        self,
        hulls: Sequence[trimesh.Trimesh],
        *,
        mass_kg: float = 0.3,
        friction: float = 0.5,
        timestep: float = 0.002,
        impratio: float = 10.0,
    ) -> None:
        hulls = list(hulls)
        if not hulls:
            raise AssetError("HoldTest needs at least one convex hull of the object")
        volume = float(sum(abs(h.convex_hull.volume) for h in hulls))
        if not volume > 0:
            raise AssetError("the object's hulls have no volume")
        spec = hand_spec()
        spec.option.timestep = timestep
        body = spec.worldbody.add_body(name="object")
        body.add_freejoint()
        for i, h in enumerate(hulls):
            spec.add_mesh(
                name=f"object_hull_{i}",
                uservert=np.asarray(h.vertices, dtype=float).ravel().tolist(),
                userface=np.asarray(h.faces).ravel().tolist(),
            )
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_MESH,
                meshname=f"object_hull_{i}",
                density=mass_kg / volume,
                contype=1,
                conaffinity=1,
                condim=4,
                friction=[friction, 0.005, 0.0001],
            )
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = impratio
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._palm = self.model.body("palm").id
        self._object = self.model.body("object").id
        self._lo = self.model.actuator_ctrlrange[:, 0].copy()
        self._hi = self.model.actuator_ctrlrange[:, 1].copy()
        self._limited = self.model.actuator_ctrllimited.astype(bool)

    def __call__(
        self,
        global_orient: ArrayLike,
        transl: ArrayLike,
        hand_pose: ArrayLike,
        *,
        close_s: float = 0.3,
        settle_s: float = 0.2,
        seconds: float = 1.0,
        max_slide_m: float = 0.02,
    ) -> HoldResult:
        """Run the hold test for one MANO grasp (object frame).

        Phases (as in the lift protocol): ``close_s`` with the object held in place while
        the hand's position actuators track the grasp (digits that reach into the object
        come to rest on it, squeezing); ``settle_s`` released without gravity (an
        unbalanced grasp pushes the object away); ``seconds`` with gravity along the palm
        normal. The displacement is measured from the release.

        Args:
            global_orient: Wrist axis-angle (3,).
            transl: MANO translation (3,), metres.
            hand_pose: Finger axis-angles (45,).
            close_s: Closing time with the object fixed, seconds.
            settle_s: Settling time without gravity, seconds.
            seconds: Time with gravity, seconds.
            max_slide_m: Largest allowed displacement of the object in the palm frame.
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q = mano_qpos(global_orient, transl, hand_pose)
        obj0 = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        d.qpos[:51] = q
        d.qpos[51:58] = obj0
        d.ctrl[:] = np.where(self._limited, np.clip(q, self._lo, self._hi), q)
        normal = palm_normal(keypoints(global_orient, transl, hand_pose))
        m.opt.gravity[:] = 0.0
        for _ in range(round(close_s / m.opt.timestep)):
            d.qpos[51:58] = obj0
            d.qvel[51:57] = 0.0
            mujoco.mj_step(m, d)
        d.qpos[51:58] = obj0
        d.qvel[51:57] = 0.0
        mujoco.mj_forward(m, d)
        start = self._relative()
        worst = 0.0
        steps = round(settle_s / m.opt.timestep), round(seconds / m.opt.timestep)
        for phase, n_steps in enumerate(steps):
            m.opt.gravity[:] = 0.0 if phase == 0 else _GRAVITY * normal
            for _ in range(n_steps):
                mujoco.mj_step(m, d)
                worst = max(worst, float(np.linalg.norm(self._relative() - start)))
                if worst > max_slide_m:
                    return HoldResult(False, worst)
        return HoldResult(True, worst)

    def _relative(self) -> np.ndarray:
        d = self.data
        rot = d.xmat[self._palm].reshape(3, 3)
        return rot.T @ (d.xpos[self._object] - d.xpos[self._palm])
