"""Episode protocols: the timed phases of a lift test and the nominal targets they imply.

"semgrasp" (default; the SemGrasp paper's lift test): approach from a pose backed off
along the negative palm normal with open fingers (the thumb opened away from the object),
close the fingers onto the reference and press on (:mod:`semgrasp_env.envs.grasp_close`),
release the object and raise the wrist ``lift_height``, hold.

"dgrasp" (the D-Grasp test): approach and close as above, then the object is released and
the table drops away while the wrist holds still; the object must not fall nor touch the
table.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

from semgrasp_env.errors import SemGraspError

__all__ = ["PROTOCOLS", "Protocol", "Schedule"]

PROTOCOLS = ("semgrasp", "dgrasp")


class Schedule(NamedTuple):
    """Where an episode stands at a time.

    Attributes:
        phase: Index into :attr:`Protocol.phases`.
        progress: Progress through the current phase, in [0, 1].
        approach: Remaining share of the back-off (1 at the start, 0 once at the reference).
        close: Share of the finger closing (0 open, 1 at the reference).
        lift: Share of the lift (semgrasp) or of the table drop (dgrasp), in [0, 1].
        released: Whether the object has been released.
        done: Whether the protocol is over.
        press: Share of the press past the reference (0 before 70 % of the close, 1 from
            its end on; see :mod:`semgrasp_env.envs.grasp_close`).
    """

    phase: int
    progress: float
    approach: float
    close: float
    lift: float
    released: bool
    done: bool
    press: float


def _smooth(p: float) -> float:
    p = min(max(p, 0.0), 1.0)
    return p * p * (3.0 - 2.0 * p)


@dataclasses.dataclass(frozen=True)
class Protocol:
    """Timing and geometry of an episode protocol (seconds, metres).

    Attributes:
        name: "semgrasp" or "dgrasp".
        approach_s: Duration of the approach from the backed-off pose.
        close_s: Duration of the finger closing (the object is still held in place).
        lift_s: Duration of the lift (semgrasp) or of the table drop (dgrasp).
        hold_s: Duration of the final hold.
        backoff_m: Start distance from the reference along the negative palm normal.
        lift_height: Wrist rise during the lift (semgrasp).
        table_drop_m: How far the table drops away (dgrasp).
    """

    name: str = "semgrasp"
    approach_s: float = 0.5
    close_s: float = 0.5
    lift_s: float = 1.0
    hold_s: float = 1.0
    backoff_m: float = 0.06
    lift_height: float = 0.10
    table_drop_m: float = 0.10

    def __post_init__(self) -> None:
        if self.name not in PROTOCOLS:
            raise SemGraspError(f"unknown protocol {self.name!r}; use one of {PROTOCOLS}")
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name != "name" and not value > 0:
                raise SemGraspError(f"protocol {field.name} must be positive, got {value!r}")

    @property
    def phases(self) -> tuple[str, ...]:
        """Names of the phases, in order."""
        third = "lift" if self.name == "semgrasp" else "drop"
        return ("approach", "close", third, "hold")

    @property
    def durations(self) -> tuple[float, ...]:
        return (self.approach_s, self.close_s, self.lift_s, self.hold_s)

    @property
    def duration(self) -> float:
        """Total duration (s)."""
        return sum(self.durations)

    def n_steps(self, control_dt: float) -> int:
        """Number of control steps of an episode at ``control_dt`` seconds per step."""
        return round(self.duration / control_dt)

    def schedule(self, t: float) -> Schedule:
        """Return the :class:`Schedule` at time ``t`` (s) since the episode start."""
        start = 0.0
        phase, progress = len(self.durations) - 1, 1.0
        for i, d in enumerate(self.durations):
            if t < start + d - 1e-9:
                phase, progress = i, (t - start) / d
                break
            start += d
        approach = 1.0 - _smooth(progress) if phase == 0 else 0.0
        # Fingers reach the reference at 70 % of the close phase, then press on.
        close = 0.0 if phase == 0 else (_smooth(progress / 0.7) if phase == 1 else 1.0)
        press = 0.0 if phase == 0 else (_smooth((progress - 0.7) / 0.3) if phase == 1 else 1.0)
        lift = _smooth(progress) if phase == 2 else (1.0 if phase == 3 else 0.0)
        done = t >= self.duration - 1e-9
        return Schedule(phase, progress, approach, close, lift, phase >= 2, done, press)
