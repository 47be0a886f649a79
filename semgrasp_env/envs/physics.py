"""Physics settings of the lift scenes, in one validated dataclass.

Defaults were chosen by measurement (``benchmarks/physics_settings.py``): see the README's
"Physics settings" section for the numbers behind them.
"""

from __future__ import annotations

import dataclasses

import mujoco

from semgrasp_env.errors import SemGraspError

__all__ = ["PhysicsConfig"]

_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
_JACOBIANS = {
    "dense": mujoco.mjtJacobian.mjJAC_DENSE,
    "sparse": mujoco.mjtJacobian.mjJAC_SPARSE,
    "auto": mujoco.mjtJacobian.mjJAC_AUTO,
}
_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
}


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    """MuJoCo options of a lift scene.

    Attributes:
        timestep: Physics step (s).
        frame_skip: Physics steps per environment step (control at timestep * frame_skip).
        cone: Friction cone, "pyramidal" or "elliptic".
        impratio: Ratio of frictional to normal constraint impedance (>1 reduces slip). 30:
            MuJoCo's soft friction lets a held object creep; on D-Grasp's 376 DexYCB labels
            (MANO-like hand, scripted) impratio 10 held 66.2 %, 30 holds 69.7 %, about as
            many as 5 no-slip iterations on top of impratio 10 (70.2 %) at ~1.34x their
            speed (``benchmarks/physics_settings.py``).
        iterations: Main solver iterations.
        ls_iterations: Line-search iterations.
        noslip_iterations: Extra no-slip solver iterations (0: off; see ``impratio``).
        integrator: "euler", "implicitfast" or "implicit".
        jacobian: Constraint Jacobian storage, "sparse", "dense" or "auto" (MuJoCo's
            default: dense below 60 DoF, which both hands are). Sparse simulates the same
            grasps 1.7x (MANO) and 1.2x (Shadow) faster with the same outcomes.
        table_friction: Sliding friction of the table top.
        weld_solref: solref of the weld that holds the object until its release.
    """

    timestep: float = 0.002
    frame_skip: int = 10
    cone: str = "elliptic"
    impratio: float = 30.0
    iterations: int = 50
    ls_iterations: int = 20
    noslip_iterations: int = 0
    integrator: str = "implicitfast"
    jacobian: str = "sparse"
    table_friction: float = 0.8
    weld_solref: tuple[float, float] = (0.004, 1.0)

    def __post_init__(self) -> None:
        if self.cone not in _CONES:
            raise SemGraspError(f"cone must be one of {sorted(_CONES)}, got {self.cone!r}")
        if self.integrator not in _INTEGRATORS:
            raise SemGraspError(
                f"integrator must be one of {sorted(_INTEGRATORS)}, got {self.integrator!r}"
            )
        if self.jacobian not in _JACOBIANS:
            raise SemGraspError(
                f"jacobian must be one of {sorted(_JACOBIANS)}, got {self.jacobian!r}"
            )
        if not (0 < self.timestep <= 0.01):
            raise SemGraspError(f"timestep must be in (0, 0.01] s, got {self.timestep!r}")
        if int(self.frame_skip) != self.frame_skip or self.frame_skip < 1:
            raise SemGraspError(f"frame_skip must be a positive integer, got {self.frame_skip!r}")
        if self.impratio < 1 or self.iterations < 1 or self.ls_iterations < 1:
            raise SemGraspError("impratio, iterations and ls_iterations must be >= 1")
        if self.noslip_iterations < 0 or self.table_friction < 0:
            raise SemGraspError("noslip_iterations and table_friction must be >= 0")

    @property
    def control_dt(self) -> float:
        """Seconds per environment step."""
        return self.timestep * self.frame_skip

    def apply(self, spec: mujoco.MjSpec) -> None:
        """Write these options into a scene's spec (before compiling)."""
        opt = spec.option
        opt.timestep = self.timestep
        opt.cone = _CONES[self.cone]
        opt.impratio = self.impratio
        opt.iterations = self.iterations
        opt.ls_iterations = self.ls_iterations
        opt.noslip_iterations = self.noslip_iterations
        opt.integrator = _INTEGRATORS[self.integrator]
        opt.jacobian = _JACOBIANS[self.jacobian]
