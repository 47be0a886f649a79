"""The package's own lift test as a grasp filter: MANOLiftEnv with the scripted controller.

Synthesised grasps become the out-of-the-box reference grasps, which the MANO-like hand
takes and lifts 10 cm in :class:`~semgrasp_env.envs.mano_lift.MANOLiftEnv`. This check
runs exactly that episode (protocol "semgrasp", :class:`~semgrasp_env.controllers.
ScriptedGrasp`) and reports, per grasp, whether the object held.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from semgrasp_env.grasp import ReferenceGrasp

__all__ = ["LiftCheck", "LiftOutcome"]


class LiftOutcome(NamedTuple):
    """Verdict of one scripted lift.

    Attributes:
        success: Whether the object was lifted and slid at most 4 cm relative to the wrist.
        max_slide_m: Largest slide of the object relative to the wrist, metres.
        failure: None, or the env's failure reason ("slid", "dropped", ...).
    """

    success: bool
    max_slide_m: float
    failure: str | None


class LiftCheck:
    """Scripted lift of grasps of one object in the MANO lift environment.

    Args:
        seed: Episode seed of the first grasp (grasp ``i`` uses ``seed + i``).
        squeeze: The scripted controller's squeeze (its default, 0, when None).
        object_mass: Object mass (kg); None keeps the object's own.
        physics: MuJoCo settings of the lift scene; None for the environment's defaults.
    """

    def __init__(
        self,
        *,
        seed: int = 0,
        squeeze: float | None = None,
        object_mass: float | None = None,
        physics=None,
    ) -> None:
        self.seed = seed
        self.squeeze = squeeze
        self.object_mass = object_mass
        self.physics = physics

    def __call__(self, grasps: Sequence[ReferenceGrasp]) -> list[LiftOutcome]:
        """Lift each grasp once; grasps must name a loadable object (bundled or a path)."""
        from semgrasp_env.controllers import ScriptedGrasp
        from semgrasp_env.envs.mano_lift import MANOLiftEnv

        grasps = list(grasps)
        if not grasps:
            return []
        env = MANOLiftEnv(grasps, object_mass=self.object_mass, physics=self.physics)
        try:
            kwargs = {} if self.squeeze is None else {"squeeze": self.squeeze}
            controller = ScriptedGrasp(env, **kwargs)
            out = []
            for i in range(len(grasps)):
                obs, _ = env.reset(seed=self.seed + i, options={"grasp_index": i})
                done = False
                info: dict = {}
                while not done:
                    obs, _, terminated, truncated, info = env.step(controller(obs))
                    done = terminated or truncated
                out.append(
                    LiftOutcome(
                        bool(info["is_success"]),
                        float(info["max_slide_m"]),
                        info.get("failure"),
                    )
                )
            return out
        finally:
            env.close()
