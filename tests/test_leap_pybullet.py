"""Layer 3: the leap onto the low box on pybullet, judged by the real criteria."""

from __future__ import annotations

import pytest

from pedictl.catalog import get_case
from pedictl.records import Outcome
from pedictl.runner import run_trial, trial_seed
from robots.minitaur.pybullet_backend import PybulletBackend


@pytest.fixture(scope="module")
def backend():
    b = PybulletBackend()
    yield b
    b.close()


def _trial(backend, case: str, i: int = 0, seed: int = 0, **overrides):
    return run_trial(backend, get_case(case).make(overrides), case, i, trial_seed(seed, i))


def test_low_box_leap_lands_on_the_ledge_through_the_papers_modes(backend) -> None:
    rec = _trial(backend, "leap-low-box")
    assert rec.outcome is Outcome.SUCCESS, rec.reason
    visited = [rec.transitions[0].src] + [t.dst for t in rec.transitions]
    assert visited[:4] == ["CROUCH", "DSG", "SSG", "A1"] and "DSS" in visited and visited[-1] == "STAND"
    guards = {t.src: t.guard for t in rec.transitions}
    # What this model does (see docs/behaviors.md, Leap): DSG ends on the front stroke, not on
    # guard (15); SSG ends on the rear toes leaving, not on guard (16); DSS ends on guard (5).
    assert guards["DSG"] == "front_stroke_end" and guards["SSG"] == "rear_liftoff"
    assert guards["DSS"] == "G_DSS_A2"
    m = rec.metrics
    assert m["liftoff_in_basin"] == 1.0 and m["mode_sequence_ok"] == 1.0
    assert 0.0 <= m["saturation_frac.DSS"] <= 1.0 and "saturation_frac.DSG" in m
    eq17 = [p for p in rec.predictions if p.name == "R_DSS_DSL"]
    assert {p.quantity for p in eq17} == {"touchdown_t_rear", "touchdown_t_front"}
    assert all(p.actual is not None for p in eq17)
    assert rec.params["departures"] and rec.params["L"]["L1"] == pytest.approx(0.22)


@pytest.mark.slow
def test_low_box_campaign_five_of_five(backend) -> None:
    """Measured: 5/5 with run seed 0 and 5/5 with seed 1 (nominal world, no --randomize)."""
    outcomes = [_trial(backend, "leap-low-box", i).outcome for i in range(5)]
    assert outcomes.count(Outcome.SUCCESS) == 5
