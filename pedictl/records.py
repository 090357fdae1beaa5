"""Plain data records passed from the runner to the trial store.

These are the contract between the part of pedictl that runs trials (runner, behaviors,
backends) and the part that keeps them (store, report, export). The per-tick and per-edge
records live at the bottom of the house (:mod:`controllers.records`) and are re-exported here.
"""

from __future__ import annotations

import dataclasses
import enum
from typing import Any

from controllers.records import (  # noqa: F401  (re-exported)
    Channel,
    Outcome,
    PredictionRecord,
    SegmentRecord,
    Trajectory,
    TransitionRecord,
)


class RunStatus(str, enum.Enum):
    """Life of a run (a campaign of trials started by one command)."""

    RUNNING = "running"
    COMPLETED = "completed"
    INTERRUPTED = "interrupted"
    FAILED = "failed"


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
    segments: a task's behavior segments; their metrics are also in ``metrics``, prefixed by
        the segment's name ("dismount.front_hip_peak_m"), and their transitions and
        predictions are those of ``transitions`` / ``predictions``, in order.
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
    # A task's behaviors, each judged on its own span (:class:`SegmentRecord`); empty for a
    # single behavior, which the store keeps as one segment spanning the whole trial.
    segments: list[SegmentRecord] = dataclasses.field(default_factory=list)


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
