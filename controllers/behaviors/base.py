"""What the runner needs from a behavior: a scene, a per-tick controller, and a judge.

Like dm_control's Task: the behavior owns the episode's logic (its hybrid system, its start
state, its success criteria), never time (the runner's) nor the world (the backend's).
"""

from __future__ import annotations

import abc
import dataclasses
from typing import Any, Sequence

import numpy as np

from controllers.hybrid import HybridSystem
from controllers.records import Outcome, PredictionRecord, TransitionRecord, Trajectory
from robots.backend import Observation, Scene


@dataclasses.dataclass
class Judgement:
    """The verdict on one trial: outcome, every broken criterion in words, and metrics."""

    outcome: Outcome
    reasons: list[str]
    metrics: dict[str, float]

    @property
    def reason(self) -> str:
        return "; ".join(self.reasons)


class Behavior(abc.ABC):
    """A composed behavior: a hybrid system of template controllers plus its judge."""

    name: str = "abstract"
    system: HybridSystem
    #: The backend's engine_info() of the trial (set by the runner before reset): lets a
    #: judge name robot links from contact bitmasks.
    engine_info: dict[str, Any] = {}

    @abc.abstractmethod
    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        """The trial's world and start state, perturbed reproducibly from ``rng``; also
        returns the draws (recorded with the trial)."""

    @abc.abstractmethod
    def reset(self, obs: Observation) -> None:
        """Start a new trial from the first observation."""

    @abc.abstractmethod
    def control(self, obs: Observation) -> Sequence[float]:
        """One control tick: guards, transitions, the mode's controller; 8 motor torques [N*m]."""

    @property
    def done(self) -> bool:
        """The behavior reached a terminal mode."""
        return self.system.done

    def extra_channels(self) -> list[tuple[str, str]]:
        """(name, unit) of behavior-specific channels recorded each tick."""
        return []

    def extra_row(self) -> list[float]:
        """Values of :meth:`extra_channels` for this tick."""
        return []

    @abc.abstractmethod
    def judge(
        self,
        traj: Trajectory,
        transitions: Sequence[TransitionRecord],
        predictions: Sequence[PredictionRecord],
        truncated: bool,
    ) -> Judgement:
        """Judge the trial from the recorded ground truth (never the controller's belief)."""

    def params(self) -> dict[str, Any]:
        """What this behavior instance was configured with (recorded)."""
        return {}
