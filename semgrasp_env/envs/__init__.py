"""Gymnasium lift environments; importing :mod:`semgrasp_env` registers them.

- ``SemGrasp/MANOLift-v1``: :class:`~semgrasp_env.envs.mano_lift.MANOLiftEnv`
- ``SemGrasp/ShadowLift-v2``: :class:`~semgrasp_env.envs.shadow_lift.ShadowLiftEnv`
- ``SemGrasp/ShadowLift-v1``: the same with version 0.2's retargeting (fingertip insets
  :data:`retarget.TIP_INSET_V1_M`, which left the Shadow thumb 9 mm short of the MANO
  thumb), to reproduce its results; a ``retarget_kwargs`` given to ``gym.make`` replaces
  these.

The environments end themselves when the protocol is over (150 steps of 20 ms by default);
``max_episode_steps`` is a safety net above that.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ENV_IDS", "ENV_KWARGS", "HAND_ENV_IDS", "MAX_EPISODE_STEPS"]

#: TimeLimit of the registered ids; the default protocol ends after 150 steps.
MAX_EPISODE_STEPS = 300

ENV_IDS = {
    "SemGrasp/MANOLift-v1": "semgrasp_env.envs.mano_lift:MANOLiftEnv",
    "SemGrasp/ShadowLift-v1": "semgrasp_env.envs.shadow_lift:ShadowLiftEnv",
    "SemGrasp/ShadowLift-v2": "semgrasp_env.envs.shadow_lift:ShadowLiftEnv",
}

#: The newest lift environment of each hand (what scoring and training make).
HAND_ENV_IDS = {"mano": "SemGrasp/MANOLift-v1", "shadow": "SemGrasp/ShadowLift-v2"}

#: Constructor arguments an id registers beyond its class's defaults. (The -v1 insets are
#: ``retarget.TIP_INSET_V1_M``, written out so that registering the ids does not import
#: the retargeter and mink; a test checks they agree.)
ENV_KWARGS = {
    "SemGrasp/ShadowLift-v1": {
        "retarget_kwargs": {"tip_inset_m": [0.0242, 0.0116, 0.0187, 0.0185, 0.0118]}
    },
}

for _id, _entry in ENV_IDS.items():
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point=_entry,
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs=ENV_KWARGS.get(_id, {}),
        )
