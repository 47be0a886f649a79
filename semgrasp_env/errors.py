"""Exceptions and warnings of semgrasp-env, all rooted in :class:`SemGraspError`.

Every error a user can cause (a malformed grasp file, a broken mesh, a missing asset)
raises a subclass of :class:`SemGraspError` whose message names what is wrong and how
to fix it. The CLI turns these into one-line messages and exit code 2.
"""

from __future__ import annotations

import gymnasium.error

__all__ = [
    "ActionError",
    "AssetError",
    "ConfigError",
    "DecompositionError",
    "GraspFileError",
    "GraspValidationError",
    "ManoRangeWarning",
    "MeshError",
    "NonZeroBetasWarning",
    "ResetNeededError",
    "SemGraspError",
]


class SemGraspError(Exception):
    """Root of every error raised by semgrasp-env."""


class AssetError(SemGraspError):
    """A bundled or user asset (mesh, model, policy) is missing or unusable."""


class MeshError(AssetError):
    """A mesh file cannot be used as an object (unreadable, empty, not a solid, wrong units).

    The message names the file, what is wrong and the fix (e.g. the ``scale`` that would
    bring a mesh in millimetres to metres).
    """


class DecompositionError(AssetError):
    """Convex decomposition (CoACD) of an object mesh failed or produced no usable hull."""


class ConfigError(SemGraspError, ValueError):
    """A configuration value (a dataclass field, a keyword argument) is out of range."""


class ActionError(SemGraspError, gymnasium.error.InvalidAction, ValueError):
    """An action given to ``step`` has the wrong shape or type, or is not finite.

    Also a Gymnasium :class:`~gymnasium.error.InvalidAction` and a :class:`ValueError`.
    """


class ResetNeededError(SemGraspError, gymnasium.error.ResetNeeded):
    """``step`` was called before ``reset`` (also Gymnasium's ``ResetNeeded``)."""


class GraspFileError(SemGraspError):
    """A grasp file cannot be read at all (missing, unknown format, not parseable)."""


class GraspValidationError(SemGraspError):
    """One grasp entry is invalid.

    Attributes:
        index: Position of the entry in its file (0-based), or None.
        grasp_id: The entry's ``id`` if it had one, else None.
        field: Name of the offending field, or None for entry-level problems.
        reason: What is wrong and the likely fix.
    """

    def __init__(
        self,
        reason: str,
        *,
        index: int | None = None,
        grasp_id: str | None = None,
        field: str | None = None,
    ) -> None:
        self.index = index
        self.grasp_id = grasp_id
        self.field = field
        self.reason = reason
        super().__init__(self._format())

    def _format(self) -> str:
        where = []
        if self.grasp_id is not None:
            where.append(f"grasp {self.grasp_id!r}")
        if self.index is not None:
            where.append(f"entry {self.index}")
        head = " / ".join(where) if where else "grasp"
        if self.field is not None:
            head += f", field {self.field!r}"
        return f"{head}: {self.reason}"


class NonZeroBetasWarning(UserWarning):
    """A grasp carries non-zero MANO shape betas; the simulated hand is mean-shape."""


class ManoRangeWarning(UserWarning):
    """A MANO pose was clipped to the MuJoCo hand's joint ranges."""
