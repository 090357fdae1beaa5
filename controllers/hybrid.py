"""Hybrid dynamical systems H = (J, Gamma, D, F, G, R) of the paper's section 3.1.

* J, the vertices: named :class:`Mode` objects, each with its controller (F, the closed-loop
  dynamics it imposes) and its contact label in the ground reaction complex, e.g. "(1,1)".
* Gamma, the edges: :class:`Transition` objects from one mode to another.
* G, the guards: named functions of the tick's state returning a signed margin; the edge
  fires on the first tick its margin is > 0 (a witness function in Drake's sense).
* R, the reset maps: the physics applies the real reset; where the paper gives one as a
  formula (eqs. 6-7, 14, 17) the edge carries a ``predict`` function that records the
  paper's prediction at the crossing, so the runner can store it beside what happened.

The current mode is stored, never re-derived from the state. The graph is validated when
built: an edge naming an unknown mode, a mode unreachable from the initial one, or a
non-terminal mode with no way out is an error.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from typing import Any, Callable, Generic, Sequence, TypeVar

from controllers.records import PredictionRecord, TransitionRecord

S = TypeVar("S")  # the per-tick state object the guards and controllers read


class HybridGraphError(ValueError):
    """The mode graph is malformed (unknown, unreachable or dead-end mode)."""


@dataclasses.dataclass
class Mode(Generic[S]):
    """A vertex of the graph: its name, contact label, controller and optional entry hook."""

    name: str
    contact: str
    controller: Callable[[S], None]
    on_enter: Callable[[S], None] | None = None
    terminal: bool = False
    description: str = ""


@dataclasses.dataclass
class Transition(Generic[S]):
    """An edge src -> dst with its guard (margin > 0 fires) and an optional reset prediction."""

    src: str
    dst: str
    guard_name: str
    guard: Callable[[S], float]
    predict: Callable[[S], Sequence[PredictionRecord]] | None = None


class HybridSystem(Generic[S]):
    """Executes a mode graph one tick at a time and keeps its history."""

    def __init__(
        self,
        modes: Sequence[Mode[S]],
        transitions: Sequence[Transition[S]],
        initial: str,
        snapshot: Callable[[S], dict[str, float]] | None = None,
        clock: Callable[[S], float] | None = None,
    ) -> None:
        self.modes = {m.name: m for m in modes}
        if len(self.modes) != len(modes):
            raise HybridGraphError("duplicate mode names")
        if initial not in self.modes:
            raise HybridGraphError(f"initial mode {initial!r} is not a mode")
        self.edges: dict[str, list[Transition[S]]] = {name: [] for name in self.modes}
        for e in transitions:
            for end in (e.src, e.dst):
                if end not in self.modes:
                    raise HybridGraphError(f"transition {e.guard_name!r} names unknown mode {end!r}")
            if self.modes[e.src].terminal:
                raise HybridGraphError(f"terminal mode {e.src!r} cannot have outgoing transitions")
            self.edges[e.src].append(e)
        reachable = {initial}
        todo = deque([initial])
        while todo:
            for e in self.edges[todo.popleft()]:
                if e.dst not in reachable:
                    reachable.add(e.dst)
                    todo.append(e.dst)
        unreachable = sorted(set(self.modes) - reachable)
        if unreachable:
            raise HybridGraphError(f"modes unreachable from {initial!r}: {', '.join(unreachable)}")
        for name, m in self.modes.items():
            if not m.terminal and not self.edges[name]:
                raise HybridGraphError(f"non-terminal mode {name!r} has no outgoing transition")
        self.initial = initial
        self.mode_names = list(self.modes)  # stable index for recording
        self._snapshot = snapshot or (lambda s: {})
        self._clock = clock or (lambda s: float(getattr(s, "t", 0.0)))
        self.reset()

    def reset(self) -> None:
        self.current = self.modes[self.initial]
        self.entered_at: float = 0.0
        self.transitions: list[TransitionRecord] = []
        self.predictions: list[PredictionRecord] = []
        self._started = False

    @property
    def mode_index(self) -> int:
        return self.mode_names.index(self.current.name)

    @property
    def done(self) -> bool:
        return self.current.terminal

    def step(self, s: S) -> TransitionRecord | None:
        """Evaluate the current mode's guards, switch if one fires, run the mode's controller.

        At most one transition per tick: the state changes only through the physics, so a
        chain of instantaneous switches would be decided on stale data.
        """
        fired: TransitionRecord | None = None
        if not self._started:
            self._started = True
            self.entered_at = self._clock(s)
            if self.current.on_enter:
                self.current.on_enter(s)
        for e in self.edges[self.current.name]:
            if e.guard(s) > 0.0:
                t = self._clock(s)
                fired = TransitionRecord(t, e.src, e.dst, e.guard_name, self._snapshot(s))
                self.transitions.append(fired)
                if e.predict is not None:
                    self.predictions.extend(e.predict(s))
                self.current = self.modes[e.dst]
                self.entered_at = t
                if self.current.on_enter:
                    self.current.on_enter(s)
                break
        self.current.controller(s)
        return fired

    def time_in_mode(self, s: S) -> float:
        return self._clock(s) - self.entered_at

    def describe(self) -> dict[str, Any]:
        """The graph as plain data (recorded with each run)."""
        return {
            "initial": self.initial,
            "modes": {n: {"contact": m.contact, "terminal": m.terminal} for n, m in self.modes.items()},
            "transitions": [
                {"src": e.src, "dst": e.dst, "guard": e.guard_name}
                for es in self.edges.values()
                for e in es
            ],
        }
