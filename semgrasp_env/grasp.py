"""Reference grasps: a static hand pose in an object's canonical frame.

A :class:`ReferenceGrasp` is in one of two forms:

- ``"mano"``: MANO parameters ``global_orient`` (3), ``transl`` (3), ``hand_pose`` (45),
  ``betas`` (10; the simulated hand is mean-shape, so non-zero betas are kept but ignored);
- ``"joints"``: 21 keypoints ``joints`` (21, 3) only (fitting them to MANO parameters is
  not done here).

The paper's form ``T`` (4x4 wrist pose in the object frame) + ``theta`` (15, 3) converts
exactly to and from the MANO form: ``T = [Rodrigues(global_orient) | J_0 + transl]`` (the
wrist joint ends at J_0 + transl), ``theta = hand_pose.reshape(15, 3)``.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from semgrasp_env.mano.constants import REST_JOINTS
from semgrasp_env.mano.kinematics import keypoints as mano_keypoints

__all__ = ["ReferenceGrasp", "T_theta_to_mano", "mano_to_T_theta"]

_ARRAY_FIELDS = ("global_orient", "transl", "hand_pose", "betas", "joints")


def mano_to_T_theta(
    global_orient: ArrayLike, transl: ArrayLike, hand_pose: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """MANO parameters -> (T (4, 4) wrist pose in the object frame, theta (15, 3))."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(np.array(global_orient, dtype=float)).as_matrix()
    T[:3, 3] = REST_JOINTS[0] + np.asarray(transl, dtype=float)
    return T, np.asarray(hand_pose, dtype=float).reshape(15, 3).copy()


def T_theta_to_mano(
    T: ArrayLike, theta: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(T (4, 4), theta (15, 3)) -> MANO (global_orient (3), transl (3), hand_pose (45)).

    ``T[:3, :3]`` must be a rotation matrix (it is orthonormalised by scipy).
    """
    T = np.array(T, dtype=float)
    global_orient = Rotation.from_matrix(T[:3, :3]).as_rotvec()
    return global_orient, T[:3, 3] - REST_JOINTS[0], np.asarray(theta, dtype=float).reshape(45)


def _frozen(value: ArrayLike | None, shape: tuple[int, ...]) -> NDArray[np.float64] | None:
    if value is None:
        return None
    arr = np.array(value, dtype=float).reshape(shape)
    arr.flags.writeable = False
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class ReferenceGrasp:
    """A static grasp of an object, in the object's canonical frame (metres, radians).

    Build it from validated data with :func:`semgrasp_env.load_grasps`, or directly (the
    constructor checks shapes only; file loaders check everything). Arrays are read-only.

    Attributes:
        id: Stable identifier (file loaders default it to the entry index).
        object: Bundled/registered object name, or an absolute mesh path.
        global_orient: Axis-angle of the wrist (3,), or None in the joints form.
        transl: MANO translation (3,); the wrist joint sits at J_0 + transl.
        hand_pose: Axis-angle of MANO joints 1..15, flattened (45,).
        betas: MANO shape (10,); zeros unless the source had them (ignored: mean shape).
        text: The language instruction, if any.
        joints: 21 keypoints (21, 3) for the joints form, else None.
    """

    id: str
    object: str
    global_orient: NDArray[np.float64] | None = None
    transl: NDArray[np.float64] | None = None
    hand_pose: NDArray[np.float64] | None = None
    betas: NDArray[np.float64] | None = None
    text: str | None = None
    joints: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        mano = [self.global_orient, self.transl, self.hand_pose]
        has_mano = [v is not None for v in mano]
        if any(has_mano) and not all(has_mano):
            raise ValueError("ReferenceGrasp needs all of global_orient, transl and hand_pose")
        if all(has_mano) == (self.joints is not None):
            raise ValueError("ReferenceGrasp needs exactly one form: MANO parameters or joints")
        shapes = {
            "global_orient": (3,),
            "transl": (3,),
            "hand_pose": (45,),
            "betas": (10,),
            "joints": (21, 3),
        }
        set_ = object.__setattr__
        set_(self, "id", str(self.id))
        for name in _ARRAY_FIELDS:
            set_(self, name, _frozen(getattr(self, name), shapes[name]))
        if self.betas is None and self.joints is None:
            set_(self, "betas", _frozen(np.zeros(10), (10,)))

    @property
    def form(self) -> Literal["mano", "joints"]:
        """``"mano"`` (MANO parameters) or ``"joints"`` (21 keypoints only)."""
        return "joints" if self.joints is not None else "mano"

    def keypoints(self) -> NDArray[np.float64]:
        """Return the 21 keypoints (21, 3) in the object frame, metres."""
        if self.joints is not None:
            return np.array(self.joints)
        return mano_keypoints(self.global_orient, self.transl, self.hand_pose)

    def T_theta(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the paper form: T (4, 4) wrist pose in the object frame, theta (15, 3)."""
        if self.form != "mano":
            raise ValueError(f"grasp {self.id!r} has only keypoints; T/theta needs MANO params")
        return mano_to_T_theta(self.global_orient, self.transl, self.hand_pose)

    @classmethod
    def from_T_theta(
        cls, id: str, object: str, T: ArrayLike, theta: ArrayLike, **kwargs
    ) -> ReferenceGrasp:
        """Build a MANO-form grasp from the paper's T (4, 4) and theta (15, 3)."""
        go, transl, hand_pose = T_theta_to_mano(T, theta)
        return cls(
            id=id, object=object, global_orient=go, transl=transl, hand_pose=hand_pose, **kwargs
        )

    def replace(self, **changes) -> ReferenceGrasp:
        """Return a copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ReferenceGrasp):
            return NotImplemented
        if (self.id, self.object, self.text) != (other.id, other.object, other.text):
            return False
        for name in _ARRAY_FIELDS:
            a, b = getattr(self, name), getattr(other, name)
            if (a is None) != (b is None) or (a is not None and not np.array_equal(a, b)):
                return False
        return True

    __hash__ = None  # type: ignore[assignment]
