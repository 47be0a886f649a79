"""``SemGrasp/MANOLift-v0``: the lift test with the MANO-like hand."""

from __future__ import annotations

from semgrasp_env.envs.hands import LiftHand, ManoLiftHand
from semgrasp_env.envs.lift_env import LiftEnv

__all__ = ["MANOLiftEnv"]


class MANOLiftEnv(LiftEnv):
    """Lift a reference grasp with the floating MANO-like hand (51 actuators).

    The hand is set from the reference's MANO parameters exactly (joint angles clipped to
    the hand's ranges, the residual reported in the reset info). All constructor arguments
    are those of :class:`~semgrasp_env.envs.lift_env.LiftEnv`.
    """

    def _make_hand(self) -> LiftHand:
        return ManoLiftHand()
