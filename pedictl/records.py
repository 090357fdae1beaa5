"""Plain data records passed from the runner to the trial store.

These are the contract between the part of pedictl that runs trials (runner, behaviors,
backends) and the part that keeps them (store, report, export). They carry numbers and
words only, no engine or database objects, so either side can be tested alone.
"""

from __future__ import annotations

import dataclasses
import enum
from typing import Any

import numpy as np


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


class RunStatus(str, enum.Enum):
    """Life of a run (a campaign of trials started by one command)."""

    RUNNING = "running"
    COMPLETED = "completed"
    INTERRUPTED = "interrupted"
    FAILED = "failed"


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
class TrialRecord:
    """Everything one trial produced.

    case: catalog name, e.g. "hop-level"; backend: "pybullet" | "hardware"; index: 0-based
    position in its run; seed: the trial's own seed (derived from the run seed).
    outcome and reason: the judgement ("" reason when successful; otherwise every broken
    criterion, in words, joined by "; ").
    metrics: named scalars (SI units in the name or documented by the behavior), e.g.
        "takeoff_err_xd_mps", "touchdown_pred_err_m", "peak_torque_frac", "tick_p50_us".
    params: what the trial was run with (targets, perturbations, object parameters, ...).
    """

    case: str
    backend: str
    index: int
    seed: int
    outcome: Outcome
    reason: str
    started_at: float  # unix time [s]
    duration_s: float  # wall time of the trial [s]
    sim_time_s: float  # simulated (or robot) time covered [s]
    metrics: dict[str, float]
    params: dict[str, Any]
    transitions: list[TransitionRecord]
    predictions: list[PredictionRecord]
    trajectory: Trajectory | None


@dataclasses.dataclass
class RunInfo:
    """Provenance of one run, written when it starts and completed when it ends."""

    command: str  # the command line as typed
    case: str
    backend: str
    seed: int
    n_trials: int
    config: dict[str, Any]  # fully resolved configuration
    config_hash: str  # sha256 of the canonical JSON of ``config``
    versions: dict[str, str]  # package -> version
    git_commit: str | None
    host: str
    started_at: float  # unix time [s]
