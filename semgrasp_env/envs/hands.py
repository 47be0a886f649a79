"""The hands a lift environment can drive, behind one small contract.

A :class:`LiftHand` knows its MjSpec, how to place itself at a reference grasp, its open
finger pose, its keypoint sites and contact links, and how qpos targets become actuator
controls. The hand's first six qpos are always its floating wrist: slides x, y, z along
the world axes, then three hinges.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, MutableMapping
from types import MappingProxyType
from typing import Any, NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from semgrasp_env.envs.placement import transform_mano
from semgrasp_env.errors import SemGraspError
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.mano.constants import JOINT_NAMES, KEYPOINT_SITES, NQ
from semgrasp_env.mano.model import ManoHandConfig, hand_spec
from semgrasp_env.mano.pose import qpos as mano_qpos
from semgrasp_env.objects import ObjectAsset
from semgrasp_env.shadow import constants as shadow_c

__all__ = [
    "HandReference",
    "LiftHand",
    "ManoLiftHand",
    "ShadowLiftHand",
    "lift_hand",
    "retarget_grasps",
]


def retarget_grasps(
    grasps,
    *,
    with_object: bool,
    config=None,
    assets: Mapping[str, ObjectAsset] | None = None,
    progress: bool = False,
    sdf_cache: MutableMapping[str, tuple[ObjectAsset, Any]] | None = None,
):
    """Retarget grasps to the Shadow hand as the Shadow lift environment does.

    The one code path of ``ShadowLiftEnv`` and ``semgrasp-env retarget``:
    :func:`retarget.to_shadow` (the default configuration), from the keypoints alone or,
    ``with_object``, with the contact stage on each grasp's object's convex hulls (the
    shapes the simulator collides with).

    Args:
        grasps: Reference grasps (``keypoints()``, ``id``, ``object``).
        with_object: Run the contact stage on the objects' hulls.
        config: A :class:`retarget.RetargetConfig` (default: the defaults, as the env uses).
        assets: Loaded objects by name (others are loaded with
            :func:`semgrasp_env.objects.load_object`).
        progress: Show a progress bar (tqdm) on stderr.
        sdf_cache: Object name -> (asset, its hulls' :class:`retarget.HullSDF`), kept
            between calls by a caller that retargets one grasp at a time (the Shadow lift
            hand): building the signed distance of a 172-hull YCB mug takes about 30 ms,
            three times its grasp's fit. An entry is used while its asset is the very
            object retargeted against, rebuilt otherwise.

    Returns:
        One :class:`retarget.ShadowFit` per grasp, in order.
    """
    from semgrasp_env import objects, retarget

    geometry = None
    if with_object:
        assets = dict(assets or {})
        geometry = {}
        for g in grasps:
            if g.object not in geometry:
                asset = assets.get(g.object) or objects.load_object(g.object)
                hit = None if sdf_cache is None else sdf_cache.get(g.object)
                if hit is None or hit[0] is not asset:
                    hulls = [np.asarray(h.vertices) for h in asset.hulls]
                    hit = (asset, retarget.as_signed_distance(hulls))
                    if sdf_cache is not None:
                        sdf_cache[g.object] = hit
                geometry[g.object] = hit[1]
    return retarget.to_shadow(list(grasps), config=config, object=geometry, progress=progress)


class HandReference(NamedTuple):
    """A hand placed at a reference grasp in the world.

    Attributes:
        qpos: Hand qpos at the reference (nq,), world frame.
        residual_m: Largest keypoint error of ``qpos`` against the grasp's MANO keypoints
            (joint-range clipping, retargeting), metres.
    """

    qpos: NDArray[np.float64]
    residual_m: float


class LiftHand(abc.ABC):
    """Contract between a hand and :class:`~semgrasp_env.envs.lift_env.LiftEnv`.

    Attributes:
        name: Short name ("mano", "shadow").
        prefix: Name prefix of the hand's elements once attached into a scene.
        keypoint_sites: Site names (without prefix) whose positions are the keypoints.
        link_bodies: Bodies (without prefix) reported in the per-link contact flags.
        wrist_body: Body (without prefix) that carries the wrist frame.
        nq: Number of hand qpos (6 wrist + fingers).
        digits: Digit name (thumb, index, middle, ring, pinky) -> (indices into
            ``link_bodies`` of its links, indices into the hand's qpos of its actuated
            joints): what the scripted close presses (:mod:`semgrasp_env.envs.grasp_close`);
            empty: no press and no pre-shape.
        coupled: Hand qpos index of a driven joint -> (index of the joint that follows it,
            ratio of their motions).
        opposing_digits: Digits that open away from the object before the close.
    """

    name: str
    nq: int
    prefix: str = "hand/"
    keypoint_sites: tuple[str, ...]
    link_bodies: tuple[str, ...]
    wrist_body: str
    digits: Mapping[str, tuple[tuple[int, ...], tuple[int, ...]]] = MappingProxyType({})
    coupled: Mapping[int, tuple[int, float]] = MappingProxyType({})
    opposing_digits: tuple[str, ...] = ("thumb",)

    @abc.abstractmethod
    def spec(self) -> mujoco.MjSpec:
        """Return a new MjSpec of the hand alone."""

    @abc.abstractmethod
    def reference(
        self, grasp: ReferenceGrasp, R: NDArray, t: NDArray, asset: ObjectAsset
    ) -> HandReference:
        """Place the hand at ``grasp`` after the object frame moved by x -> R x + t.

        ``asset`` is the grasped object (hands that fit their pose may avoid it)."""

    @abc.abstractmethod
    def open_qpos(self, reference_qpos: NDArray) -> NDArray[np.float64]:
        """Return the open-fingers qpos (nq,) with the wrist of ``reference_qpos``."""

    @abc.abstractmethod
    def action_scale(self) -> NDArray[np.float64]:
        """Return the residual target of a unit action, per actuator (nu,)."""

    @abc.abstractmethod
    def ctrl(self, qpos_target: NDArray) -> NDArray[np.float64]:
        """Map hand qpos targets (..., nq) to actuator controls (..., nu)."""


class ManoLiftHand(LiftHand):
    """The MANO-like hand of :mod:`semgrasp_env.mano` (51 DoF, one actuator per DoF).

    Args:
        config: Physical parameters of the hand.
        wrist_scale_m: Residual wrist translation of a unit action (m).
        wrist_rot_scale: Residual wrist rotation of a unit action (rad).
        finger_scale: Residual finger-hinge target of a unit action (rad).
    """

    name = "mano"
    nq = NQ
    keypoint_sites = KEYPOINT_SITES
    link_bodies = JOINT_NAMES
    wrist_body = JOINT_NAMES[0]
    # MANO joint j (link j) has qpos 6 + 3 (j - 1) + (0, 1, 2).
    digits = MappingProxyType({
        finger: (joints, tuple(6 + 3 * (j - 1) + a for j in joints for a in range(3)))
        for finger, joints in (
            ("thumb", (13, 14, 15)), ("index", (1, 2, 3)), ("middle", (4, 5, 6)),
            ("ring", (10, 11, 12)), ("pinky", (7, 8, 9)),
        )
    })  # fmt: skip

    def __init__(
        self,
        config: ManoHandConfig | None = None,
        *,
        wrist_scale_m: float = 0.02,
        wrist_rot_scale: float = 0.1,
        finger_scale: float = 0.25,
    ) -> None:
        self.config = config or ManoHandConfig()
        self._scale = np.concatenate(
            [np.full(3, wrist_scale_m), np.full(3, wrist_rot_scale), np.full(45, finger_scale)]
        )

    def spec(self) -> mujoco.MjSpec:
        return hand_spec(self.config)

    def reference(
        self, grasp: ReferenceGrasp, R: NDArray, t: NDArray, asset: ObjectAsset
    ) -> HandReference:
        if grasp.form != "mano":
            raise ValueError(
                f"grasp {grasp.id!r} has only keypoints; the MANO hand needs MANO parameters"
            )
        go, transl = transform_mano(grasp.global_orient, grasp.transl, R, t)
        fit = mano_qpos(go, transl, grasp.hand_pose, return_residual=True)
        return HandReference(fit.qpos, float(fit.residual_m))

    def open_qpos(self, reference_qpos: NDArray) -> NDArray[np.float64]:
        q = np.zeros(NQ)
        q[:6] = reference_qpos[:6]
        return q

    def action_scale(self) -> NDArray[np.float64]:
        return self._scale.copy()

    def ctrl(self, qpos_target: NDArray) -> NDArray[np.float64]:
        return qpos_target


class ShadowLiftHand(LiftHand):
    """The Shadow hand of :mod:`semgrasp_env.shadow`, set from MANO grasps by the retargeter.

    Each grasp is retargeted once (:func:`retarget_grasps`, the code path of
    ``semgrasp-env retarget``) and cached by the environment, unless precomputed ``fits``
    (:func:`retarget.load_fits`) give the grasp's id; with the object, the hand builds each
    object's signed distance once, not once per grasp (a YCB mug's placement 53 -> 21 ms).
    By default the fit uses the grasp's keypoints alone, as ``semgrasp-env retarget`` does
    without ``--object``. With ``fit_with_object=True`` (``--object``) the retargeter's
    contact stage puts the links standing for MANO's contacts on the object's hulls and
    keeps the others off: the
    scripted lift then holds fewer of D-Grasp's 376 DexYCB labels (63.0 % against 69.7 %;
    ``benchmarks/dexycb.py --contact-stage``): the labels' fingers reach into the object,
    and those targets are what squeezes it; on the surface only the close's press
    (:mod:`semgrasp_env.envs.grasp_close`) does.

    The lift scenes stiffen the model's finger position servos (gymnasium-robotics tunes
    them for in-hand reorientation: kp 1 N m/rad) and give its collision geoms the
    MANO-like hand's contact model (condim 4, torsional friction 0.01); the servos keep
    the model's force limits (0.7-2.4 N m). kp 15 as for the MANO-like hand: on the DexYCB
    labels 46.8 % held with kp 5 (object-aware fits), 52.9 % with kp 15 (the same with 30;
    ad hoc, under the same earlier setting).

    Args:
        fits: Precomputed fits by grasp id (optional).
        wrist_scale_m: Residual wrist translation of a unit action (m).
        wrist_rot_scale: Residual wrist rotation of a unit action (rad).
        finger_scale: Residual finger target of a unit action (rad).
        finger_kp: Position gain of the finger actuators (N m/rad); None keeps the
            model's.
        condim: Contact dimensionality of the hand's collision geoms (3: sliding friction
            only; 4 adds torsional friction); None keeps the model's (3 and 4 mixed).
        torsional_friction: Torsional friction of the hand's collision geoms (m); None keeps
            the model's (0.005).
        fit_with_object: Retarget with the contact stage on the object's hulls instead of
            from the keypoints alone.
        retarget_config: The :class:`retarget.RetargetConfig` of the fits made here
            (default: the defaults, as ``semgrasp-env retarget`` fits).
    """

    name = "shadow"
    nq = shadow_c.NQ
    keypoint_sites = shadow_c.KEYPOINT_SITES
    link_bodies = (
        "robot0:palm",
        "robot0:ffproximal", "robot0:ffmiddle", "robot0:ffdistal",
        "robot0:mfproximal", "robot0:mfmiddle", "robot0:mfdistal",
        "robot0:rfproximal", "robot0:rfmiddle", "robot0:rfdistal",
        "robot0:lfmetacarpal", "robot0:lfproximal", "robot0:lfmiddle", "robot0:lfdistal",
        "robot0:thproximal", "robot0:thmiddle", "robot0:thdistal",
    )  # fmt: skip
    wrist_body = shadow_c.WRIST_BODY
    # Links as in link_bodies; qpos: FFJ3-1, MFJ3-1, RFJ3-1, LFJ4-1, THJ4-0 (each finger's
    # J0 follows its J1 through the model's tendon coupling and has no actuator).
    digits = MappingProxyType(
        {
            "thumb": ((14, 15, 16), (23, 24, 25, 26, 27)),
            "index": ((1, 2, 3), (6, 7, 8)),
            "middle": ((4, 5, 6), (10, 11, 12)),
            "ring": ((7, 8, 9), (14, 15, 16)),
            "pinky": ((10, 11, 12, 13), (18, 19, 20, 21)),
        }
    )
    # J0 follows J1 (FFJ1 8 -> FFJ0 9, ...): its coupling tendon 0.00705 J0 - 0.00805 J1
    # is held at 0 (shadow.constants.COUPLING_TENDONS), J0 = 1.142 J1.
    coupled = MappingProxyType({j1: (j1 + 1, 0.00805 / 0.00705) for j1 in (8, 12, 16, 21)})

    def __init__(
        self,
        fits: dict | None = None,
        *,
        wrist_scale_m: float = 0.02,
        wrist_rot_scale: float = 0.1,
        finger_scale: float = 0.25,
        finger_kp: float | None = 15.0,
        condim: int | None = 4,
        torsional_friction: float | None = 0.01,
        fit_with_object: bool = False,
        retarget_config=None,
    ) -> None:
        if not isinstance(fit_with_object, (bool, np.bool_)):
            raise SemGraspError(f"fit_with_object must be True or False, got {fit_with_object!r}")
        self.fit_with_object = bool(fit_with_object)
        self.retarget_config = retarget_config
        if finger_kp is not None and not finger_kp > 0:
            raise SemGraspError(f"finger_kp must be > 0 N m/rad, got {finger_kp!r}")
        if condim not in (None, 1, 3, 4, 6):
            raise SemGraspError(f"condim must be 1, 3, 4 or 6, got {condim!r}")
        if torsional_friction is not None and not torsional_friction >= 0:
            raise SemGraspError(f"torsional_friction must be >= 0, got {torsional_friction!r}")
        self.finger_kp = finger_kp
        self.condim = condim
        self.torsional_friction = torsional_friction
        self.fits = dict(fits or {})
        self._sdfs: dict[str, tuple[ObjectAsset, Any]] = {}  # retarget_grasps(sdf_cache=)
        self._scale = np.concatenate(
            [np.full(3, wrist_scale_m), np.full(3, wrist_rot_scale),
             np.full(shadow_c.NU - 6, finger_scale)]
        )  # fmt: skip
        joints = list(shadow_c.JOINT_NAMES)
        finger = [joints.index(a.replace("A_", "")) for a in shadow_c.FINGER_ACTUATOR_NAMES]
        self._ctrl_index = np.array([0, 1, 2, 3, 4, 5, *finger])
        self._lo, self._hi = None, None

    def spec(self) -> mujoco.MjSpec:
        from semgrasp_env.shadow import hand_spec as shadow_spec

        spec = shadow_spec()
        if self.finger_kp is not None:
            for name in shadow_c.FINGER_ACTUATOR_NAMES:
                act = spec.actuator(name)
                act.gainprm[0] = self.finger_kp
                act.biasprm[1] = -self.finger_kp
        for geom in spec.geoms:
            if geom.contype == 0 and geom.conaffinity == 0:
                continue  # visual
            if self.condim is not None:
                geom.condim = self.condim
            if self.torsional_friction is not None:
                geom.friction[1] = self.torsional_friction
        return spec

    def _limits(self) -> tuple[NDArray, NDArray]:
        if self._lo is None:
            from semgrasp_env.shadow import hand_model as shadow_model

            m = shadow_model()
            self._lo, self._hi = m.jnt_range[:, 0].copy(), m.jnt_range[:, 1].copy()
        return self._lo, self._hi

    def reference(
        self, grasp: ReferenceGrasp, R: NDArray, t: NDArray, asset: ObjectAsset
    ) -> HandReference:
        from semgrasp_env.shadow import qpos_in_world

        fit = self.fits.get(grasp.id)
        if fit is None:
            (fit,) = retarget_grasps(
                [grasp],
                with_object=self.fit_with_object,
                config=self.retarget_config,
                assets={grasp.object: asset},
                sdf_cache=self._sdfs,
            )
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.asarray(R, dtype=float).ravel())
        return HandReference(qpos_in_world(fit.qpos, t, quat), float(np.max(fit.residuals)))

    def open_qpos(self, reference_qpos: NDArray) -> NDArray[np.float64]:
        lo, hi = self._limits()
        q = np.clip(np.zeros(shadow_c.NQ), lo, hi)
        q[:6] = reference_qpos[:6]
        return q

    def action_scale(self) -> NDArray[np.float64]:
        return self._scale.copy()

    def ctrl(self, qpos_target: NDArray) -> NDArray[np.float64]:
        return qpos_target[..., self._ctrl_index]


def lift_hand(name: str) -> LiftHand:
    """A hand by name ("mano" or "shadow"), with its default settings.

    Raises:
        ConfigError: Another name.
    """
    from semgrasp_env.errors import ConfigError

    hands = {"mano": ManoLiftHand, "shadow": ShadowLiftHand}
    if name not in hands:
        raise ConfigError(f"unknown hand {name!r}; use one of {sorted(hands)}")
    return hands[name]()
