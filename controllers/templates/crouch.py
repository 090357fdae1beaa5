"""A crouch ramped in stance, with the rear toes stepped to their places on the way (the
dismount's PRE, a departure from the paper's Fig. 4: the push needs a crouch to start from and
the mount may have left a rear toe far from where the push wants it), and the rule that picks
that crouch for a push back off an object held by the front toes (:class:`CrouchBehindToes`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

from controllers.commands import REAR_LEGS, Command, Posture, Stance, pair_mid
from controllers.hybrid import Tick
from controllers.templates.aim import clamp
from controllers.templates.stance import StanceGains, stance_wrench
from robots.minitaur import constants as C


@dataclasses.dataclass(frozen=True)
class RearStep:
    """How a rear toe steps to its place on a three-leg stance: a toe further than ``tol_m``
    [m] from it steps, the farther first, the first ``t0_s`` [s] into the mode; it is held
    ``up_m`` shorter for ``lift_s``, then put down (2 cm longer than the place needs); a step
    ends at touchdown after the lift or after ``max_s``, and the next starts 0.03 s later."""

    tol_m: float
    t0_s: float
    lift_s: float
    max_s: float
    up_m: float


@dataclasses.dataclass(frozen=True)
class CrouchBehindToes:
    """:class:`RampedCrouch`'s targets, chosen on entry from where the toes stand: the body
    lowered ``drop_m`` [m] and moved so that the front hip is ``hip_ahead_m`` [m] ahead of the
    front toes (< 0: behind; x = x_f + ahead - d cos(phi), the pitch held) -- but the rear toes
    no more than ``rear_ahead_max_m`` [m] ahead of the rear hip (a mount that landed its rear
    toes far forward would have them under the body, pushing it nose-up). Each rear toe's place:
    ``rear_toe_ahead_m`` [m] ahead of the rear hip at the crouch."""

    drop_m: float
    hip_ahead_m: float
    rear_ahead_max_m: float
    rear_toe_ahead_m: float

    def __call__(self, k: Tick) -> tuple[float, float, float]:
        """Body (x*, z*) [m] and the rear toes' place x [m]."""
        tp = k.o.toe_pos
        xf, xr = pair_mid(tp, front=True), pair_mid(tp, front=False)
        dc = C.HIP_X_M * math.cos(k.s.phi)
        x_pre = max(xf + self.hip_ahead_m - dc, xr - self.rear_ahead_max_m + dc)
        return x_pre, k.s.z - self.drop_m, x_pre - dc + self.rear_toe_ahead_m


class RampedCrouch:
    """Both pairs in stance, the body's (x, z) ramped over ``ramp_s`` [s] from where it is on
    entry to the (x*, z*) that ``targets(k)`` chooses on entry, the pitch held at its entry
    value; the front toes push straight down (friction bound 0, no yaw shift on them), the
    rear ones at bound ``mu``. ``targets`` also gives each rear toe's place x [m] at the crouch:
    a rear toe further than ``step.tol_m`` from it steps there (:class:`RearStep`), one leg at
    a time, its partner carrying the pair."""

    name = "pre_crouch"

    def __init__(self, targets: Callable[[Tick], tuple[float, float, float]], ramp_s: float,
                 gains: StanceGains, mu: float, step: RearStep) -> None:
        self.targets, self.ramp_s, self.gains, self.mu, self.step = targets, ramp_s, gains, mu, step
        self.x0 = self.z0 = self.phi0 = self.t0 = 0.0
        self.x_t = self.z_t = 0.0
        self.steps: list[int] = []
        self.step_t0 = 0.0
        self.x_toe = 0.0

    def reset(self, k: Tick) -> None:
        self.x0, self.z0, self.phi0, self.t0 = k.s.x, k.s.z, k.s.phi, k.t
        self.x_t, self.z_t, self.x_toe = self.targets(k)
        tp = k.o.toe_pos
        errs = [(abs(tp[li][0] - self.x_toe), li) for li in REAR_LEGS]
        self.steps = [li for e, li in sorted(errs, reverse=True) if e > self.step.tol_m]
        self.step_t0 = k.t + self.step.t0_s

    def _step(self, k: Tick) -> tuple[tuple[int, ...], dict]:
        """The stepping leg (if any) and its posture command; advances the step sequence."""
        st = self.step
        while self.steps:
            li = self.steps[0]
            ts = k.t - self.step_t0
            if ts < 0.0:
                return (), {}
            down = ts >= st.lift_s
            if (down and ts >= st.lift_s + 0.005 and k.o.toe_contact[li]) or ts >= st.max_s:
                self.steps.pop(0)
                self.step_t0 = k.t + 0.03  # the next one after a short settle
                continue
            hx, hz = k.s.hip(False)
            dx, dz = self.x_toe - hx, hz - 0.0
            r, th = math.hypot(dx, dz), math.atan2(dx, dz)
            r_cmd = r + 0.02 if down else r - st.up_m
            return (li,), {li: Posture(r_cmd, th)}
        return (), {}

    def command(self, k: Tick) -> Command:
        a = clamp((k.t - self.t0) / self.ramp_s, 0.0, 1.0) if self.ramp_s > 0 else 1.0
        x_t = self.x0 + a * (self.x_t - self.x0)
        z_t = self.z0 + a * (self.z_t - self.z0)
        w = stance_wrench(k.s, self.gains, z_t, self.phi0, x_t)
        lifted, legs = self._step(k)
        if lifted:
            return Command(stance=Stance(w, True, True, mu=(0.0, self.mu), yaw_pairs=(False, False), lifted=lifted),
                           legs=legs)
        return Command(stance=Stance(w, True, True, mu=(0.0, self.mu), yaw_pairs=(False, True)))


__all__ = ["CrouchBehindToes", "RampedCrouch", "RearStep"]
