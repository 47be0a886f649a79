"""Controllers usable where a policy is: the no-learning baseline of the lift envs.

:class:`ScriptedGrasp` leaves the environment's scripted trajectory as it is: approach with
the thumb opened away from the object, close onto the reference, press the digits that
touch it a little further in (:mod:`semgrasp_env.envs.grasp_close`), lift. Its optional
``squeeze`` adds more: from the close phase on, the finger targets go past the reference,
away from the flat open hand, by ``squeeze`` times the distance between the two (the
``-v0`` environments had no press and used ``squeeze=0.3``; on top of the press it costs
lifts: on the DexYCB labels, ad hoc under an earlier ``-v1`` setting, 62.5 % with 0.2
against 67.0 % without). It reads only the observation, so it works on a single env or a
vector of them.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from semgrasp_env.envs.observation import observation_layout
from semgrasp_env.errors import SemGraspError

__all__ = ["ACTIONS", "DigitAction", "ScriptedGrasp", "ScriptedResidual"]

#: The action spaces :class:`ScriptedResidual` offers: the env's own (a residual per
#: actuator) or :class:`DigitAction`'s (the wrist's six and one squeeze per digit).
ACTIONS = ("joints", "digits")


class ScriptedGrasp:
    """Scripted baseline: follow the environment's approach, close, press and lift.

    Args:
        env: A lift environment (or a wrapper / vector env around one); only its hand
            (observation layout, open pose, action scale) is read, at construction.
        squeeze: How far past the reference the fingers aim, as a share of the distance
            from the open pose to the reference.
        hand: Instead of ``env``: the env's :class:`~semgrasp_env.envs.hands.LiftHand`
            (see :meth:`for_hand`).

    Example:
        >>> controller = ScriptedGrasp(env)
        >>> action = controller(obs)                      # or, SB3-style:
        >>> action, _ = controller.predict(obs, deterministic=True)
    """

    def __init__(self, env: gym.Env | None = None, *, squeeze: float = 0.0, hand=None) -> None:
        if not 0 <= squeeze <= 2:
            raise SemGraspError(f"squeeze must be in [0, 2], got {squeeze!r}")
        if (env is None) == (hand is None):
            raise SemGraspError("ScriptedGrasp needs a lift env or a hand (not both)")
        if env is not None:
            hand = _lift_env(env).hand
        self.squeeze = squeeze
        self._view = _FingerView.of(hand)
        self._to_ctrl = hand.ctrl
        self._scale = hand.action_scale()
        self._nu = len(self._scale)

    @classmethod
    def for_hand(cls, name: str, *, squeeze: float = 0.0) -> ScriptedGrasp:
        """The controller for a hand by name ("mano" or "shadow"), without an env."""
        from semgrasp_env.envs.hands import lift_hand

        return cls(hand=lift_hand(name), squeeze=squeeze)

    def __call__(self, obs: NDArray) -> NDArray[np.float32]:
        """Return the action (nu,) for an observation, or (n, nu) for a batch."""
        obs = np.asarray(obs, dtype=float)
        batch = obs.reshape(-1, obs.shape[-1])
        actions = np.zeros((len(batch), self._nu), dtype=np.float32)
        for i, o in enumerate(batch):
            if self._view.approaching(o):  # follow the script
                continue
            ref = self._view.reference(o)
            target = ref + self.squeeze * (ref - self._view.open)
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


class DigitAction:
    """A low-dimensional residual: the wrist's six and one squeeze per digit.

    An action ``a`` of shape (6 + number of digits,) stands for the full residual (nu,)
    whose wrist part is ``a[:6]`` (the env's wrist residuals: 2 cm / 0.1 rad a unit for
    both hands) and whose finger part moves each digit's joint targets past the reference,
    away from the open hand, by ``squeeze_range * a[6 + k]`` times the distance between
    the two (:class:`ScriptedGrasp`'s squeeze, one per digit; negative values open the
    digit). As in :class:`ScriptedGrasp`, the fingers take no squeeze while the env
    approaches. The digits are the hand's ``digits`` (thumb, index, middle, ring, pinky):
    11 numbers instead of MANO's 51 and the Shadow hand's 24.

    Args:
        hand: The env's :class:`~semgrasp_env.envs.hands.LiftHand`.
        squeeze_range: The squeeze of a unit digit action.

    Raises:
        SemGraspError: ``squeeze_range`` is not positive, or the hand has no digits.
    """

    def __init__(self, hand, squeeze_range: float = 1.0) -> None:
        if not squeeze_range > 0:
            raise SemGraspError(f"squeeze_range must be positive, got {squeeze_range!r}")
        if not hand.digits:
            raise SemGraspError(f"the {hand.name} hand has no digits for a digit action")
        self._view = _FingerView.of(hand)
        self._masks = np.zeros((len(hand.digits), hand.nq))
        for k, (_, joints) in enumerate(hand.digits.values()):
            self._masks[k, list(joints)] = 1.0
        self._to_ctrl = hand.ctrl
        self._scale = hand.action_scale()
        self._zero = hand.ctrl(np.zeros(hand.nq))
        self.squeeze_range = float(squeeze_range)
        self.shape = (6 + len(hand.digits),)
        self.nu = len(self._scale)

    def __call__(self, obs: NDArray, action: NDArray) -> NDArray[np.float64]:
        """The full residual (nu,) of ``action`` at ``obs``, or (n, nu) for batches of both.

        Not clipped: the caller adds it to the scripted action and clips the sum.
        """
        obs, action = np.asarray(obs, dtype=float), np.asarray(action, dtype=float)
        o = obs.reshape(-1, obs.shape[-1])
        a = action.reshape(-1, self.shape[0])
        full = np.zeros((len(o), self.nu))
        full[:, :6] = a[:, :6]
        for i in range(len(o)):
            if self._view.approaching(o[i]):  # wrist only
                continue
            away = np.concatenate([np.zeros(6), self._view.reference(o[i]) - self._view.open])
            dq = (self.squeeze_range * a[i, 6:]) @ (self._masks * away)
            full[i, 6:] = ((self._to_ctrl(dq) - self._zero) / self._scale)[6:]
        return full.reshape(*obs.shape[:-1], self.nu)


class ScriptedResidual(gym.Wrapper):
    """Actions become residuals on :class:`ScriptedGrasp`: the env receives
    ``clip(scripted(obs) + residual, -1, 1)``.

    A policy trained in this wrapper starts from the scripted baseline (zero action = the
    baseline) and learns corrections on top of it; :func:`policies.load` adds the scripted
    action back when the policy was trained so.

    Args:
        env: A lift environment.
        squeeze: The :class:`ScriptedGrasp` squeeze.
        action: "joints": the residual is the action (the env's action space); "digits":
            the action is a :class:`DigitAction` (the wrist's six and a squeeze per digit).
        squeeze_range: The squeeze of a unit digit action (``action="digits"`` only).

    Raises:
        SemGraspError: An unknown ``action``, or a hand without digits.
    """

    def __init__(
        self,
        env: gym.Env,
        squeeze: float = 0.0,
        action: str = "joints",
        squeeze_range: float = 1.0,
    ) -> None:
        super().__init__(env)
        if action not in ACTIONS:
            raise SemGraspError(f"action must be one of {ACTIONS}, got {action!r}")
        self.controller = ScriptedGrasp(env, squeeze=squeeze)
        self.digit_action = None
        if action == "digits":
            self.digit_action = DigitAction(_lift_env(env).hand, squeeze_range)
            self.action_space = gym.spaces.Box(-1.0, 1.0, self.digit_action.shape, np.float32)
        self._obs = None

    def residual(self, obs: NDArray, action: NDArray) -> NDArray:
        """The env-space residual of ``action`` (the action itself for ``"joints"``)."""
        if self.digit_action is None:
            return np.asarray(action)
        return self.digit_action(obs, action)

    def reset(self, **kwargs):
        self._obs, info = self.env.reset(**kwargs)
        return self._obs, info

    def step(self, action):
        full = np.clip(self.controller(self._obs) + self.residual(self._obs, action), -1.0, 1.0)
        self._obs, reward, terminated, truncated, info = self.env.step(full)
        return self._obs, reward, terminated, truncated, info


class _FingerView(NamedTuple):
    """Where a hand's observation holds its finger angles, their error to the reference
    and the phase; and the hand's open finger pose."""

    q: slice
    err: slice
    phase: slice
    open: NDArray[np.float64]

    @classmethod
    def of(cls, hand) -> _FingerView:
        L = observation_layout(hand.nq - 6, len(hand.keypoint_sites), len(hand.link_bodies))
        open_fingers = hand.open_qpos(np.zeros(hand.nq))[6:]
        return cls(L["finger_qpos"], L["finger_error"], L["phase"], open_fingers)

    def approaching(self, o: NDArray) -> bool:
        """Whether the env is in its approach phase at observation ``o``."""
        return bool(np.argmax(o[self.phase]) == 0)

    def reference(self, o: NDArray) -> NDArray[np.float64]:
        """The reference finger angles at observation ``o``."""
        return o[self.q] + o[self.err]


def _lift_env(env):
    for candidate in (env, getattr(env, "unwrapped", None)):
        if candidate is not None and hasattr(candidate, "layout") and hasattr(candidate, "hand"):
            return candidate
    if hasattr(env, "envs") and env.envs:  # SB3 DummyVecEnv
        return _lift_env(env.envs[0])
    if hasattr(env, "get_attr"):
        raise SemGraspError("ScriptedGrasp needs a lift env it can inspect; pass env.envs[0]")
    raise SemGraspError(f"ScriptedGrasp needs a semgrasp-env lift environment, got {env!r}")
