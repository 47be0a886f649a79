"""Reference grasps without a grasp generator: synthesis, CapGrasp-style annotation, perturbation.

- :func:`synthesize` / :class:`GraspSynthesizer`: optimisation-based grasps of any object
  for the MANO-like hand (its exact capsules and palm hull, its joint ranges), checked for
  penetration, finger contacts and — by default — the package's own scripted lift.
- :func:`annotate` / :func:`instruction_text`: which fingers touch (< 3 mm), which part,
  and an instruction ("pinch the pen with the thumb and index finger").
- :func:`perturb`: degraded copies (offset, turned, fingers opened) that should fail.

Modules: ``sdf`` (signed distance grid of a mesh), ``hand`` (hand geometry and torch FK),
``target`` (:class:`GraspTarget`), ``contact`` (contact analysis), ``config``
(:class:`SynthesisConfig`), ``optimizer`` (:class:`GraspSynthesizer`), ``physics``
(:class:`HoldTest`), ``lift_check`` (:class:`LiftCheck`), ``annotation``, ``perturb``.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from semgrasp_env.synthesis.annotation import (
    GRASP_TYPES,
    GraspAnnotation,
    annotate,
    instruction_text,
)
from semgrasp_env.synthesis.config import EnergyWeights, SynthesisConfig, SynthesisConfigError
from semgrasp_env.synthesis.contact import (
    CONTACT_THRESHOLD_M,
    ContactAnalysis,
    analyze_contacts,
    gravity_residual,
)
from semgrasp_env.synthesis.optimizer import (
    CandidateReport,
    GraspSynthesizer,
    SynthesisError,
    SynthesisResult,
)
from semgrasp_env.synthesis.perturb import perturb
from semgrasp_env.synthesis.target import GraspTarget, load_target

if TYPE_CHECKING:
    import trimesh

__all__ = [
    "CONTACT_THRESHOLD_M",
    "GRASP_TYPES",
    "CandidateReport",
    "ContactAnalysis",
    "EnergyWeights",
    "GraspAnnotation",
    "GraspSynthesizer",
    "GraspTarget",
    "SynthesisConfig",
    "SynthesisConfigError",
    "SynthesisError",
    "SynthesisResult",
    "analyze_contacts",
    "annotate",
    "gravity_residual",
    "instruction_text",
    "load_target",
    "perturb",
    "synthesize",
]


def synthesize(
    object_or_target: str | os.PathLike | GraspTarget | trimesh.Trimesh,
    n: int = 8,
    *,
    seed: int = 0,
    config: SynthesisConfig | None = None,
    progress: bool = False,
    id_prefix: str | None = None,
) -> SynthesisResult:
    """Synthesise ``n`` annotated grasps of an object (MANO form, object frame).

    Args:
        object_or_target: A bundled/registered object name, a mesh path, a
            :class:`GraspTarget` or a ``trimesh.Trimesh`` (in metres).
        n: Number of grasps.
        seed: Random seed (same seed and config, same grasps).
        config: Synthesis settings.
        progress: Show a progress bar (tqdm) over the grasps found.
        id_prefix: Grasp id prefix (default: the object's noun).

    Returns:
        The :class:`SynthesisResult`; every grasp has its instruction as ``text``.

    Raises:
        SynthesisError: Not enough grasps passed the checks.
        AssetError: The object cannot be loaded.
    """
    target = (
        object_or_target
        if isinstance(object_or_target, GraspTarget)
        else load_target(object_or_target)
    )
    bar = None
    callback = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n, desc=f"synthesize {target.label}", unit="grasp")

        def callback(done: int, total: int) -> None:
            bar.update(done - bar.n)

    try:
        result = GraspSynthesizer(config).synthesize(
            target, n, seed=seed, id_prefix=id_prefix, progress=callback
        )
    finally:
        if bar is not None:
            bar.close()
    grasps = [g.replace(text=annotate(g, target).text) for g in result.grasps]
    return result._replace(grasps=grasps)
