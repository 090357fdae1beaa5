"""Templates of the leap (paper section 3.4): toes aimed at world points in flight, a landing
carry, and a stance P-D on velocity (the DSS0 crouch).

* :class:`AimToes`: each leg of a pair follows a leg-space P-D toward a world point chosen per
  tick by a callable (the front toes over the ledge's edge in A1, the rear toes recirculated
  toward their next foothold); a pair that has landed since the mode began is left to the
  stance template.
* :class:`Carry`: a pair that has touched down carries a share of the weight, no braking
  (the first pair down in the landing after A1).
* :class:`StanceVelPD`: height and pitch P-D, fore-aft *velocity* P toward a target.
* :class:`ToeDamping`: the toes of the pairs in stance resist sliding fore-aft (a lightly
  loaded toe under force control otherwise slides freely along the top).
"""

from __future__ import annotations

import math
from typing import Callable, Optional

from controllers.commands import Command, LegPD, Posture, Stance
from controllers.hybrid import Tick
from controllers.templates.pregrasp_cage import PGCGains, leg_target_for_point
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2

#: A leg target: None (no command), ("point", x, z, r_min, r_max) a world toe point [m], or
#: ("posture", r, theta_a) extension [m] and world angle [rad].
LegTarget = Optional[tuple]


class AimToes:
    """Per-pair targets for legs in flight: ``target(k)`` returns a :data:`LegTarget` for the
    pair (both legs alike). World points are reached with the PGC template's leg-space P-D;
    postures with the driver's joint-space hold. ``unless_landed``: skip a pair that touched
    down since the mode began (the stance template owns it then)."""

    name = "aim_toes"

    def __init__(self, legs: tuple[int, ...], target: Callable[[Tick], LegTarget],
                 gains: PGCGains | None = None, unless_landed: bool = True,
                 on_reset: Callable[[Tick], None] | None = None) -> None:
        self.legs, self.target, self.gains = legs, target, gains or PGCGains()
        self.unless_landed, self.on_reset = unless_landed, on_reset

    def reset(self, k: Tick) -> None:
        if self.on_reset is not None:
            self.on_reset(k)

    def command(self, k: Tick) -> Command:
        front = C.LEG_IS_FRONT[self.legs[0]]
        if self.unless_landed and k.landed[0 if front else 1]:
            return Command()
        tgt = self.target(k)
        if tgt is None:
            return Command()
        out = {}
        if tgt[0] == "posture":
            p = Posture(tgt[1], tgt[2])
            for li in self.legs:
                out[li] = p
            return Command(legs=out)
        _, tx, tz, r_min, r_max = tgt
        hx, hz = k.s.hip(front)
        for li in self.legs:
            r, th = leg_target_for_point(hx, hz, k.s.phi, tx, tz, r_min, r_max)
            out[li] = LegPD(r, th, self.gains)
        return Command(legs=out)


class Carry:
    """Each pair that has touched down since the mode began carries ``share`` of the weight
    (F_z = share m g [N]), no fore-aft force, no pitch moment: a landing that neither brakes
    nor pitches the body while the other pair is still in the air."""

    name = "carry"

    def __init__(self, share: float = 0.5, mu: float | tuple[float, float] | None = None) -> None:
        self.share, self.mu = share, mu

    def command(self, k: Tick) -> Command:
        front, rear = k.landed[0], k.landed[1]
        if not (front or rear):
            return Command()
        return Command(stance=Stance((0.0, self.share * C.MASS_KG * G, 0.0), front, rear, self.mu))


class StanceVelPD:
    """Both pairs in stance: F_z = m (g + k_z (z* - z) - d_z zd), F_x = m k_x (xd* - xd),
    M = I_yy (k_phi (phi* - phi) - d_phi phid); targets are callables of the tick (chosen on
    entry by ``on_reset``) [m, m/s, rad]."""

    name = "stance_vel_pd"

    def __init__(self, z: Callable[[Tick], float], xd: Callable[[Tick], float], phi: Callable[[Tick], float],
                 kz: float = 200.0, dz: float = 25.0, kx: float = 10.0, kphi: float = 900.0, dphi: float = 60.0,
                 mu: float | tuple[float, float] | None = None,
                 on_reset: Callable[[Tick], None] | None = None) -> None:
        self.z, self.xd, self.phi = z, xd, phi
        self.kz, self.dz, self.kx, self.kphi, self.dphi = kz, dz, kx, kphi, dphi
        self.mu, self.on_reset = mu, on_reset

    def reset(self, k: Tick) -> None:
        if self.on_reset is not None:
            self.on_reset(k)

    def command(self, k: Tick) -> Command:
        s = k.s
        fz = C.MASS_KG * (G + self.kz * (self.z(k) - s.z) - self.dz * s.zd)
        fx = C.MASS_KG * self.kx * (self.xd(k) - s.com_xd)
        m = C.PITCH_INERTIA_KGM2 * (self.kphi * (self.phi(k) - s.phi) - self.dphi * s.phid)
        return Command(stance=Stance((fx, max(fz, 0.0), m), True, True, self.mu))


class ToeDamping:
    """Each toe of a pair that has landed since the mode began gets a fore-aft force
    f_x = d * xd_toe [N] added after the QP (:attr:`Command.toe_fx`, force on the robot), at most
    ``f_max_n``: a toe sliding forward is pulled back toward the body, one that stands still gets
    nothing. xd_toe [m/s] is the backward difference of the observed toe position (forward
    kinematics of the estimate and the encoders), reset on mode entry."""

    name = "toe_damping"

    def __init__(self, d_nspm: float, f_max_n: float = 20.0, legs: tuple[int, ...] = (0, 1, 2, 3)) -> None:
        self.d, self.f_max, self.legs = d_nspm, f_max_n, legs
        self._x = [0.0, 0.0, 0.0, 0.0]
        self._t = -1.0

    def reset(self, k: Tick) -> None:
        self._t = -1.0

    def command(self, k: Tick) -> Command:
        tp = k.o.toe_pos
        dt = k.t - self._t
        out = {}
        if self._t >= 0.0 and dt > 0.0:
            for li in self.legs:
                if k.landed[0 if C.LEG_IS_FRONT[li] else 1]:
                    out[li] = clamp(self.d * (tp[li][0] - self._x[li]) / dt, -self.f_max, self.f_max)
        for li in range(4):
            self._x[li] = tp[li][0]
        self._t = k.t
        return Command(toe_fx=out) if out else Command()


def clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def world_angle_to(hx: float, hz: float, tx: float, tz: float) -> float:
    """World leg angle [rad] (toe forward positive) pointing from a hip to a world point."""
    return math.atan2(tx - hx, -(tz - hz))


__all__ = ["AimToes", "Carry", "StanceVelPD", "clamp", "world_angle_to"]


class RearPush:
    """SSG's rear-stance push (the FSH template's role in Fig. 5): a force on the rear toes along
    the line from the toes to the COM, so it carries no pitch moment, with horizontal component
    m u_x (eq. 15's constant u_x [m/s^2])."""

    name = "rear_push"

    def __init__(self, u_x_mps2: float, mu: float | tuple[float, float] | None = None) -> None:
        self.u_x, self.mu = u_x_mps2, mu

    def command(self, k: Tick) -> Command:
        tp, s = k.o.toe_pos, k.s
        dx = s.com_x - 0.5 * (tp[1][0] + tp[3][0])
        dz = s.com_z - 0.5 * (tp[1][2] + tp[3][2])
        fx = C.MASS_KG * self.u_x
        fz = fx * dz / max(dx, 0.05)  # along the toe-COM line
        return Command(stance=Stance((fx, fz, 0.0), False, True, self.mu))
