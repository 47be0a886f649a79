"""How the scripted close takes a reference grasp: the thumb's pre-shape and the press.

Real grasps are not exact: the MANO fits of DexYCB put a digit a median 2-4 mm inside the
object and one in ten more than 1 cm inside or several mm off it. A position-controlled hand
driven exactly onto such a reference presses where the fit happens to be deep and misses
where it floats, and a copy of the flat hand's thumb lies across the object in one grasp
in ten. Two rules make the close robust to that without repairing grasps that are wrong:

- **Pre-shape** (:func:`preshape_qpos`): the hand opens as before (fingers flat), except
  the opposing digit (the thumb), which opens *away from the object*: the reference thumb
  moved ``preshape_m`` back from the object along its contact normal. The flat MANO thumb
  lies beside the index finger, in the palm's plane, and at the wrist reference it is
  inside the object for 10 % of the DexYCB labels; closing from there drives it through
  the object (5 % of those labels held against 55 % of the others).
- **Press** (:func:`press_offsets`): every digit whose last link (the fingertip's) is
  within ``press_reach_m`` of the object at the reference aims its closest point
  ``press_m`` further along the contact normal, into the object (damped least squares on
  the digit's joints). Stopped on the surface, the digit then pushes with its servo, capped
  by the joint's torque limit, whatever the depth of the reference: what a hand does when
  it closes until contact and squeezes. Other digits keep their reference: a grasp whose
  fingertips are off the object is not closed for it, even where a finger's base still
  touches (pressing those curled half-opened fingers around large objects: with the
  digit's closest link as the rule 13.3 % of such broken copies of the DexYCB labels held,
  with the fingertip's 9.8 %, for 69.7 % of the labels against 69.4 %).

Both are computed once per grasp, at the reference, from the hand's collision geoms and the
object's hulls (``mujoco.mj_geomDistance``) and Jacobians (``mujoco.mj_jac``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from semgrasp_env.errors import ConfigError

__all__ = [
    "CloseConfig",
    "DigitContact",
    "HandChains",
    "digit_contacts",
    "preshape_qpos",
    "press_offsets",
]

#: Distances are searched up to this far from the object (m).
_SEARCH_M = 0.08


@dataclasses.dataclass(frozen=True)
class CloseConfig:
    """Settings of the scripted close (metres).

    Attributes:
        press_m: How far past the object's surface a pressing digit aims, along the
            contact normal at the reference. 12 mm: the best of 8, 12 and 18 mm on the
            DexYCB labels (``benchmarks/dexycb.py``).
        press_reach_m: Digits whose last link is within this distance of the object at
            the reference press (penetrating ones included). 5 mm: wider reaches repair
            copies whose fingers were opened half way for one or two points of the
            originals (``benchmarks/dexycb.py --levers``).
        preshape_m: How far from the object the thumb opens before the close.
        damping: Damping of the least-squares step from a point motion to joint angles
            (m²).
    """

    press_m: float = 0.012
    press_reach_m: float = 0.005
    preshape_m: float = 0.03
    damping: float = 1e-4

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            number = isinstance(value, (int, float, np.integer, np.floating))
            if isinstance(value, (bool, np.bool_)) or not (number and np.isfinite(value)):
                raise ConfigError(f"CloseConfig.{field.name} must be a number, got {value!r}")
            if value < 0 or (field.name == "damping" and value <= 0):
                sign = "> 0" if field.name == "damping" else ">= 0"
                raise ConfigError(f"CloseConfig.{field.name} must be {sign}, got {value!r}")
        if self.press_reach_m > _SEARCH_M or self.preshape_m > _SEARCH_M:
            raise ConfigError(f"press_reach_m and preshape_m must be <= {_SEARCH_M} m")


class HandChains(NamedTuple):
    """Where a hand's digits are, in a compiled scene (from its ``LiftHand``).

    Attributes:
        digits: Digit name -> (indices of its links, indices into the hand's qpos of its
            actuated joints).
        link_of_geom: Per geom of the scene, the index of its hand link, or -1.
        hand_qpos: qpos addresses of the hand's joints, in the hand's order.
        hand_qvel: dof addresses of the same joints.
        coupled: Hand qpos index of a driven joint -> (index of the joint that follows it,
            ratio): the follower moves ``ratio`` times as much (the Shadow's distal J0
            follows J1 through a tendon, 1.142x).
    """

    digits: Mapping[str, tuple[tuple[int, ...], tuple[int, ...]]]
    link_of_geom: NDArray
    hand_qpos: NDArray
    hand_qvel: NDArray
    coupled: Mapping[int, tuple[int, float]]


class DigitContact(NamedTuple):
    """The point of a digit closest to the object.

    Attributes:
        distance: Signed distance to the object (m; negative: inside it).
        point: The digit's point (3,), world frame: its deepest point when inside.
        normal: Unit direction (3,) from the digit into the object.
        body: The MuJoCo body that carries the point.
    """

    distance: float
    point: NDArray[np.float64]
    normal: NDArray[np.float64]
    body: int


def digit_contacts(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    chains: HandChains,
    object_geoms: NDArray,
    names: tuple[str, ...] | None = None,
) -> dict[str, DigitContact]:
    """The closest point of each digit to the object, at ``data``'s kinematics.

    Args:
        model: The scene.
        data: Its state (kinematics computed).
        chains: The hand's digits in the scene.
        object_geoms: The object's collision geoms.
        names: The digits to look at (default: all).

    Returns:
        Digit name -> :class:`DigitContact`, for digits within 8 cm of the object.
    """
    fromto = np.zeros(6)
    out = {}
    for name, (links, _cols) in chains.digits.items():
        if names is not None and name not in names:
            continue
        best = None
        for g in np.flatnonzero(np.isin(chains.link_of_geom, links)):
            for o in object_geoms:
                dist = mujoco.mj_geomDistance(model, data, int(g), int(o), _SEARCH_M, fromto)
                if dist < _SEARCH_M and (best is None or dist < best[0]):
                    best = (float(dist), int(g), fromto.copy())
        if best is None:
            continue
        dist, geom, ft = best
        v = ft[3:] - ft[:3]
        length = np.linalg.norm(v)
        if length < 1e-9:  # touching exactly: no direction to read
            continue
        # mj_geomDistance: from geom 1 (the digit) to geom 2 (the object) when apart; when
        # overlapping, "to - from" points out of the object along the separating direction.
        normal = v / length * (1.0 if dist > 0 else -1.0)
        out[name] = DigitContact(dist, ft[:3].copy(), normal, int(model.geom_bodyid[geom]))
    return out


def _step(model, data, chains: HandChains, cols, contact: DigitContact, motion, damping):
    """Hand qpos change (len(hand_qpos),) of the joints ``cols`` (and the joints coupled
    to them) that moves the contact point by ``motion`` (3,): damped least squares."""
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jac(model, data, jacp, None, contact.point, contact.body)
    J = jacp[:, chains.hand_qvel[cols]]
    for k, col in enumerate(cols):  # a driven joint moves its follower too
        if int(col) in chains.coupled:
            follower, ratio = chains.coupled[int(col)]
            J[:, k] += ratio * jacp[:, chains.hand_qvel[follower]]
    change = np.zeros(len(chains.hand_qpos))
    change[cols] = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(3), motion)
    for col in cols:
        if int(col) in chains.coupled:
            follower, ratio = chains.coupled[int(col)]
            change[follower] = ratio * change[col]
    return change


def press_offsets(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    chains: HandChains,
    object_geoms: NDArray,
    config: CloseConfig,
) -> NDArray[np.float64]:
    """Hand qpos offsets (len(hand_qpos),) of the press, at ``data`` posed at the reference
    (kinematics and centres of mass computed: ``mj_kinematics`` + ``mj_comPos``).

    Each digit whose last link is within ``press_reach_m`` of the object gets the joint
    change that moves its closest point ``press_m`` further into the object (see the module
    docstring); the other entries are 0. Offsets are not clipped: the caller keeps targets
    inside the ranges.
    """
    out = np.zeros(len(chains.hand_qpos))
    for name, contact in digit_contacts(model, data, chains, object_geoms).items():
        if contact.distance >= config.press_reach_m:
            continue  # the whole digit is off the object
        links, cols = chains.digits[name]
        tip = chains._replace(digits={name: (links[-1:], cols)})
        tip_contact = digit_contacts(model, data, tip, object_geoms).get(name)
        if tip_contact is None or tip_contact.distance >= config.press_reach_m:
            continue  # only the finger's base touches
        cols = np.asarray(cols)
        out += _step(model, data, chains, cols, contact, config.press_m * contact.normal,
                     config.damping)  # fmt: skip
    return out


def preshape_qpos(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    chains: HandChains,
    object_geoms: NDArray,
    reference_qpos: NDArray,
    open_qpos: NDArray,
    opposing: tuple[str, ...],
    joint_range: NDArray,
    config: CloseConfig,
    iterations: int = 3,
) -> NDArray[np.float64]:
    """The open hand of the approach: ``open_qpos`` with each ``opposing`` digit set to its
    reference pose moved ``preshape_m`` back from the object (three least-squares steps).

    A digit further than ``preshape_m`` from the object at the reference keeps its open
    pose. ``data`` is left posed at the result.

    Args:
        model: The scene.
        data: A state with the object placed (the hand is posed here).
        chains: The hand's digits in the scene.
        object_geoms: The object's collision geoms.
        reference_qpos: The hand at the reference (world).
        open_qpos: The open hand (fingers flat) with the reference wrist.
        opposing: Digits that open away from the object (("thumb",)).
        joint_range: (len(hand_qpos), 2) joint ranges.
        config: The close settings.
        iterations: Least-squares steps.
    """
    q = np.array(reference_qpos, dtype=float)
    wanted = tuple(name for name in opposing if name in chains.digits)
    moved: set[str] = set()
    for it in range(iterations):
        data.qpos[chains.hand_qpos] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for name, contact in digit_contacts(model, data, chains, object_geoms, wanted).items():
            if it == 0 and contact.distance >= config.preshape_m:
                continue
            if it > 0 and name not in moved:
                continue
            moved.add(name)
            cols = np.asarray(chains.digits[name][1])
            back = (contact.distance - config.preshape_m) * contact.normal
            q += _step(model, data, chains, cols, contact, back, config.damping)
            q[6:] = np.clip(q[6:], joint_range[6:, 0], joint_range[6:, 1])
    out = np.array(open_qpos, dtype=float)
    for name in moved:
        cols = list(chains.digits[name][1])
        cols += [chains.coupled[c][0] for c in cols if c in chains.coupled]
        out[cols] = q[cols]
    data.qpos[chains.hand_qpos] = out
    mujoco.mj_kinematics(model, data)
    return out
