"""Layer 2: tasks (behaviors chained in one world) on the fake backend, no physics."""

from __future__ import annotations

from controllers.behaviors.task import NOT_REACHED, Task
from controllers.criteria import Judgement
from pedictl.records import Outcome
from pedictl.execution.runner import run_trial

from fakes import FakeBackend, PushBehavior


class Named(PushBehavior):
    def __init__(self, name: str, goal_m: float, fail: bool = False) -> None:
        super().__init__(goal_m=goal_m)
        self.name, self.fail, self.ticks = name, fail, 0

    def control(self, obs):
        self.ticks += 1
        return super().control(obs)

    def judge(self, traj, transitions, predictions, truncated):
        j = super().judge(traj, transitions, predictions, truncated)
        j.metrics["start_x_m"] = float(traj.get("x")[0])
        if self.fail:
            return Judgement(Outcome.FAILURE, ["pushed the wrong way"], j.metrics)
        return j


def test_a_task_runs_its_behaviors_in_one_world_each_judged_on_its_segment() -> None:
    first, second = Named("first", 0.01), Named("second", 0.05)
    rec = run_trial(FakeBackend(), Task("push-twice", [first, second]), "push-twice", 0, 1)
    assert rec.outcome is Outcome.SUCCESS, rec.reason
    segs = rec.segments
    assert [s.name for s in segs] == ["first", "second"] and all(s.outcome == "success" for s in segs)
    # No reset between them: the second starts where the first ended.
    assert segs[1].t0_s >= segs[0].t1_s
    assert rec.metrics["second.start_x_m"] > 0.01 > rec.metrics["first.start_x_m"]
    assert [t.guard for t in rec.transitions] == ["past_goal", "past_goal"]


def test_a_failed_behavior_stops_the_task_and_the_rest_is_not_reached() -> None:
    first, second = Named("first", 0.01, fail=True), Named("second", 0.05)
    rec = run_trial(FakeBackend(), Task("push-twice", [first, second]), "push-twice", 0, 1)
    assert rec.outcome is Outcome.FAILURE
    assert rec.reason == "first: pushed the wrong way; second: not reached"
    assert [s.outcome for s in rec.segments] == ["failure", NOT_REACHED]
    assert second.ticks == 0  # never run
