"""``SemGrasp/ShadowLift-v2``: the lift test with the Shadow hand, retargeted from MANO.

``SemGrasp/ShadowLift-v1`` is the same environment with the fingertip insets of version
0.2 (``retarget_kwargs={"tip_inset_m": retarget.TIP_INSET_V1_M}``), kept so that its
results can be reproduced.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from semgrasp_env.envs.hands import LiftHand, ShadowLiftHand
from semgrasp_env.envs.lift_env import LiftEnv
from semgrasp_env.envs.validation import check_kwargs

__all__ = ["ShadowLiftEnv"]


class ShadowLiftEnv(LiftEnv):
    """Lift a reference grasp with the Shadow hand on a floating wrist (24 actuators).

    Each MANO grasp is retargeted to the Shadow hand by keypoint fitting
    (:func:`~semgrasp_env.envs.hands.retarget_grasps`: joint-limit loss, coupling; from the
    keypoints alone, as ``semgrasp-env retarget`` fits, or with the contact stage on the
    object when ``fit_with_object``, as ``semgrasp-env retarget --object`` fits) once per
    grasp and cached; or pass the fits written by ``semgrasp-env retarget GRASPS --out
    FITS`` as ``fits``.

    Args:
        grasps: As for :class:`~semgrasp_env.envs.lift_env.LiftEnv`.
        fits: Path of a fits file (:func:`retarget.load_fits`) whose ids match the grasps';
            grasps without a fit are retargeted on the fly.
        finger_kp: Position gain of the finger actuators (N m/rad); None keeps the Shadow
            model's 1 (see :class:`~semgrasp_env.envs.hands.ShadowLiftHand`).
        fit_with_object: Retarget with the contact stage on the object's hulls (links
            standing for MANO's contacts on the surface, the others off it).
        condim: Contact dimensionality of the hand's collision geoms; None keeps the model's.
        torsional_friction: Torsional friction of the hand's collision geoms (m); None keeps
            the model's.
        retarget_kwargs: Fields of the :class:`retarget.RetargetConfig` of the fits made
            on the fly (the fits in ``fits`` keep their own); None: the defaults, as
            ``semgrasp-env retarget`` fits. Plain values (lists for tuples), so that
            ``policy.json`` can record them.
        **kwargs: The other arguments of :class:`~semgrasp_env.envs.lift_env.LiftEnv`.
    """

    def __init__(
        self,
        grasps=None,
        *,
        fits: str | os.PathLike | None = None,
        finger_kp: float | None = 15.0,
        condim: int | None = 4,
        torsional_friction: float | None = 0.01,
        fit_with_object: bool = False,
        retarget_kwargs: Mapping[str, Any] | None = None,
        **kwargs,
    ) -> None:
        check_kwargs(locals())  # fits and the grip settings; LiftEnv checks the rest
        self._retarget_config = _retarget_config(retarget_kwargs)
        self._retarget_kwargs = None if retarget_kwargs is None else dict(retarget_kwargs)
        self._fits_path = fits
        self._grip = {
            "finger_kp": finger_kp,
            "condim": condim,
            "torsional_friction": torsional_friction,
            "fit_with_object": fit_with_object,
        }
        super().__init__(grasps, **kwargs)
        self._ezpickle_kwargs["fits"] = fits
        self._ezpickle_kwargs["retarget_kwargs"] = self._retarget_kwargs
        self._ezpickle_kwargs.update(self._grip)

    def _make_hand(self) -> LiftHand:
        fits = {}
        if self._fits_path is not None:
            from semgrasp_env import retarget

            fits = {f.id: f for f in retarget.load_fits(self._fits_path)}
        return ShadowLiftHand(fits, retarget_config=self._retarget_config, **self._grip)


def _retarget_config(kwargs: Mapping[str, Any] | None):
    """The RetargetConfig of ``retarget_kwargs`` (lists become tuples), or None."""
    if kwargs is None:
        return None
    from semgrasp_env import retarget
    from semgrasp_env.errors import ConfigError

    plain = {k: tuple(v) if isinstance(v, list) else v for k, v in kwargs.items()}
    try:
        return retarget.RetargetConfig(**plain)
    except TypeError as exc:  # an unknown field
        raise ConfigError(
            f"retarget_kwargs={dict(kwargs)!r}: {exc}; use fields of retarget.RetargetConfig"
        ) from None
