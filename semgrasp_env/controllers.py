"""Controllers usable where a policy is: the no-learning baseline of the lift envs.

:class:`ScriptedGrasp` leaves the environment's scripted trajectory (approach, close onto
the reference, lift) as it is and adds a squeeze: from the close phase on, the finger
targets go past the reference, away from the open hand, by ``squeeze`` times the distance
between the two, so the fingers press into the object instead of just touching it. It
reads only the observation, so it works on a single env or a vector of them.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from semgrasp_env.errors import SemGraspError

__all__ = ["ScriptedGrasp"]


class ScriptedGrasp:
    """Scripted baseline: approach, squeeze past the reference, lift.

    Args:
        env: A lift environment (or a wrapper / vector env around one); only its layout,
            open pose and action scale are read, at construction.
        squeeze: How far past the reference the fingers aim, as a share of the distance
            from the open pose to the reference.

    Example:
        >>> controller = ScriptedGrasp(env)
        >>> action = controller(obs)                      # or, SB3-style:
        >>> action, _ = controller.predict(obs, deterministic=True)
    """

    def __init__(self, env: gym.Env, *, squeeze: float = 0.3) -> None:
        base = _lift_env(env)
        if not 0 <= squeeze <= 2:
            raise SemGraspError(f"squeeze must be in [0, 2], got {squeeze!r}")
        self.squeeze = squeeze
        L = base.layout
        self._q = L["finger_qpos"]
        self._err = L["finger_error"]
        self._phase = L["phase"]
        self._n_wrist = base.action_space.shape[0] - base.n_finger
        self._open = base.hand.open_qpos(np.zeros(base.n_finger + 6))[6:]
        self._to_ctrl = base.hand.ctrl
        self._scale = base.hand.action_scale()
        self._nu = base.action_space.shape[0]

    def __call__(self, obs: NDArray) -> NDArray[np.float32]:
        """Return the action (nu,) for an observation, or (n, nu) for a batch."""
        obs = np.asarray(obs, dtype=float)
        batch = obs.reshape(-1, obs.shape[-1])
        actions = np.zeros((len(batch), self._nu), dtype=np.float32)
        for i, o in enumerate(batch):
            if np.argmax(o[self._phase]) == 0:  # approach: follow the script
                continue
            ref = o[self._q] + o[self._err]
            target = ref + self.squeeze * (ref - self._open)
            q = np.concatenate([np.zeros(6), target])
            q_ref = np.concatenate([np.zeros(6), ref])
            residual = self._to_ctrl(q) - self._to_ctrl(q_ref)
            actions[i] = np.clip(residual / self._scale, -1.0, 1.0)
        return actions.reshape(*obs.shape[:-1], self._nu)

    def predict(
        self,
        observation: NDArray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        """SB3-style: ``(action, state)``; the controller is stateless and deterministic."""
        return self(observation), state


def _lift_env(env):
    for candidate in (env, getattr(env, "unwrapped", None)):
        if candidate is not None and hasattr(candidate, "layout") and hasattr(candidate, "hand"):
            return candidate
    if hasattr(env, "envs") and env.envs:  # SB3 DummyVecEnv
        return _lift_env(env.envs[0])
    if hasattr(env, "get_attr"):
        raise SemGraspError("ScriptedGrasp needs a lift env it can inspect; pass env.envs[0]")
    raise SemGraspError(f"ScriptedGrasp needs a semgrasp-env lift environment, got {env!r}")
