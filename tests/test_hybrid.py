"""Layer 1-2: the hybrid engine on hand-made states (no physics)."""

from __future__ import annotations

import dataclasses

import pytest

from controllers.hybrid import HybridGraphError, HybridSystem, Mode, Transition
from pedictl.records import PredictionRecord


@dataclasses.dataclass
class S:
    t: float = 0.0
    x: float = 0.0
    log: list = dataclasses.field(default_factory=list)


def _ctl(name):
    return lambda s: s.log.append(name)


def _system(**kw):
    modes = [Mode("A", "(1,1)", _ctl("A")), Mode("B", "(0,0)", _ctl("B")), Mode("C", "(1,1)", _ctl("C"), terminal=True)]
    edges = [
        Transition("A", "B", "x_above_1", lambda s: s.x - 1.0,
                   predict=lambda s: [PredictionRecord("R_AB", s.t, "x_at_C", "m", s.x + 1.0, None)]),
        Transition("B", "C", "x_above_2", lambda s: s.x - 2.0),
    ]
    return HybridSystem(modes, edges, "A", snapshot=lambda s: {"x": s.x}, clock=lambda s: s.t, **kw)


def test_guards_fire_on_positive_margin_and_record_transitions() -> None:
    h, s = _system(), S()
    for k, x in enumerate([0.0, 1.0, 1.5, 1.7, 2.5, 2.6]):
        s.t, s.x = k * 0.001, x
        h.step(s)
    # x = 1.0 is a zero margin: not yet; 1.5 crosses.
    assert [(tr.src, tr.dst, tr.guard) for tr in h.transitions] == [("A", "B", "x_above_1"), ("B", "C", "x_above_2")]
    assert h.transitions[0].t_s == pytest.approx(0.002) and h.transitions[0].state == {"x": 1.5}
    assert h.done and h.current.name == "C"
    assert s.log == ["A", "A", "B", "B", "C", "C"]  # the new mode's controller runs on the switching tick
    assert [p.predicted for p in h.predictions] == [2.5]


def test_one_transition_per_tick_even_if_the_next_guard_already_holds() -> None:
    h, s = _system(), S(x=5.0)
    h.step(s)
    assert h.current.name == "B"
    h.step(s)
    assert h.current.name == "C"


def test_reset_clears_history() -> None:
    h, s = _system(), S(x=5.0)
    h.step(s)
    h.reset()
    assert h.current.name == "A" and not h.transitions and not h.predictions


@pytest.mark.parametrize(
    "modes, edges, initial, message",
    [
        ([Mode("A", "", _ctl("A"), terminal=True)], [], "Z", "initial mode 'Z'"),
        ([Mode("A", "", _ctl("A"))], [Transition("A", "Q", "g", lambda s: 1.0)], "A", "unknown mode 'Q'"),
        ([Mode("A", "", _ctl("A"), terminal=True), Mode("B", "", _ctl("B"), terminal=True)], [], "A", "unreachable"),
        ([Mode("A", "", _ctl("A")), Mode("B", "", _ctl("B"))], [Transition("A", "B", "g", lambda s: 1.0)], "A", "no outgoing"),
        ([Mode("A", "", _ctl("A"), terminal=True)], [Transition("A", "A", "g", lambda s: 1.0)], "A", "terminal mode"),
    ],
)
def test_malformed_graphs_are_rejected(modes, edges, initial, message) -> None:
    with pytest.raises(HybridGraphError, match=message):
        HybridSystem(modes, edges, initial)


def test_hop_graph_is_valid_and_described() -> None:
    from pedictl.catalog import get_case

    g = get_case("hop-level").make().system.describe()
    assert g["initial"] == "CROUCH"
    assert {"src": "DSG", "dst": "A", "guard": "G_DSG_A"} in g["transitions"]
    assert g["modes"]["STAND"]["terminal"]
