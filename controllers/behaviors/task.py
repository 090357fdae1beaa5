"""Tasks: behaviors chained in one continuous world (the paper's purpose: mount, push, dismount).

A :class:`Task` runs its behaviors one after another with no reset between them: the world, the
robot and the object carry over. When a behavior reaches its terminal mode the runner hands the
task the trajectory recorded so far (:meth:`Task.next_segment`); the task judges that behavior on
its own segment with its own criteria and, if it succeeded, starts the next one from the state
the robot is in (nothing teleported). A later behavior after a failed one is not run and is
recorded as not reached. The task's outcome names the first behavior that did not succeed.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from controllers.behaviors.base import Behavior, DeclaredBehavior
from controllers.criteria import Judgement
from controllers.records import Outcome, PredictionRecord, SegmentRecord, TransitionRecord, Trajectory
from robots.backend import Observation, Scene

NOT_REACHED = "not_reached"


class _TaskSystem:
    """What the runner reads of a behavior's hybrid system, across the task's behaviors."""

    def __init__(self, task: "Task") -> None:
        self.task = task

    @property
    def mode_index(self) -> int:
        t = self.task
        return t._offsets[t.i] + t.current.system.mode_index

    @property
    def done(self) -> bool:
        return self.task.current.system.done

    @property
    def transitions(self) -> list[TransitionRecord]:
        return [tr for b in self.task.behaviors[: self.task.i + 1] for tr in b.system.transitions]

    @property
    def predictions(self) -> list[PredictionRecord]:
        return [p for b in self.task.behaviors[: self.task.i + 1] for p in b.system.predictions]

    @property
    def mode_names(self) -> list[str]:
        return [f"{b.name}.{m}" for b in self.task.behaviors for m in b.system.mode_names]


class Task(Behavior):
    """Behaviors run in sequence in one world; each judged on its own segment."""

    def __init__(self, name: str, behaviors: Sequence[DeclaredBehavior]) -> None:
        if not behaviors:
            raise ValueError("a task needs at least one behavior")
        names = [b.name for b in behaviors]
        if len(set(names)) != len(names):
            raise ValueError(f"behavior names repeat in task {name!r}: {names}")
        self.name = name
        self.behaviors = list(behaviors)
        self._offsets = list(np.cumsum([0] + [len(b.system.mode_names) for b in self.behaviors]))
        self.system = _TaskSystem(self)
        self.i = 0
        self.segments: list[SegmentRecord] = []
        self._start_tick = 0
        self._t0 = 0.0
        self._obs: Observation | None = None

    @property
    def current(self) -> DeclaredBehavior:
        return self.behaviors[self.i]

    def extra_channels(self) -> list[tuple[str, str]]:
        """Each behavior's channels, named ``NAME.BEHAVIOR`` (e.g. ``region.dismount.ssg_front``)."""
        out = []
        for b in self.behaviors:
            for name, unit in b.extra_channels():
                head, _, tail = name.partition(".")
                out.append((f"{head}.{b.name}.{tail}" if tail else f"{b.name}.{name}", unit))
        return out

    def extra_row(self) -> list[float]:
        """The current behavior's values; -1 for the others' (not running)."""
        row: list[float] = []
        for j, b in enumerate(self.behaviors):
            values = b.extra_row()
            row += values if j == self.i else [-1.0] * len(values)
        return row

    @property
    def driver(self) -> Any:
        return self.current.driver

    # -- the episode --------------------------------------------------------------------------------
    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        """The first behavior sets the world; the later ones start where it leaves the robot,
        with the object it drew (``--randomize objects``: one object for the whole task)."""
        out = self.behaviors[0].scene(rng)
        spec = getattr(self.behaviors[0], "spec", None)
        for b in self.behaviors[1:]:
            if spec is not None and getattr(b, "spec", spec) is not spec:
                b.respec(spec)  # type: ignore[attr-defined]
        return out

    @property
    def engine_info(self) -> dict[str, Any]:  # type: ignore[override]
        return self.behaviors[0].engine_info

    @engine_info.setter
    def engine_info(self, info: dict[str, Any]) -> None:
        for b in self.behaviors:
            b.engine_info = info

    def reset(self, obs: Observation) -> None:
        self.i = 0
        self.segments = []
        self._start_tick, self._t0 = 0, obs.t_s
        self.current.reset(obs)

    def control(self, obs: Observation) -> Sequence[float]:
        self._obs = obs
        return self.current.control(obs)

    def next_segment(self, traj: Trajectory) -> bool:
        """The current behavior reached its terminal mode: judge it on its segment of ``traj`` (every
        tick recorded so far) and start the next one if it succeeded. True when a next one runs."""
        j = self._judge_current(traj, truncated=False)
        if j.outcome is not Outcome.SUCCESS or self.i + 1 >= len(self.behaviors):
            return False
        prev = self.current
        self.i += 1
        self._start_tick, self._t0 = len(traj), float(traj.get("t")[-1])
        nxt = self.current
        handover = getattr(nxt, "take_over", None)
        if handover is not None:
            handover(prev)
        nxt.reset(self._obs)
        return True

    def _judge_current(self, traj: Trajectory, truncated: bool) -> Judgement:
        b = self.current
        seg = traj.slice(self._start_tick)
        j = b.judge(seg, b.system.transitions, b.system.predictions, truncated)
        t = seg.get("t")
        self.segments.append(SegmentRecord(
            name=b.name, behavior=b.name, t0_s=float(t[0]) if len(t) else self._t0,
            t1_s=float(t[-1]) if len(t) else self._t0, outcome=j.outcome.value, reason=j.reason,
            metrics=dict(j.metrics), transitions=list(b.system.transitions), predictions=list(b.system.predictions)))
        return j

    def judge(self, traj: Trajectory, transitions: Sequence[TransitionRecord],
              predictions: Sequence[PredictionRecord], truncated: bool) -> Judgement:
        """The task's verdict: the segments' (the running one judged now if not yet), the first that
        did not succeed named, later ones recorded as not reached; metrics prefixed by behavior."""
        if len(self.segments) <= self.i:
            self._judge_current(traj, truncated)
        for b in self.behaviors[len(self.segments):]:
            self.segments.append(SegmentRecord(b.name, b.name, float("nan"), float("nan"), NOT_REACHED,
                                               "not reached", {}, [], []))
        metrics = {f"{s.name}.{k}": v for s in self.segments for k, v in s.metrics.items()}
        bad = next((s for s in self.segments if s.outcome != Outcome.SUCCESS.value), None)
        if bad is None:
            return Judgement(Outcome.SUCCESS, [], metrics)
        reasons = [f"{bad.name}: {bad.reason}"]
        reasons += [f"{s.name}: not reached" for s in self.segments if s.outcome == NOT_REACHED]
        return Judgement(Outcome(bad.outcome), reasons, metrics)

    def params(self) -> dict[str, Any]:
        return {"task": self.name, "behaviors": [b.name for b in self.behaviors],
                **{b.name: b.params() for b in self.behaviors}}
