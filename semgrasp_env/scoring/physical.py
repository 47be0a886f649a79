"""Physical metrics of a grasp at its reference, beside the lift verdict.

The three metrics the SemGrasp paper reports (after GraspTTA / ObMan), computed on the
simulated geometry, the hand's collision geoms against the object's collision hulls, with
the grasp pair placed as the lift test places it (palm facing the table, gravity -z):

- penetration depth (cm): the deepest overlap of any hand geom into any object hull
  (``mujoco.mj_geomDistance``; 0 when nothing overlaps);
- solid intersection volume (cm^3): volume of the object inside the hand, counted on a
  voxel grid (``voxel_m`` pitch) as the voxel centres inside both an object hull and a hand
  geom;
- simulation displacement (cm): how far the object's centre of mass moves in
  ``displacement_s`` seconds under gravity, with no table, while the hand holds the grasp
  *as the scripted close forms it*: the simulation at the end of the lift test's close (the
  object still held, the digits pressing;
  :class:`~semgrasp_env.envs.lift_env.ReleaseState`), then the object released and the
  hand's servos kept at their targets (None when that simulation goes unstable). The default
  duration is GraspTTA's (35 PyBullet steps of 1/240 s, ~0.146 s), whose simulation
  displacement the SemGrasp paper reports: a free fall covers 10.4 cm in that time. GraspTTA
  holds its hand mesh static at the grasp as given; held kinematically at the reference, the
  capsule hand of this package holds nothing of the DexYCB labels (median 6.6 cm: a
  reference is a median 8 mm inside the object, and being pushed out of that overlap the
  object falls), so the metric asks of the grasp what the lift asks: that the hand, having
  closed, holds the object against gravity.

:class:`PhysicalProbe` computes them for the grasps of a lift environment, reusing its
compiled scenes on a separate ``MjData`` so the environment's own state is untouched.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from semgrasp_env.errors import ConfigError
from semgrasp_env.scoring.inside import GeomSolids

__all__ = [
    "MetricsConfig",
    "PhysicalMetrics",
    "PhysicalProbe",
    "intersection_volume",
    "overlapping_pairs",
    "penetration_depth",
]


class PhysicalMetrics(NamedTuple):
    """Physical metrics of one grasp with one hand.

    Attributes:
        penetration_cm: Deepest hand-into-object overlap (cm, >= 0).
        intersection_cm3: Object volume inside the hand (cm^3, >= 0).
        displacement_cm: Object displacement under gravity with the hand held (cm), or None
            when that simulation went unstable.
    """

    penetration_cm: float
    intersection_cm3: float
    displacement_cm: float | None


@dataclasses.dataclass(frozen=True)
class MetricsConfig:
    """Settings of the physical metrics.

    Attributes:
        voxel_m: Voxel pitch of the intersection volume (m). 2 mm resolves the overlap of
            a finger capsule (7-9 mm radius) a few mm deep, finer than ObMan's 5 mm.
        displacement_s: Simulated time of the displacement test (s). The default,
            35 / 240 s, is GraspTTA's (``metric/simulate.py``: 35 steps of 1/240 s), so
            the figures compare with the papers that report it; rounded to whole physics
            steps (73 at the lift environments' 2 ms).
    """

    voxel_m: float = 0.002
    displacement_s: float = 35 / 240

    def __post_init__(self) -> None:
        if not 0.0005 <= self.voxel_m <= 0.01:
            raise ConfigError(f"voxel_m must be in [0.0005, 0.01] m, got {self.voxel_m!r}")
        if not 0 < self.displacement_s <= 10:
            raise ConfigError(f"displacement_s must be in (0, 10] s, got {self.displacement_s!r}")


def overlapping_pairs(
    model: mujoco.MjModel, data: mujoco.MjData, geoms_a: NDArray, geoms_b: NDArray
) -> list[tuple[int, int, float]]:
    """Pairs ``(a, b, depth)`` of a geom of ``geoms_a`` overlapping one of ``geoms_b`` by
    ``depth`` > 0 (m), from ``mj_geomDistance`` (signed: negative is penetration).

    Pairs whose bounding spheres are apart are not asked.
    """
    a_ids = np.asarray(geoms_a, dtype=int)
    b_ids = np.asarray(geoms_b, dtype=int)
    pos, rb = data.geom_xpos, model.geom_rbound
    gap = np.linalg.norm(pos[a_ids][:, None] - pos[b_ids][None], axis=-1)
    near = gap <= rb[a_ids][:, None] + rb[b_ids][None]
    pairs = []
    fromto = np.zeros(6)
    for i, j in zip(*np.nonzero(near), strict=True):
        a, b = int(a_ids[i]), int(b_ids[j])
        dist = mujoco.mj_geomDistance(model, data, a, b, 0.01, fromto)
        if dist < 0:
            pairs.append((a, b, -float(dist)))
    return pairs


def penetration_depth(
    model: mujoco.MjModel, data: mujoco.MjData, geoms_a: NDArray, geoms_b: NDArray
) -> float:
    """Deepest overlap (m, >= 0) between any geom of ``geoms_a`` and any of ``geoms_b``."""
    return max((d for _, _, d in overlapping_pairs(model, data, geoms_a, geoms_b)), default=0.0)


def intersection_volume(
    solids: GeomSolids,
    data: mujoco.MjData,
    geoms_a: NDArray,
    geoms_b: NDArray,
    voxel_m: float,
    *,
    pairs: list[tuple[int, int, float]] | None = None,
) -> float:
    """Volume (m^3) of the intersection of the unions of two geom sets, on a voxel grid.

    The grid is world-aligned with pitch ``voxel_m``; a voxel counts (once) when its centre
    is inside a geom of each set. Only overlapping pairs (:func:`overlapping_pairs`; pass
    them if known) are voxelised, over the overlap of their bounding boxes.
    """
    if pairs is None:
        pairs = overlapping_pairs(solids.model, data, geoms_a, geoms_b)
    hits = []
    boxes: dict[int, NDArray] = {}
    for a, b, _ in pairs:
        for g in (a, b):
            if g not in boxes:
                boxes[g] = solids.aabb(data, g)
        lo = np.maximum(boxes[a][0], boxes[b][0])
        hi = np.minimum(boxes[a][1], boxes[b][1])
        if np.any(hi <= lo):
            continue
        i_lo = np.floor(lo / voxel_m).astype(np.int64)
        i_hi = np.ceil(hi / voxel_m).astype(np.int64)
        axes = [np.arange(u, v) for u, v in zip(i_lo, i_hi, strict=True)]
        idx = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        pts = (idx + 0.5) * voxel_m
        inside = solids.inside(data, a, pts)
        idx, pts = idx[inside], pts[inside]
        hits.append(idx[solids.inside(data, b, pts)])
    if not hits:
        return 0.0
    return len(np.unique(np.concatenate(hits), axis=0)) * voxel_m**3


def _quat(R: NDArray) -> NDArray[np.float64]:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


class PhysicalProbe:
    """Physical metrics of the grasps of one lift environment.

    Args:
        env: A lift environment (``SemGrasp/MANOLift-v1`` etc., possibly wrapped).
        config: Metric settings.

    Call :meth:`measure` *between* episodes (it computes the grasp's placement, which the
    environment caches and reuses at its next reset); pass the episode's release state
    (``env.unwrapped.release_state``) to measure the displacement of the grasp that
    episode formed, else the probe resets the environment to the grasp and runs the
    scripted close itself (zero actions).
    """

    def __init__(self, env, config: MetricsConfig | None = None) -> None:
        self.env = env.unwrapped
        self.config = config or MetricsConfig()
        self._data: dict[int, tuple[mujoco.MjData, GeomSolids]] = {}

    def _reference(self, index: int):
        # The placement of the lift test: palm-down rotation R, offset t onto the table,
        # hand reference, and the compiled scene.
        placed = self.env.placement(index)
        return placed.scene, placed.R, placed.t, placed.reference

    def _state(self, scene) -> tuple[mujoco.MjData, GeomSolids]:
        key = id(scene.model)
        if key not in self._data:
            self._data[key] = (mujoco.MjData(scene.model), GeomSolids(scene.model))
        return self._data[key]

    def _pose(self, scene, data, R, t, ref) -> None:
        m = scene.model
        mujoco.mj_resetData(m, data)
        data.qpos[scene.hand_qpos] = ref.qpos
        data.qpos[scene.object_qpos : scene.object_qpos + 3] = t
        data.qpos[scene.object_qpos + 3 : scene.object_qpos + 7] = _quat(R)
        data.eq_active[scene.weld] = 0
        data.mocap_pos[scene.table_mocap] = 0.0
        data.ctrl[:] = np.clip(self.env.hand.ctrl(ref.qpos), scene.ctrl_lo, scene.ctrl_hi)
        mujoco.mj_forward(m, data)

    def reference_data(self, index: int) -> tuple:
        """``(scene, data)``: the scene of grasp ``index`` and a separate ``MjData`` posed at
        the reference (hand, object and table as the lift test places them)."""
        scene, R, t, ref = self._reference(index)
        data, _ = self._state(scene)
        self._pose(scene, data, R, t, ref)
        return scene, data

    def penetration_cm(self, index: int) -> float:
        """Deepest hand-into-object overlap (cm, >= 0) of grasp ``index`` at its reference
        (the first of :meth:`measure`'s metrics, alone)."""
        scene, data = self.reference_data(index)
        return 100.0 * penetration_depth(scene.model, data, scene.hand_geoms, scene.object_geoms)

    def measure(self, index: int, release=None) -> PhysicalMetrics:
        """Return the :class:`PhysicalMetrics` of grasp ``index`` of the environment.

        Args:
            index: The grasp.
            release: The :class:`~semgrasp_env.envs.lift_env.ReleaseState` of an episode of
                this grasp (its displacement is measured from there); None: run the
                scripted close of the grasp first (it resets the environment).
        """
        scene, R, t, ref = self._reference(index)
        data, solids = self._state(scene)
        self._pose(scene, data, R, t, ref)
        pairs = overlapping_pairs(scene.model, data, scene.hand_geoms, scene.object_geoms)
        depth = max((d for _, _, d in pairs), default=0.0)
        volume = intersection_volume(
            solids, data, scene.hand_geoms, scene.object_geoms, self.config.voxel_m, pairs=pairs
        )
        if release is None or release.grasp_index != index:
            release = self.scripted_release(index)
        displacement = self._displacement(scene, data, release)
        return PhysicalMetrics(100.0 * depth, 1e6 * volume, displacement)

    def scripted_release(self, index: int):
        """The :class:`~semgrasp_env.envs.lift_env.ReleaseState` of grasp ``index`` under
        the scripted close (zero actions): resets the environment to the grasp and steps
        it to the release."""
        env = self.env
        env.reset(options={"grasp_index": index})
        zero = np.zeros(env.action_space.shape, dtype=np.float32)
        while env.release_state is None:
            _, _, terminated, truncated, _ = env.step(zero)
            if terminated or truncated:
                break
        return env.release_state

    def _displacement(self, scene, data, release) -> float | None:
        if release is None:  # the episode ended before its release (unstable)
            return None
        m = scene.model
        mujoco.mj_setState(m, data, release.state, mujoco.mjtState.mjSTATE_INTEGRATION)
        data.eq_active[scene.weld] = 0  # released
        data.mocap_pos[scene.table_mocap] = [0.0, 0.0, -10.0]  # no table
        mujoco.mj_forward(m, data)
        body = scene.object_body
        start = data.xipos[body].copy()
        warnings0 = scene.warning_count(data)
        mujoco.mj_step(m, data, nstep=max(1, round(self.config.displacement_s / m.opt.timestep)))
        mujoco.mj_kinematics(m, data)
        warnings = scene.warning_count(data)
        moved = float(np.linalg.norm(data.xipos[body] - start))
        if warnings > warnings0 or not math.isfinite(moved):
            return None
        return 100.0 * moved
