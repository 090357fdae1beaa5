"""Carrying a caster-wheeled object held in the pre-grasp cage: the body on a ramp in stance,
the front toes' cage hold moving with it, and the rear legs stepping one at a time.

:class:`CarryStance` is the stance template of a push: both pairs in stance, the front toes'
ground reaction vertical (QP friction bound 0: casters resist nothing horizontally, so the
front toes cannot brace on the object) and the rear toes carrying the horizontal force; the
body servoed to a :class:`controllers.templates.ramp.TrapezoidRamp` x target (with its
velocity and acceleration fed forward) at a held height and pitch. The PGC cage hold moves
with the ramp: a fore-aft P-D on each front toe's world x toward where it was at the mode's
entry plus the ramp's offset (the toes are stuck to the object, so this drives the object),
added at the toes after the QP; its reaction on the body is added to the body's requested
forward force, so that the rear toes supply it.

:class:`SwingStep` is a three-leg-stance step of one rear leg (the partner carries the pair,
the front pair shifts its load against the roll: ``Stance.lifted``), in three sub-modes of a
:class:`controllers.hybrid.Region`: LIFT in place to a clearance, SWING at that clearance to
a foothold a set distance ahead of the hip, LOWER onto it, then DOWN. A swing in one posture
change drags the toe along the ground and slips it (the prototype study: 9-30 cm at friction
0.42-0.44); lifting first does not.
"""

from __future__ import annotations

import math
from typing import Callable

from controllers.commands import FRONT_LEGS, Command, Posture, Stance
from controllers.guards import Elapsed, LegTouchdown, ToesBeyond
from controllers.hybrid import Region, Tick
from controllers.templates.ramp import TrapezoidRamp
from controllers.templates.stance import StanceGains, pitch_moment
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2


class SwingStep:
    """One rear leg ``leg`` steps: its foothold, chosen on :meth:`reset`, is ``ahead_m`` [m]
    ahead of its hip along ``direction`` (+1 forward, -1 back) at the ground height the toe left
    from; it rises ``clear_m`` [m] (LIFT, at most ``lift_s`` [s]), swings there at that height
    (SWING, at most ``swing_s``), and is put down (LOWER, at least 10 ms, at most ``lower_s``)
    2 cm below the foothold so that it presses; DOWN once it touches. The leg follows each
    sub-mode's toe point by the driver's joint-space posture hold."""

    def __init__(self, leg: int, ahead_m: float, clear_m: float, lift_s: float = 0.15, swing_s: float = 0.3,
                 lower_s: float = 0.2, direction: int = 1) -> None:
        if C.LEG_IS_FRONT[leg]:
            raise ValueError("a swing step is for a rear leg (the front toes hold the object)")
        self.leg, self.ahead_m, self.clear_m, self.direction = leg, ahead_m, clear_m, direction
        self.x_toe0 = self.z_toe0 = self.x_place = 0.0
        a = C.LEG_ABBREV[leg]
        self.region = Region(f"step_{a}", ("LIFT", "SWING", "LOWER", "DOWN"), [
            ("LIFT", "SWING", ToesBeyond((leg,), 2, lambda k: self.z_toe0 + self.clear_m - 0.01, name="lifted")),
            ("LIFT", "SWING", Elapsed(lift_s, "lift_timeout")),
            ("SWING", "LOWER", ToesBeyond((leg,), 0, lambda k: self.x_place - 0.01 * self.direction,
                                          direction=self.direction, name="over_foothold")),
            ("SWING", "LOWER", Elapsed(swing_s, "swing_timeout")),
            ("LOWER", "DOWN", LegTouchdown(leg, after_s=0.01, name="put_down")),
            ("LOWER", "DOWN", Elapsed(lower_s, "lower_timeout")),
        ])

    def reset(self, k: Tick) -> None:
        toe = k.o.toe_pos[self.leg]
        self.x_toe0, self.z_toe0 = toe[0], toe[2]
        self.x_place = k.s.hip(False)[0] + self.direction * self.ahead_m
        self.region.enter(k)

    def point(self, k: Tick) -> tuple[float, float]:
        """The toe's world target (x, z) [m] in the current sub-mode (advancing it first)."""
        ph = self.region.advance(k)
        if ph == "LIFT":
            return self.x_toe0, self.z_toe0 + self.clear_m
        if ph == "SWING":
            return self.x_place, self.z_toe0 + self.clear_m
        return self.x_place, self.z_toe0 - 0.02

    def posture(self, k: Tick) -> Posture:
        """The leg's posture (extension [m], world angle [rad]) reaching :meth:`point`."""
        tx, tz = self.point(k)
        hx, hz = k.s.hip(False)
        dx, dz = tx - hx, hz - tz
        return Posture(math.hypot(dx, dz), math.atan2(dx, dz))


class CarryStance:
    """Both pairs in stance carrying a caged object (see the module docstring): body x on
    ``ramp`` (or at ``x_ref(k)`` [m], e.g. a set distance behind the front toes, the ramp's
    velocity and acceleration fed forward: the body then follows the object, however it lags
    the ramp), height ``z(k)`` [m] and pitch ``phi(k)`` [rad] held; F_x = m (k_x (x* - x) +
    d_x (v* - xd) + a*) + the cage hold's push, F_z = m (g + k_z (z* - z) - d_z zd), the pitch
    P-D; QP friction bounds (0, ``mu``), minimum normal forces ``f_min`` (front, rear) [N]. The cage
    hold: per front toe f = clip(kp (x0 + s* - x) + kd (v* - xd_toe), +-``hold_max_n``) on the
    object [N/m, N*s/m, N]. With ``step`` a rear leg steps meanwhile (three-leg stance).
    ``on_reset`` runs first on the mode's entry."""

    name = "carry_stance"

    def __init__(self, ramp: TrapezoidRamp, gains: StanceGains, z: Callable[[Tick], float],
                 phi: Callable[[Tick], float], mu: float, hold_kp: float, hold_kd: float, hold_max_n: float,
                 f_min: tuple[float, float] | None = None, step: SwingStep | None = None,
                 x_ref: Callable[[Tick], float] | None = None, on_reset: Callable[[Tick], None] | None = None) -> None:
        self.ramp, self.gains, self.z, self.phi, self.mu = ramp, gains, z, phi, mu
        self.x_ref, self.on_reset = x_ref, on_reset
        self.hold_kp, self.hold_kd, self.hold_max_n = hold_kp, hold_kd, hold_max_n
        self.f_min = f_min
        self.step = step
        self._x0: dict[int, float] = {}
        self._prev: dict[int, float] = {}
        self._t: float | None = None
        self.push_n = 0.0  # the cage hold's total push on the object this tick [N]

    def reset(self, k: Tick) -> None:
        if self.on_reset is not None:  # first: the targets may read what it takes
            self.on_reset(k)
        self.ramp.reset(k)
        tp = k.o.toe_pos
        self._x0 = {li: tp[li][0] for li in FRONT_LEGS}
        self._prev = dict(self._x0)
        self._t = None
        if self.step is not None:
            self.step.reset(k)

    def _hold(self, k: Tick, s_off: float, v: float) -> dict[int, float]:
        dt = k.t - self._t if self._t is not None else 0.0
        self._t = k.t
        out, total, cap = {}, 0.0, self.hold_max_n
        for li in FRONT_LEGS:
            x = k.o.toe_pos[li][0]
            xd = (x - self._prev[li]) / dt if dt > 0 else v
            self._prev[li] = x
            f = self.hold_kp * (self._x0[li] + s_off - x) + self.hold_kd * (v - xd)
            f = max(-cap, min(cap, f))
            out[li] = -f  # on the robot at the toe: the object pushes back
            total += f
        self.push_n = total
        return out

    def command(self, k: Tick) -> Command:
        s, g, m = k.s, self.gains, C.MASS_KG
        s_off, v, a = self.ramp.at(k)
        toe_fx = self._hold(k, s_off, v)
        x_t = self.ramp.x0 + s_off if self.x_ref is None else self.x_ref(k)
        fx = m * (g.kx * (x_t - s.x) + g.dx * (v - s.xd) + a) + self.push_n
        fz = max(m * (G + g.kz * (self.z(k) - s.z) - g.dz * s.zd), 0.0)
        w = (fx, fz, pitch_moment(s, g.kphi, g.dphi, self.phi(k)))
        if self.step is None:
            return Command(stance=Stance(w, True, True, (0.0, self.mu), self.f_min, (False, True)), toe_fx=toe_fx)
        leg = self.step.leg
        return Command(stance=Stance(w, True, True, (0.0, self.mu), self.f_min, (False, False), lifted=(leg,)),
                       legs={leg: self.step.posture(k)}, toe_fx=toe_fx)


__all__ = ["CarryStance", "SwingStep"]
