"""Hybrid dynamical systems H = (J, Gamma, D, F, G, R) of the paper's section 3.1.

* J, the vertices: :class:`Mode` objects, each with its contact label in the ground reaction
  complex, e.g. "(1,1)", and its templates (F: the closed-loop dynamics the mode imposes, as
  the parallel composition of the templates' commands).
* Gamma, the edges: :class:`Transition` objects from one mode to another.
* G, the guards: :class:`controllers.guards.Guard` objects, signed margins of the tick's state;
  an edge fires on the first tick its guard fires (a witness function in Drake's sense).
* R, the reset maps: the physics applies the real reset; where the paper gives one as a
  formula (eqs. 6-7, 14, 17) the edge carries a :class:`controllers.predictions.Prediction`
  that is recorded at the crossing, for the judge to set beside what happened.

Every tick gets one :class:`Tick` context (as dm_control passes ``physics`` into every Task
call): the observation, the sagittal state, the time and the time in mode. Per-mode memory
lives in the guards and templates that own it; they are reset on entry to their mode.

The current mode is stored, never re-derived from the state. The graph is validated when built:
an edge naming an unknown mode, a mode unreachable from the initial one, or a non-terminal mode
with no way out is an error.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from typing import Any, Callable, Sequence

from controllers.commands import Command, merge
from controllers.records import PredictionRecord, TransitionRecord


class HybridGraphError(ValueError):
    """The mode graph is malformed (unknown, unreachable or dead-end mode)."""


@dataclasses.dataclass
class Tick:
    """The per-tick context handed to every guard, template and prediction.

    o: the observation (robots.backend.Observation); s: the sagittal state refreshed from it
    (robots.sagittal.SagittalState); t: time [s]; t_mode: time since entering the current mode
    [s]; landed: (front, rear) pairs whose toes have touched something since entering the
    current mode (contacts chatter on landing: a pair that touched down stays landed)."""

    o: Any = None
    s: Any = None
    t: float = 0.0
    t_mode: float = 0.0
    landed: list[bool] = dataclasses.field(default_factory=lambda: [False, False])


@dataclasses.dataclass
class Mode:
    """A vertex of the graph: name, contact label, templates composed in parallel."""

    name: str
    contact: str
    templates: Sequence[Any] = ()
    terminal: bool = False
    description: str = ""

    def enter(self, k: Tick) -> None:
        for tpl in self.templates:
            reset = getattr(tpl, "reset", None)
            if reset is not None:
                reset(k)

    def command(self, k: Tick) -> Command:
        t = self.templates
        if len(t) == 1:
            return t[0].command(k)
        return merge([tpl.command(k) for tpl in t])


@dataclasses.dataclass
class Transition:
    """An edge src -> dst with its guard and an optional reset-map prediction."""

    src: str
    dst: str
    guard: Any  # controllers.guards.Guard
    prediction: Any = None  # controllers.predictions.Prediction

    @property
    def guard_name(self) -> str:
        return self.guard.name


class Region:
    """Sub-modes of one set of legs, composed in parallel with the body's modes (an orthogonal
    region, as in a statechart): e.g. the front legs' tuck -> over the edge -> descend while the
    body flies A1 and lands in TD1. The body's mode graph does not see it; the template that
    commands those legs enters the region (on its mode's entry) and advances it when it
    computes their targets, so the sub-mode changes exactly where that template looks.

    ``edges``: (src, dst, guard); a switch fires on the guard's tick and may chain within one
    tick (a guard of the new sub-mode is evaluated at once). Each switch is recorded with the
    system's transitions as ``REGION:SRC -> REGION:DST`` and the sub-mode is recorded per tick
    (channel ``region.REGION``, the index into ``phases``)."""

    def __init__(self, name: str, phases: Sequence[str], edges: Sequence[tuple[str, str, Any]]) -> None:
        self.name, self.phases = name, list(phases)
        self.edges: dict[str, list[tuple[str, Any]]] = {ph: [] for ph in self.phases}
        for src, dst, guard in edges:
            if src not in self.edges or dst not in self.edges:
                raise HybridGraphError(f"region {name!r}: edge {src!r} -> {dst!r} names an unknown phase")
            self.edges[src].append((dst, guard))
        self.current = self.phases[0]
        self.sink: list[TransitionRecord] | None = None

    @property
    def index(self) -> int:
        return self.phases.index(self.current)

    def enter(self, k: Tick, phase: str | None = None) -> None:
        """Start at ``phase`` (default: the first), its guards reset."""
        self.current = phase or self.phases[0]
        for _, guard in self.edges[self.current]:
            guard.reset(k)

    def advance(self, k: Tick) -> str:
        """Switch on the first guard of the current sub-mode that fires (chained at most once per
        sub-mode within a tick); returns the sub-mode."""
        for _ in range(len(self.phases)):
            for dst, guard in self.edges[self.current]:
                if guard.fires(k):
                    if self.sink is not None:
                        self.sink.append(TransitionRecord(k.t, f"{self.name}:{self.current}", f"{self.name}:{dst}",
                                                          guard.name, {}))
                    self.enter(k, dst)
                    break
            else:
                break
        return self.current


class HybridSystem:
    """Executes a mode graph one tick at a time and keeps its history (and that of its
    :class:`Region` objects, the sub-modes of legs composed in parallel)."""

    def __init__(
        self,
        modes: Sequence[Mode],
        transitions: Sequence[Transition],
        initial: str,
        snapshot: Callable[[Tick], dict[str, float]] | None = None,
        regions: Sequence[Region] = (),
    ) -> None:
        self.modes = {m.name: m for m in modes}
        if len(self.modes) != len(modes):
            raise HybridGraphError("duplicate mode names")
        if initial not in self.modes:
            raise HybridGraphError(f"initial mode {initial!r} is not a mode")
        self.edges: dict[str, list[Transition]] = {name: [] for name in self.modes}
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
        self._index = {n: i for i, n in enumerate(self.mode_names)}
        self._snapshot = snapshot or (lambda k: {})
        self.regions = list(regions)
        self.tick = Tick()
        self.reset()

    def reset(self) -> None:
        self.current = self.modes[self.initial]
        self.entered_at: float = 0.0
        self.transitions: list[TransitionRecord] = []
        self.predictions: list[PredictionRecord] = []
        self._started = False
        for r in self.regions:
            r.sink = self.transitions
            r.current = r.phases[0]

    @property
    def mode_index(self) -> int:
        return self._index[self.current.name]

    @property
    def done(self) -> bool:
        return self.current.terminal

    def _enter(self, mode: Mode, k: Tick) -> None:
        self.current = mode
        self._edges = self.edges[mode.name]
        self.entered_at = k.t
        k.t_mode = 0.0
        k.landed[0] = k.landed[1] = False
        for e in self.edges[mode.name]:
            e.guard.reset(k)
        mode.enter(k)

    def step(self, o: Any, s: Any, t: float) -> Command:
        """One tick: update the context, evaluate the current mode's guards in order, switch on
        the first that fires, and return the (new) mode's command.

        At most one transition per tick: the state changes only through the physics, so a
        chain of instantaneous switches would be decided on stale data."""
        k = self.tick
        k.o, k.s, k.t = o, s, t
        if not self._started:
            self._started = True
            self._enter(self.current, k)
        k.t_mode = t - self.entered_at
        c = o.toe_contact
        k.landed[0] = k.landed[0] or c[0] or c[2]
        k.landed[1] = k.landed[1] or c[1] or c[3]
        edges = self._edges  # the current mode's, looked up on entry
        for e in edges:
            if e.guard.fires(k):
                state = self._snapshot(k)
                for other in edges:  # what each guard of the mode decided with
                    state.update(other.guard.record(k))
                self.transitions.append(TransitionRecord(t, e.src, e.dst, e.guard_name, state))
                if e.prediction is not None:
                    self.predictions.extend(e.prediction.predict(k))
                self._enter(self.modes[e.dst], k)
                k.landed[0] = c[0] or c[2]
                k.landed[1] = c[1] or c[3]
                break
        return self.current.command(k)

    def describe(self) -> dict[str, Any]:
        """The graph as plain data (recorded with each run)."""
        return {
            "initial": self.initial,
            "modes": {n: {"contact": m.contact, "terminal": m.terminal,
                          "templates": [getattr(t, "name", type(t).__name__) for t in m.templates],
                          "description": m.description}
                      for n, m in self.modes.items()},
            "transitions": [
                {"src": e.src, "dst": e.dst, "guard": e.guard_name,
                 **({"prediction": e.prediction.name} if e.prediction is not None else {})}
                for es in self.edges.values()
                for e in es
            ],
            **({"regions": {r.name: {"phases": r.phases,
                                     "transitions": [{"src": s, "dst": d, "guard": g.name}
                                                     for s, es in r.edges.items() for d, g in es]}
                            for r in self.regions}} if self.regions else {}),
        }
