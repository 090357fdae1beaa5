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


class _Result:
    def __init__(self, status: str) -> None:
        import types

        self.status, self.iterations, self.solve_time_s = types.SimpleNamespace(value=status), 3, 1e-5


class CountingDriver:
    """A stand-in for a behavior's LegDriver: forces that grow by ``step`` N per tick."""

    def __init__(self, base: float, step: float, status: str) -> None:
        self.base, self.step, self.n = base, step, 0
        self.wrench, self.f, self.contact = (0.0, base, 0.0), [0.0, base, 0.0, base], (True, True)
        self.last = _Result(status)

    def tick(self) -> None:
        self.n += 1
        fz = self.base + self.step * self.n
        self.wrench, self.f = (0.0, fz, 0.0), [0.0, fz, 0.0, fz]


class Driven(Named):
    def __init__(self, name: str, goal_m: float, driver: CountingDriver) -> None:
        super().__init__(name, goal_m)
        self.driver = driver

    def control(self, obs):
        self.driver.tick()
        return super().control(obs)


def test_each_segment_records_its_own_behaviors_driver() -> None:
    first = Driven("first", 0.01, CountingDriver(10.0, 1.0, "optimal"))
    second = Driven("second", 0.05, CountingDriver(-500.0, -1.0, "clipped"))
    rec = run_trial(FakeBackend(), Task("push-twice", [first, second]), "push-twice", 0, 1)
    assert rec.outcome is Outcome.SUCCESS, rec.reason
    t = rec.trajectory.get("t")
    span = t >= rec.segments[1].t0_s
    f_fz, cmd_fz, status = (rec.trajectory.get(c) for c in ("f_fz", "cmd_fz", "qp_status"))
    assert (f_fz[~span] > 0).all() and (f_fz[span] < -500).all()  # the second driver's forces
    assert len(set(f_fz[span].tolist())) == span.sum()  # varying tick by tick, not frozen
    assert (cmd_fz[span] == f_fz[span]).all()
    assert set(status[~span].tolist()) == {2} and set(status[span].tolist()) == {3}  # optimal, clipped
