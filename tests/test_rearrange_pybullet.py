"""Layer 3: the rearrangement cases on pybullet -- the task mount -> push -> dismount in one
world, each segment judged by its own criteria. A trial is ~10 s of simulated time (~15-30 s of
wall time), so every test here is a slow campaign (``pytest -m slow``)."""

from __future__ import annotations

from typing import Any

import pytest

from pedictl.execution.catalog import get_case
from pedictl.execution.runner import TrialSettings, run_trial, trial_seed
from pedictl.records import Outcome, TrialRecord

from campaign_floors import floor_for
from pybullet_helpers import backend  # noqa: F401  (the module's world: a fixture)

CASES = ["rearrange-stool", "rearrange-low-cart"]
#: Task successes of 5 nominal trials asserted: the target, 5/5 each (the stool's was 4/5 until
#: the dismount's PRE put the front hip over the front toes: docs/experiments/rearrange.md).
NOMINAL_FLOOR = {"rearrange-stool": 5, "rearrange-low-cart": 5}
#: A 1.0 m push takes ~16 s of simulated time in all.
MAX_TIME_S = 25.0


def _trial(backend: Any, case: str, i: int = 0, seed: int = 0, **overrides: Any) -> TrialRecord:
    c = get_case(case)
    resolved = c.resolve({k: str(v) for k, v in overrides.items()})
    return run_trial(backend, c.make({k: resolved[k] for k in overrides}), case, i, trial_seed(seed, i),
                     settings=TrialSettings(max_time_s=MAX_TIME_S))


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_five_nominal_at_half_a_metre(backend, case) -> None:
    recs = [_trial(backend, case, i) for i in range(5)]
    n_ok = sum(r.outcome is Outcome.SUCCESS for r in recs)
    assert n_ok >= NOMINAL_FLOOR[case], [r.reason for r in recs]
    assert [r.segments[1].outcome for r in recs] == ["success"] * 5, [r.reason for r in recs]
    for r in recs:
        assert [s.name for s in r.segments] == ["mount", "push", "dismount"]
        assert r.segments[1].t0_s >= r.segments[0].t1_s and r.segments[2].t0_s >= r.segments[1].t1_s
        m = r.metrics
        assert abs(m["push.push_err_m"]) <= 0.05 and m["push.push_turn_max_deg"] <= 10.0
        assert m["push.cage_out_ticks.FL"] == 0 and m["push.cage_out_ticks.FR"] == 0
        if r.outcome is Outcome.SUCCESS:
            assert m["dismount.object_shift_max_m"] < 0.03  # let go where the push stopped it
        assert m["push.push_speed_mps"] > 0.05 and m["push.energy_per_m_Jpm"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_randomized_twenty(backend, case) -> None:
    recs = [_trial(backend, case, i, randomize=True) for i in range(20)]
    n_ok = sum(r.outcome is Outcome.SUCCESS for r in recs)
    assert n_ok >= floor_for(case, 20), [r.reason for r in recs if r.outcome is not Outcome.SUCCESS]
    for r in recs:  # a push that failed leaves the dismount not reached
        if r.segments[1].outcome != "success":
            assert r.segments[2].outcome == "not_reached"


@pytest.mark.slow
@pytest.mark.parametrize("push_m", [0.25, 1.0])
def test_short_and_long_pushes_of_the_low_cart(backend, push_m) -> None:
    recs = [_trial(backend, "rearrange-low-cart", i, **{"push.push_m": push_m}) for i in range(5)]
    assert sum(r.outcome is Outcome.SUCCESS for r in recs) >= 4, [r.reason for r in recs]
    assert all(r.metrics["push.push_goal_m"] == push_m for r in recs)
