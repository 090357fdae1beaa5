"""A small fake backend and behavior for engine tests (no physics)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from controllers.behaviors.base import Behavior, Judgement
from controllers.guards import Guard
from controllers.hybrid import HybridSystem, Mode, Transition
from pedictl.records import Outcome
from robots.backend import Backend, BackendError, Observation, Scene, Truth


class FakeBackend(Backend):
    """A point mass on a line: x_dd = mean(tau). ``fail_at`` raises ``fail_with`` (a
    BackendError by default) at that tick."""

    name = "fake"

    def __init__(self, fail_at: int | None = None, fail_with: type[BackendError] = BackendError,
                 **_: object) -> None:
        self.fail_at = fail_at
        self.fail_with = fail_with
        self.obs = Observation()
        self.ticks = 0
        self.closed = False

    def reset(self, scene: Scene) -> Observation:
        self.obs = Observation(x=scene.start_x_m)
        self.tr = Truth()
        self.ticks = 0
        return self.read()

    def read(self) -> Observation:
        self.tr.t_s, self.tr.x, self.tr.xd = self.obs.t_s, self.obs.x, self.obs.xd
        return self.obs

    def truth(self) -> Truth:
        return self.tr

    def apply(self, tau_cmd: Sequence[float]) -> Sequence[float]:
        self._u = sum(tau_cmd) / len(tau_cmd)
        return list(tau_cmd)

    def step(self) -> None:
        self.ticks += 1
        if self.fail_at is not None and self.ticks >= self.fail_at:
            raise self.fail_with("link lost" if self.fail_with is BackendError else "joint-limit trip")
        o = self.obs
        o.xd += self._u * self.control_dt_s
        o.x += o.xd * self.control_dt_s
        o.t_s += self.control_dt_s

    def close(self) -> None:
        self.closed = True


class _PastGoal(Guard):
    name = "past_goal"

    def __init__(self, goal_m: float) -> None:
        super().__init__()
        self.goal_m = goal_m

    def margin(self, k) -> float:
        return k.o.x - self.goal_m


class PushBehavior(Behavior):
    """PUSH until x > goal, then DONE (terminal). Success when the final x exceeds the goal."""

    name = "push"

    def __init__(self, goal_m: float = 0.01, force: float = 1.0) -> None:
        self.goal_m, self.force = goal_m, force
        self.tau = [0.0] * 8
        self.o: Observation | None = None
        self.system = HybridSystem(
            [Mode("PUSH", "(1,1)"), Mode("DONE", "(1,1)", terminal=True)],
            [Transition("PUSH", "DONE", _PastGoal(goal_m))],
            "PUSH",
        )

    def scene(self, rng: np.random.Generator):
        x0 = float(rng.uniform(-0.001, 0.001))
        return Scene(start_x_m=x0), {"start_x_m": x0}

    def reset(self, obs: Observation) -> None:
        self.o = obs
        self.system.reset()

    def control(self, obs: Observation) -> Sequence[float]:
        self.o = obs
        self.system.step(obs, None, obs.t_s)
        self.tau = [self.force if self.system.current.name == "PUSH" else 0.0] * 8
        return self.tau

    def judge(self, traj, transitions, predictions, truncated) -> Judgement:
        if truncated:
            return Judgement(Outcome.TRUNCATED, ["time limit"], {})
        x = traj.get("x")
        ok = x[-1] > self.goal_m
        return Judgement(Outcome.SUCCESS if ok else Outcome.FAILURE, [] if ok else ["short"], {"final_x_m": float(x[-1])})
