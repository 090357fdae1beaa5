"""Behavior ``push``: from the mount's held grasp, move the caged object ``push_m`` along the
robot's heading and stop it there (the rearrangement the paper's mount and dismount serve).

    SETTLE (1,2) --settled--> STEP_A (RL lifted) --step_done--> STEP_B (RR lifted) --step_done--> PUSH (1,2)
    PUSH --stroke_done--> STEP_A;   PUSH --pushed_far--> STOP (1,2) --still / stop_timeout--> HELD
    (each STEP leaves on step_timeout too; every mode but STOP on tipped to HELD, judged)

* PUSH: the cage hold drives the front toes (and the object) along a trapezoidal x ramp (one
  stroke, at most ``stroke_m``, of what is left); its reaction is added to the body's forward
  force, carried by the rear toes (QP bound ``mu``; front 0: vertical). The body follows the
  front toes, from SETTLE's distance to ``toes_ahead_m`` (on its own ramp it outran a lagging
  object), height and pitch held at SETTLE's (CarryStance). It ends once a ramp is over with
  the toes at the goal (cutting a stroke short braked harder than rear friction holds).
* STEP_A / STEP_B: the body held, each rear leg steps to ``rear_ahead_m`` ahead of its hip on a
  three-leg stance: lifted, swung at ``step_clear_m``, lowered (SwingStep).
* Distances are the controller's own: the front toes' travel. A negative ``push_m`` drags the
  object back with the gait mirrored (docs/experiments/rearrange.md: how far it was measured).
  :attr:`Push.obj_x`, handed to the dismount, is the mount's sensed x plus the toes' travel.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np

from controllers.behaviors.base import DeclaredBehavior, MismatchParams, param
from controllers.commands import FRONT_LEGS, pair_mid
from controllers.criteria import (
    Criterion, ModeSequence, ObjectOnWheels, ObjectPushedTo, OnlyToeTipsTouch, ToesInCageThroughout, TrialView,
    UprightThroughout, along_heading, motor_work, peak_torque_frac,
)
from controllers.guards import All, Elapsed, HeldStill, InPhase, Tilted, Timeout, ToesBeyond
from controllers.hybrid import Mode, Tick, Transition
from controllers.templates.carry import CarryStance, SwingStep
from controllers.templates.pregrasp_cage import toe_in_cage
from controllers.templates.ramp import TrapezoidRamp
from controllers.templates.stance import StanceGains
from robots.backend import Scene


@dataclasses.dataclass
class PushParams(MismatchParams):
    """Targets, gains and settings of one push (SI units). The mismatch block is the task's."""

    push_m: float = param(0.5, "targets", "distance along the heading; < 0 drags back [m]", bounds=(-1.5, 1.5))
    stroke_m: float = param(0.12, "settings", "travel per stroke [m]", bounds=(0.02, 0.25))
    speed_mps: float = param(0.2, "targets", "stroke's top speed [m/s]", bounds=(0.01, 0.4))
    accel_mps2: float = param(0.35, "targets", "stroke's acceleration (<= mu x rear load / total mass) [m/s^2]",
                              bounds=(0.05, 2.0))
    goal_tol_m: float = param(0.01, "settings", "stop once the front toes are this close to the goal [m]",
                              bounds=(0.0, 0.05))
    rear_ahead_m: float = param(0.06, "settings", "a stepping rear toe is placed this far ahead of its hip [m]",
                                bounds=(-0.1, 0.15))
    step_clear_m: float = param(0.04, "settings", "swing clearance [m]", bounds=(0.01, 0.1))
    toes_ahead_m: float | None = param(0.175, "settings", "the front toes this far ahead of the body at the end "
                                       "(a nominal mount's, both objects), approached in proportion to the distance "
                                       "pushed (None: as SETTLE found) [m]")
    mu: float = param(0.35, "gains", "QP friction bound at the rear toes (front: 0)", bounds=(0.0, 3.0), lo_open=True)
    f_min_front_n: float = param(10.0, "gains", "front pair's least normal force: keeps the toes in the cage [N]",
                                 bounds=(0.0, 60.0))
    kx: float = param(60.0, "gains", "[1/s^2]")
    dx: float = param(15.0, "gains", "[1/s]")
    kz: float = param(200.0, "gains", "[1/s^2]")
    dz: float = param(30.0, "gains", "[1/s]")
    kphi: float = param(400.0, "gains", "[1/s^2]")
    dphi: float = param(40.0, "gains", "[1/s]")
    hold_kp: float = param(300.0, "gains", "moving cage hold [N/m]")
    hold_kd: float = param(30.0, "gains", "[N*s/m]")
    hold_max_n: float = param(8.0, "gains", "[N]", bounds=(0.0, 30.0))
    settle_s: float = param(0.3, "settings")
    stroke_settle_s: float = param(0.1, "settings", "after a stroke's ramp, before the next step [s]")
    step_timeout_s: float = param(0.8, "settings")
    still_mps: float = param(0.02, "settings", "STOP -> HELD once the body is slower than this [m/s]")
    still_s: float = param(0.5, "settings")
    stop_timeout_s: float = param(2.0, "settings")


class _Plan:
    """What the controller plans with: where the front toes and the body were at the start."""

    def __init__(self) -> None:
        self.obj_x0 = self.toe_x0 = self.toe_x = self.z = self.phi = self.ahead0 = 0.0


class Push(DeclaredBehavior):
    """Push (or drag) a caged caster-wheeled object along the heading and stop it."""

    name = "push"

    def __init__(self, params: PushParams, spec: Any, driver: Any = None) -> None:
        self.spec, self.plan = spec, _Plan()
        self.cage = spec.cage_region()
        self.direction = 1 if params.push_m >= 0.0 else -1
        super().__init__(params, driver)

    @property
    def obj_x(self) -> float:
        """Where the object is now as the controller believes: the sensed x plus the toes' travel [m]."""
        return self.plan.obj_x0 + self.plan.toe_x - self.plan.toe_x0

    def goal_x(self, k: Tick | None = None) -> float:
        """The front toes' goal x [m]."""
        return self.plan.toe_x0 + self.p.push_m

    def stroke(self, k: Tick) -> float:
        """The next stroke's signed length [m]: at most stroke_m of what is left to go."""
        left = self.goal_x() - pair_mid(k.o.toe_pos, front=True)
        return max(-self.p.stroke_m, min(self.p.stroke_m, left))

    def _settle(self, k: Tick) -> None:
        pl, tp = self.plan, k.o.toe_pos
        pl.toe_x0 = pl.toe_x = pair_mid(tp, front=True)
        pl.z, pl.phi, pl.ahead0 = k.s.z, k.s.phi, pl.toe_x0 - k.s.x

    def body_x(self, k: Tick) -> float:
        """The body's x target [m]: behind the front toes by SETTLE's distance, moved toward
        ``toes_ahead_m`` as the push progresses (the dismount's start then varies less)."""
        p, pl = self.p, self.plan
        xf = pair_mid(k.o.toe_pos, front=True)
        if p.toes_ahead_m is None or p.push_m == 0.0:
            return xf - pl.ahead0
        u = min(max((xf - pl.toe_x0) / p.push_m, 0.0), 1.0)
        return xf - (pl.ahead0 + u * (p.toes_ahead_m - pl.ahead0))

    def graph(self):
        p, pl, d = self.p, self.plan, self.direction
        gains = StanceGains(kz=p.kz, dz=p.dz, kx=p.kx, dx=p.dx, kphi=p.kphi, dphi=p.dphi)
        f_min = (p.f_min_front_n, self.driver.f_min_n)

        def carry(length, step: SwingStep | None = None, on_reset=None) -> CarryStance:
            return CarryStance(TrapezoidRamp(length, p.speed_mps, p.accel_mps2), gains, lambda k: pl.z,
                               lambda k: pl.phi, p.mu, p.hold_kp, p.hold_kd, p.hold_max_n, f_min, step,
                               x_ref=self.body_x, on_reset=on_reset)

        hold, settle, push = carry(lambda k: 0.0), carry(lambda k: 0.0, on_reset=self._settle), carry(self.stroke)
        step_a, step_b = (SwingStep(li, p.rear_ahead_m, p.step_clear_m, direction=d) for li in (1, 3))
        self.regions = (step_a.region, step_b.region)
        tipped = Tilted(0.3, 0.5, "tipped")  # the upright criterion's limits: end, to be judged
        modes = [
            Mode("SETTLE", "(1,2)", [settle], description="hold the grasp; take the height, pitch and toes' start"),
            Mode("STEP_A", "(1,2)", [carry(lambda k: 0.0, step_a)], description="RL steps (three-leg stance)"),
            Mode("STEP_B", "(1,2)", [carry(lambda k: 0.0, step_b)], description="RR steps (three-leg stance)"),
            Mode("PUSH", "(1,2)", [push], description="one stroke: body on a trapezoidal ramp, cage hold moving"),
            Mode("STOP", "(1,2)", [hold], description="hold the body and the object still"),
            Mode("HELD", "(1,2)", [hold], terminal=True, description="object held at its new place"),
        ]
        edges = [
            Transition("SETTLE", "STEP_A", Timeout(p.settle_s, "settled")),
            Transition("STEP_A", "STEP_B", InPhase(step_a.region, "DOWN", "step_done")),
            Transition("STEP_A", "STEP_B", Timeout(p.step_timeout_s, "step_timeout")),
            Transition("STEP_B", "PUSH", InPhase(step_b.region, "DOWN", "step_done")),
            Transition("STEP_B", "PUSH", Timeout(p.step_timeout_s, "step_timeout")),
            Transition("PUSH", "STOP", All(Elapsed(lambda k: push.ramp.duration()), ToesBeyond(
                FRONT_LEGS, 0, lambda k: self.goal_x() - d * p.goal_tol_m, direction=d), name="pushed_far")),
            Transition("PUSH", "STEP_A", Elapsed(lambda k: push.ramp.duration() + p.stroke_settle_s, "stroke_done")),
            Transition("STOP", "HELD", HeldStill(p.still_s, p.still_mps, name="still")),
            Transition("STOP", "HELD", Timeout(p.stop_timeout_s, "stop_timeout")),
        ] + [Transition(m, "HELD", tipped) for m in ("SETTLE", "STEP_A", "STEP_B", "PUSH")]
        return modes, edges, "SETTLE"

    def criteria(self) -> Sequence[Criterion]:
        cage = self.cage
        return [ObjectPushedTo(self.p.push_m), ObjectOnWheels(), ToesInCageThroughout(lambda t, o: toe_in_cage(t, o, cage)),
                OnlyToeTipsTouch(), UprightThroughout(), ModeSequence(["PUSH", "STOP", "HELD"])]

    def observe(self, v: TrialView) -> None:
        """The push's speed (object displacement over PUSH's first entry to STOP) [m/s], its cost
        (motor work per metre moved) [J/m], the peak torque over the cap, the strokes taken."""
        along, _, _ = along_heading(v)
        t0, t1 = v.transition(dst="PUSH"), v.transition(dst="STOP")
        if t0 is not None and t1 is not None and t1.t_s > t0.t_s:
            i0, i1 = v.tick_of(t0.t_s), v.tick_of(t1.t_s)
            v.metrics["push_speed_mps"] = float((along[i1] - along[i0]) / (v.t[i1] - v.t[i0]))
        work = motor_work(v)
        v.metrics["motor_work_J"] = work
        if abs(along[-1]) > 1e-3:
            v.metrics["energy_per_m_Jpm"] = work / abs(float(along[-1]))
        v.metrics["peak_torque_frac"] = peak_torque_frac(v.traj)
        v.metrics["strokes"] = float(sum(1 for tr in v.transitions if tr.dst == "PUSH"))
        v.metrics["segment_s"] = float(v.t[-1] - v.t[0])

    def control(self, obs: Any) -> Sequence[float]:
        self.plan.toe_x = 0.5 * (obs.toe_pos[0][0] + obs.toe_pos[2][0])
        return super().control(obs)

    def take_over(self, prev: Any) -> None:
        """Start from the behavior before (a mount): its sensed object placement."""
        self.plan.obj_x0 = float(getattr(prev, "obj_x", self.plan.obj_x0))

    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        raise NotImplementedError("a push starts from a mount's held grasp: run it in a task (mount -> push)")

    def params(self) -> dict[str, Any]:
        return {**super().params(), "object": self.spec.to_dict(), "direction": self.direction}


__all__ = ["Push", "PushParams"]
