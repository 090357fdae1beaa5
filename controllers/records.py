"""Plain data records shared by every layer: outcomes, recorded channels, transitions, predictions.

They sit at the bottom of the house (controllers, robots and the harness all import them; they
import nothing of ours) and carry numbers and words only, no engine or database objects.
"""

from __future__ import annotations

import dataclasses
import enum
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # channels hold numpy arrays, but reading a record needs no numpy: a read
    import numpy as np  # command that never touches a trajectory starts ~0.1 s sooner

#: The transition-state keys of eq. 5's basin centre (phi* [rad], xd* [m/s], zd* [m/s]), recorded
#: with every transition out of a mode that has a basin guard (controllers.guards.Basin.record).
BASIN_STATE_KEYS = ("basin_phi_rad", "basin_xd_mps", "basin_zd_mps")


class Outcome(str, enum.Enum):
    """How a trial ended (Gymnasium's distinction, plus the judged result).

    SUCCESS / FAILURE: the behavior terminated and was judged from ground truth.
    TRUNCATED: the time limit or an operator stop ended it before the behavior did.
    ERROR: the harness or the backend failed (an exception, a link loss).
    """

    SUCCESS = "success"
    FAILURE = "failure"
    TRUNCATED = "truncated"
    ERROR = "error"


@dataclasses.dataclass
class Channel:
    """One recorded signal sampled at control rate.

    name: e.g. "x", "toe_z.FL", "tau_cmd.motor_front_leftL_joint".
    unit: SI unit text, e.g. "m", "m/s", "rad", "N", "N*m", "s", "" (dimensionless), "bool".
    data: 1-D array, one sample per control tick; float64 for time and states, float32 is
        acceptable for bulky signals; integer or bool arrays for codes and flags.
    """

    name: str
    unit: str
    data: np.ndarray


@dataclasses.dataclass
class Trajectory:
    """All channels of one trial, every channel the same length (one sample per tick)."""

    channels: list[Channel]

    def __len__(self) -> int:
        return len(self.channels[0].data) if self.channels else 0

    def names(self) -> list[str]:
        return [c.name for c in self.channels]

    def get(self, name: str) -> np.ndarray:
        """Data of the channel called ``name`` (KeyError if absent)."""
        for c in self.channels:
            if c.name == name:
                return c.data
        raise KeyError(name)

    def slice(self, start: int, stop: int | None = None) -> "Trajectory":
        """The ticks [start, stop) of every channel (views, not copies)."""
        return Trajectory([Channel(c.name, c.unit, c.data[start:stop]) for c in self.channels])

    def unit(self, name: str) -> str:
        for c in self.channels:
            if c.name == name:
                return c.unit
        raise KeyError(name)


@dataclasses.dataclass
class TransitionRecord:
    """One hybrid-mode switch: at time t_s the guard ``guard`` moved the system src -> dst.

    state: a small dict of named scalars at the crossing (e.g. x, z, phi, xd, zd, phid).
    """

    t_s: float
    src: str
    dst: str
    guard: str
    state: dict[str, float]


@dataclasses.dataclass
class PredictionRecord:
    """A reset-map prediction recorded at a guard crossing beside what the physics then did.

    quantity: e.g. "touchdown_x_rear" [m]; predicted / actual in SI units; actual is None if
    the predicted event never happened (e.g. the trial ended first).
    """

    name: str
    t_s: float
    quantity: str
    unit: str
    predicted: float
    actual: float | None


@dataclasses.dataclass
class SegmentRecord:
    """One behavior's span of a task trial (behaviors chained in one continuous world).

    name: the behavior's name in the task (e.g. "mount"); t0_s / t1_s: its span [s]; outcome:
    "success", "failure", "truncated", "error" or "not_reached" (a later behavior after a failed
    one is not run); reason and metrics: its own criteria's verdict; transitions and predictions:
    its own graph's."""

    name: str
    behavior: str
    t0_s: float
    t1_s: float
    outcome: str
    reason: str
    metrics: dict[str, float]
    transitions: list[TransitionRecord]
    predictions: list[PredictionRecord]

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "behavior": self.behavior, "t0_s": self.t0_s, "t1_s": self.t1_s,
                "outcome": self.outcome, "reason": self.reason, "metrics": dict(self.metrics),
                "transitions": [dataclasses.asdict(t) for t in self.transitions],
                "predictions": [dataclasses.asdict(p) for p in self.predictions]}
