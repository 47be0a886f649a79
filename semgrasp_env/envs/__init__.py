"""Gymnasium lift environments; importing :mod:`semgrasp_env` registers them.

- ``SemGrasp/MANOLift-v1``: :class:`~semgrasp_env.envs.mano_lift.MANOLiftEnv`
- ``SemGrasp/ShadowLift-v1``: :class:`~semgrasp_env.envs.shadow_lift.ShadowLiftEnv`

The environments end themselves when the protocol is over (150 steps of 20 ms by default);
``max_episode_steps`` is a safety net above that.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ENV_IDS", "MAX_EPISODE_STEPS"]

#: TimeLimit of the registered ids; the default protocol ends after 150 steps.
MAX_EPISODE_STEPS = 300

ENV_IDS = {
    "SemGrasp/MANOLift-v1": "semgrasp_env.envs.mano_lift:MANOLiftEnv",
    "SemGrasp/ShadowLift-v1": "semgrasp_env.envs.shadow_lift:ShadowLiftEnv",
}

for _id, _entry in ENV_IDS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=_entry, max_episode_steps=MAX_EPISODE_STEPS)
