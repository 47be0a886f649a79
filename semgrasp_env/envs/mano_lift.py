"""``SemGrasp/MANOLift-v1``: the lift test with the MANO-like hand."""

from __future__ import annotations

from semgrasp_env.envs.hands import LiftHand, ManoLiftHand
from semgrasp_env.envs.lift_env import LiftEnv
from semgrasp_env.envs.validation import check_kwargs
from semgrasp_env.mano.model import ManoHandConfig

__all__ = ["MANOLiftEnv"]


class MANOLiftEnv(LiftEnv):
    """Lift a reference grasp with the floating MANO-like hand (51 actuators).

    The hand is set from the reference's MANO parameters exactly (joint angles clipped to
    the hand's ranges, the residual reported in the reset info).

    Args:
        grasps: As for :class:`~semgrasp_env.envs.lift_env.LiftEnv`.
        hand_config: Physical parameters of the hand (gains, force limits, friction);
            None for the measured defaults of :class:`~semgrasp_env.mano.model.ManoHandConfig`.
        **kwargs: The other arguments of :class:`~semgrasp_env.envs.lift_env.LiftEnv`.
    """

    def __init__(self, grasps=None, *, hand_config: ManoHandConfig | None = None, **kwargs):
        check_kwargs(locals())  # hand_config; LiftEnv checks the rest
        self._hand_config = hand_config
        super().__init__(grasps, **kwargs)
        self._ezpickle_kwargs["hand_config"] = hand_config

    def _make_hand(self) -> LiftHand:
        return ManoLiftHand(self._hand_config)
