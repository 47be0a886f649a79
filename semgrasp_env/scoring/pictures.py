"""Rendered pictures of a few scored grasps: the hand at the reference, and after the lift.

Rendering needs an OpenGL backend; headless machines use ``MUJOCO_GL=osmesa`` (or
``egl``). The reference picture shows the grasp pair as the lift test places it; the
second one is the last frame of the episode (the end of the hold, or the moment a failure
ended it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import mujoco
import numpy as np

from semgrasp_env._threads import torch_threads
from semgrasp_env.grasp import ReferenceGrasp
from semgrasp_env.scoring.envs import make_env
from semgrasp_env.scoring.physical import PhysicalProbe
from semgrasp_env.scoring.policy import PolicySource, load_policy

__all__ = ["Picture", "pick_for_pictures", "render_pictures"]


class Picture(NamedTuple):
    """Two rendered frames of one grasp (paths relative to the output folder)."""

    hand: str
    id: str
    object: str
    success: bool
    failure: str | None
    reference: str
    lifted: str


def pick_for_pictures(records: Sequence[Mapping[str, Any]], hand: str, n: int) -> list[dict]:
    """Up to ``n`` scored trial-0 records of ``hand``, deterministic: successes and
    failures in turn, each time from an object not shown yet where there is one."""
    rows = sorted(
        (r for r in records if r["hand"] == hand and r["status"] == "scored" and r["trial"] == 0),
        key=lambda r: (str(r["object"]), str(r["id"])),
    )
    pools = [[r for r in rows if r["success"]], [r for r in rows if not r["success"]]]
    picked: list[dict] = []
    shown: set[str] = set()
    turn = 0
    while len(picked) < n and any(pools):
        pool = pools[turn % 2] or pools[(turn + 1) % 2]
        turn += 1
        fresh = [i for i, r in enumerate(pool) if str(r["object"]) not in shown]
        record = pool.pop(fresh[0] if fresh else 0)
        shown.add(str(record["object"]))
        picked.append(dict(record))
    return picked


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)[:60]


def render_pictures(
    grasps: Sequence[ReferenceGrasp],
    chosen: Sequence[Mapping[str, Any]],
    hand: str,
    source: PolicySource,
    out_dir: str | Path,
    *,
    protocol: str = "semgrasp",
    seed: int = 0,
    deterministic: bool = True,
    env_kwargs: Mapping[str, Any] | None = None,
    width: int = 480,
    height: int = 360,
) -> list[Picture]:
    """Render the reference and the after-lift frame of each chosen record's grasp.

    Args:
        grasps: The run's grasps (looked up by id).
        chosen: Records from :func:`pick_for_pictures`.
        hand: The hand.
        source: The policy used for the run.
        out_dir: The run's output folder; frames go to ``out_dir/pictures/``.
        protocol, seed, deterministic, env_kwargs: As in the run.
        width, height: Frame size (px).

    Returns:
        One :class:`Picture` per chosen record.
    """
    import matplotlib.image

    out_dir = Path(out_dir)
    folder = out_dir / "pictures"
    folder.mkdir(parents=True, exist_ok=True)
    by_id = {g.id: g for g in grasps}
    selected = [by_id[str(r["id"])] for r in chosen]
    if not selected:
        return []
    env = make_env(hand, selected, protocol=protocol, env_kwargs=env_kwargs)
    renderer = None
    pictures = []
    try:
        policy = load_policy(source, env)
        probe = PhysicalProbe(env)
        for index, record in enumerate(chosen):
            scene, data = probe.reference_data(index)
            if renderer is None or renderer.model is not scene.model:
                if renderer is not None:
                    renderer.close()
                renderer = _Renderer(scene.model, height, width)
            stem = f"{_safe(hand)}_{index:02d}_{_safe(str(record['id']))}"
            ref_path = folder / f"{stem}_reference.png"
            matplotlib.image.imsave(ref_path, renderer.frame(data))
            obs, _ = env.reset(seed=seed, options={"grasp_index": index})
            done = False
            with torch_threads(1):
                while not done:
                    action, _ = policy.predict(obs, deterministic=deterministic)
                    obs, _, terminated, truncated, _ = env.step(action)
                    done = terminated or truncated
            lift_path = folder / f"{stem}_lifted.png"
            matplotlib.image.imsave(lift_path, renderer.frame(env.unwrapped.data))
            pictures.append(
                Picture(
                    hand,
                    str(record["id"]),
                    str(record["object"]),
                    bool(record["success"]),
                    record["failure"],
                    str(ref_path.relative_to(out_dir)),
                    str(lift_path.relative_to(out_dir)),
                )
            )
    finally:
        if renderer is not None:
            renderer.close()
        env.close()
    return pictures


class _Renderer:
    """A mujoco.Renderer on the scene's "grasp" camera (one per scene: both frames of a
    grasp come from it)."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int) -> None:
        self.model = model
        self._r = mujoco.Renderer(model, height, width)

    def frame(self, data: mujoco.MjData) -> np.ndarray:
        self._r.update_scene(data, camera="grasp")
        return self._r.render()

    def close(self) -> None:
        self._r.close()
