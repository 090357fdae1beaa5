"""Layer 1-2: the hybrid engine on hand-made states (no physics)."""

from __future__ import annotations

import pytest

from controllers.commands import Command, CommandConflict, LegPD, Posture, Stance, merge
from controllers.guards import Guard
from controllers.hybrid import HybridGraphError, HybridSystem, Mode, Region, Tick, Transition
from controllers.predictions import Prediction
from controllers.records import PredictionRecord
from robots.backend import Observation


class XAbove(Guard):
    def __init__(self, level: float) -> None:
        super().__init__()
        self.level, self.name = level, f"x_above_{level:g}"

    def margin(self, k) -> float:
        return k.o.x - self.level


class XPlusOne(Prediction):
    name = "R_AB"

    def predict(self, k):
        return [PredictionRecord(self.name, k.t, "x_at_C", "m", k.o.x + 1.0, None)]


class Log:
    """A template that logs the mode it ran in."""

    def __init__(self, name: str, log: list) -> None:
        self.name, self.log, self.resets = name, log, 0

    def reset(self, k) -> None:
        self.resets += 1

    def command(self, k) -> Command:
        self.log.append(self.name)
        return Command()


def _system(log: list):
    modes = [Mode("A", "(1,1)", [Log("A", log)]), Mode("B", "(0,0)", [Log("B", log)]),
             Mode("C", "(1,1)", [Log("C", log)], terminal=True)]
    edges = [Transition("A", "B", XAbove(1.0), XPlusOne()), Transition("B", "C", XAbove(2.0))]
    return HybridSystem(modes, edges, "A", snapshot=lambda k: {"x": k.o.x})


def _step(h, x: float, t: float):
    return h.step(Observation(t_s=t, x=x), None, t)


def test_guards_fire_on_positive_margin_and_record_transitions() -> None:
    log: list = []
    h = _system(log)
    for k, x in enumerate([0.0, 1.0, 1.5, 1.7, 2.5, 2.6]):
        _step(h, x, k * 0.001)
    # x = 1.0 is a zero margin: not yet; 1.5 crosses.
    assert [(tr.src, tr.dst, tr.guard) for tr in h.transitions] == [("A", "B", "x_above_1"), ("B", "C", "x_above_2")]
    assert h.transitions[0].t_s == pytest.approx(0.002) and h.transitions[0].state == {"x": 1.5}
    assert h.done and h.current.name == "C"
    assert log == ["A", "A", "B", "B", "C", "C"]  # the new mode's templates run on the switching tick
    assert [p.predicted for p in h.predictions] == [2.5]


def test_one_transition_per_tick_even_if_the_next_guard_already_holds() -> None:
    h = _system([])
    _step(h, 5.0, 0.0)
    assert h.current.name == "B"
    _step(h, 5.0, 0.001)
    assert h.current.name == "C"


def test_mode_entry_resets_its_templates_and_guards() -> None:
    log: list = []
    h = _system(log)
    tpl_b = h.modes["B"].templates[0]
    _step(h, 5.0, 0.0)
    assert tpl_b.resets == 1
    assert h.tick.t_mode == 0.0


def test_a_region_switches_on_its_guards_chains_within_a_tick_and_is_recorded() -> None:
    """A leg region's sub-modes: entered by its owner, advanced where the owner computes its
    targets; a guard of the new sub-mode is evaluated at once (two switches in one tick), and
    each switch is recorded with the system's transitions as REGION:SRC -> REGION:DST."""
    region = Region("front", ("TUCK", "OVER", "DESCEND"), [("TUCK", "OVER", XAbove(1.0)),
                                                          ("OVER", "DESCEND", XAbove(2.0))])
    h = HybridSystem([Mode("A", "(0,0)", [Log("A", [])], terminal=True)], [], "A", regions=[region])
    k = Tick(o=Observation(x=0.5), t=0.1)
    region.enter(k)
    assert region.advance(k) == "TUCK" and region.index == 0 and h.transitions == []
    k.o.x, k.t = 1.5, 0.2
    assert region.advance(k) == "OVER"
    k.o.x, k.t = 2.5, 0.3
    region.enter(k)  # back to TUCK; both guards hold now: TUCK -> OVER -> DESCEND in one tick
    assert region.advance(k) == "DESCEND" and region.index == 2
    assert [(tr.t_s, tr.src, tr.dst, tr.guard) for tr in h.transitions] == [
        (0.2, "front:TUCK", "front:OVER", "x_above_1"), (0.3, "front:TUCK", "front:OVER", "x_above_1"),
        (0.3, "front:OVER", "front:DESCEND", "x_above_2")]
    assert h.describe()["regions"]["front"]["phases"] == ["TUCK", "OVER", "DESCEND"]
    h.reset()
    assert region.current == "TUCK" and h.transitions == [] and region.sink is h.transitions
    with pytest.raises(HybridGraphError, match="unknown phase"):
        Region("r", ("A",), [("A", "B", XAbove(0.0))])


def test_reset_clears_history() -> None:
    h = _system([])
    _step(h, 5.0, 0.0)
    h.reset()
    assert h.current.name == "A" and not h.transitions and not h.predictions


def test_landed_pairs_latch_within_a_mode() -> None:
    h = _system([])
    o = Observation()
    o.toe_contact[1] = True  # rear left touches
    h.step(o, None, 0.0)
    o.toe_contact[1] = False
    h.step(o, None, 0.001)
    assert h.tick.landed == [False, True]


@pytest.mark.parametrize(
    "modes, edges, initial, message",
    [
        ([Mode("A", "", terminal=True)], [], "Z", "initial mode 'Z'"),
        ([Mode("A", "")], [Transition("A", "Q", XAbove(0))], "A", "unknown mode 'Q'"),
        ([Mode("A", "", terminal=True), Mode("B", "", terminal=True)], [], "A", "unreachable"),
        ([Mode("A", ""), Mode("B", "")], [Transition("A", "B", XAbove(0))], "A", "no outgoing"),
        ([Mode("A", "", terminal=True)], [Transition("A", "A", XAbove(0))], "A", "terminal mode"),
    ],
)
def test_malformed_graphs_are_rejected(modes, edges, initial, message) -> None:
    with pytest.raises(HybridGraphError, match=message):
        HybridSystem(modes, edges, initial)


def test_hop_and_mount_graphs_are_valid_and_described() -> None:
    from pedictl.execution.catalog import get_case

    g = get_case("hop-level").make().system.describe()
    assert g["initial"] == "CROUCH"
    assert {"src": "DSG", "dst": "A", "guard": "G_DSG_A", "prediction": "R_DSG_DSS"} in g["transitions"]
    assert g["modes"]["STAND"]["terminal"] and g["modes"]["DSG"]["templates"] == ["FT"]
    m = get_case("mount-cart").make().system.describe()
    assert m["modes"]["DSS"]["contact"] == "(1,2)" and m["modes"]["DSS"]["templates"] == ["stance_pd", "cage_hold"]
    assert {"src": "DSS", "dst": "HELD", "guard": "grasp_held"} in m["transitions"]


# -- commands: the parallel composition ------------------------------------------------------


def test_merge_joins_a_wrench_and_leg_commands() -> None:
    a = Command(stance=Stance((1.0, 2.0, 3.0), front=False, rear=True))
    b = Command(legs={0: Posture(0.2, 0.1), 2: Posture(0.2, 0.1)})
    c = Command(toe_fx={1: 2.0})
    m = merge([a, b, c])
    assert m.stance is a.stance and set(m.legs) == {0, 2} and m.toe_fx == {1: 2.0}


@pytest.mark.parametrize("cmds", [
    [Command(stance=Stance((0, 0, 0))), Command(stance=Stance((0, 0, 0)))],
    [Command(legs={0: Posture(0.2, 0.0)}), Command(legs={0: LegPD(0.2, 0.0, None)})],
    [Command(stance=Stance((0, 0, 0), front=True, rear=False)), Command(legs={2: Posture(0.2, 0.0)})],
])
def test_merge_refuses_conflicts(cmds) -> None:
    with pytest.raises(CommandConflict):
        merge(cmds)
