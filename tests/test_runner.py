"""Layer 2: the runner and the campaign against a fake backend (no physics)."""

from __future__ import annotations

import numpy as np
import pytest

from pedictl.execution import backends
from pedictl.execution import catalog
from pedictl.execution.campaign import run_campaign
from pedictl.records import Outcome, RunStatus
from pedictl.execution.runner import TrialSettings, run_trial, trial_seed
from pedictl.store.writer import Store
from fakes import FakeBackend, PushBehavior


def test_trial_terminates_and_is_judged() -> None:
    rec = run_trial(FakeBackend(), PushBehavior(), "push", 0, 11, TrialSettings(max_time_s=2.0))
    assert rec.outcome is Outcome.SUCCESS
    assert [t.guard for t in rec.transitions] == ["past_goal"]
    n = len(rec.trajectory)
    assert 100 < n < 2000  # x = t^2/2 with a = 1 reaches 1 cm at ~0.14 s
    assert rec.trajectory.get("mode")[-1] == 1
    assert rec.metrics["final_x_m"] > 0.01
    assert rec.metrics["tick_p99_us"] > 0


def test_time_limit_truncates() -> None:
    rec = run_trial(FakeBackend(), PushBehavior(goal_m=10.0), "push", 0, 1, TrialSettings(max_time_s=0.05))
    assert rec.outcome is Outcome.TRUNCATED
    assert len(rec.trajectory) == 51


def test_backend_failure_is_an_error_outcome_not_an_exception() -> None:
    rec = run_trial(FakeBackend(fail_at=30), PushBehavior(), "push", 0, 1)
    assert rec.outcome is Outcome.ERROR
    assert "link lost" in rec.reason
    assert len(rec.trajectory) == 30  # what was recorded before the failure is kept


def test_trial_seeds_are_reproducible_and_distinct() -> None:
    assert trial_seed(5, 3) == trial_seed(5, 3)
    seeds = {trial_seed(5, i) for i in range(100)} | {trial_seed(6, i) for i in range(100)}
    assert len(seeds) == 200
    a = run_trial(FakeBackend(), PushBehavior(), "push", 0, trial_seed(5, 0))
    b = run_trial(FakeBackend(), PushBehavior(), "push", 0, trial_seed(5, 0))
    assert np.array_equal(a.trajectory.get("x"), b.trajectory.get("x"))
    assert a.params["draws"] == b.params["draws"]


@pytest.fixture
def fake_world(monkeypatch):
    monkeypatch.setitem(backends.BACKENDS, "fake", lambda **kw: FakeBackend())
    case = catalog.Case("push", "fake push", lambda overrides=None: PushBehavior(**(overrides or {})), {"goal_m": 0.01})
    monkeypatch.setitem(catalog.CASES, "push", case)


def test_campaign_commits_every_trial(tmp_path, fake_world) -> None:
    store = Store.open(tmp_path / "t.db")
    res = run_campaign(store, "push", 3, 9, backend_name="fake", command="pedictl run push")
    assert res.status is RunStatus.COMPLETED and res.counts()["success"] == 3
    rows = store.list_trials(run_id=res.run_id)
    assert [r.idx for r in rows] == [0, 1, 2]
    assert store.get_run(res.run_id).status == RunStatus.COMPLETED.value
    store.close()


def test_interrupt_keeps_finished_trials_and_marks_the_run(tmp_path, fake_world, monkeypatch) -> None:
    import pedictl.execution.campaign as campaign

    real = campaign.run_trial
    calls = {"n": 0}

    def flaky(*a, **kw):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*a, **kw)

    monkeypatch.setattr(campaign, "run_trial", flaky)
    store = Store.open(tmp_path / "t.db")
    with pytest.raises(KeyboardInterrupt):
        run_campaign(store, "push", 5, 9, backend_name="fake")
    runs = store.list_runs()
    assert runs[-1].status == RunStatus.INTERRUPTED.value
    assert len(store.list_trials(run_id=runs[-1].id)) == 2
    store.close()


def test_an_operator_stop_truncates_the_trial() -> None:
    from robots.backend import OperatorStop

    class Stopping(FakeBackend):
        def step(self) -> None:
            super().step()
            if self.ticks == 10:
                raise OperatorStop("e-stop pressed")

    rec = run_trial(Stopping(), PushBehavior(goal_m=10.0), "push", 0, 1)
    assert rec.outcome is Outcome.TRUNCATED and "e-stop" in rec.reason


def test_a_safety_stop_by_the_robot_is_a_failure_judged_on_what_was_recorded() -> None:
    """The robot's limits tripped by the behavior's own motion (not a lost link): a failure of
    the behavior, with the stop named first in the reason, not a harness error."""
    from robots.backend import SafetyStop

    rec = run_trial(FakeBackend(fail_at=30, fail_with=SafetyStop), PushBehavior(), "push", 0, 1)
    assert rec.outcome is Outcome.FAILURE
    assert rec.reason.startswith("robot safety stop: joint-limit trip")
    assert rec.trajectory is not None and len(rec.trajectory) == 30
