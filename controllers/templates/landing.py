"""Landing templates: what a pair does between its touchdown and a settled stance.

* :class:`Carry`: a pair that has touched down carries a share of the weight, no braking (the
  leap's first pair down after A1).
* :class:`PairwiseLanding`: stance pair by pair, a leg that lost its contact holding its posture
  while its partner carries the pair, x braked once all four toes are down (the dismount's LAND).
* :class:`ToeDamping`: the toes of the landed pairs resist sliding fore-aft (a lightly loaded
  toe under force control otherwise slides freely along the top: the leap's LAND).
* :class:`LedgeStandParams`: the parameters (``land_*``) of a stance on a ledge's top, the landed
  pairs under a stance PD and toe damping (the leap's LAND and STAND), and the method that builds it.
"""

from __future__ import annotations

import dataclasses
import math

from controllers.commands import FRONT_LEGS, REAR_LEGS, Command, Posture, Stance
from controllers.hybrid import Tick
from controllers.params import param
from controllers.templates.aim import clamp
from controllers.templates.stance import StanceGains, StancePD, stance_wrench
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2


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


class PairwiseLanding:
    """LAND: per pair, stance once both of its toes have touched (or ``hold_s`` after its first
    toe did; until then the pair holds its flight posture, so an airborne leg cannot swing into
    the object under force control). While one pair is down it carries half the weight, no
    braking; once all four toes are down, the stance P-D to ``z`` [m], pitch 0, x frozen there.
    ``toe_damping`` (optional): its fore-aft forces are added at the toes of the legs in stance
    (not at a lifted leg, nor at a pair still holding its posture)."""

    name = "pairwise_landing"

    def __init__(self, front_posture: Posture, rear_posture: Posture, z_m: float, gains: StanceGains,
                 mu: float, hold_s: float, lost_s: float, leg_lost_s: float,
                 toe_damping: "ToeDamping | None" = None) -> None:
        self.toe_damping = toe_damping
        self.postures = (front_posture, rear_posture)
        self.z_m, self.gains, self.mu = z_m, gains, mu
        self.hold_s, self.lost_s, self.leg_lost_s = hold_s, lost_s, leg_lost_s
        self.first = [math.inf, math.inf]
        self.last = [-math.inf, -math.inf]
        self.touched = [False] * 4
        self.x_freeze: float | None = None
        self.leg_last = [-math.inf] * 4

    def reset(self, k: Tick) -> None:
        if self.toe_damping is not None:
            self.toe_damping.reset(k)
        self.first = [math.inf, math.inf]
        self.x_freeze = None
        self.touched = [False] * 4
        self.last = [-math.inf, -math.inf]
        self.leg_last = [-math.inf] * 4

    def command(self, k: Tick) -> Command:
        damp = self.toe_damping.command(k).toe_fx if self.toe_damping is not None else {}  # every tick: its history
        c = k.o.toe_contact
        for li in range(4):
            self.touched[li] = self.touched[li] or c[li]
        in_stance = [False, False]
        for pi, legs in ((0, FRONT_LEGS), (1, REAR_LEGS)):
            if any(c[li] for li in legs):
                self.first[pi] = min(self.first[pi], k.t)
                self.last[pi] = k.t
            both = all(self.touched[li] for li in legs)
            # A pair that has left the ground again (neither toe touching for lost_s) holds its
            # posture rather than push into the air.
            in_stance[pi] = (both or (k.t - self.first[pi] >= self.hold_s)) and k.t - self.last[pi] <= self.lost_s
        legs_cmd = {}
        for pi, legs, post in ((0, FRONT_LEGS, self.postures[0]), (1, REAR_LEGS, self.postures[1])):
            if not in_stance[pi]:
                for li in legs:
                    legs_cmd[li] = post
        for li in range(4):
            if c[li]:
                self.leg_last[li] = k.t
        if not (in_stance[0] or in_stance[1]):
            return Command(legs=legs_cmd)
        # Per-leg stance: a leg of a pair in stance that has not touched for leg_lost_s holds
        # its flight posture while its partner carries the pair (at most one per pair).
        lifted = []
        for pi, legs, post in ((0, FRONT_LEGS, self.postures[0]), (1, REAR_LEGS, self.postures[1])):
            if not in_stance[pi]:
                continue
            off = [li for li in legs if k.t - self.leg_last[li] > self.leg_lost_s]
            if len(off) == 1:
                lifted.append(off[0])
                legs_cmd[off[0]] = post
        if self.x_freeze is None and in_stance[0] and in_stance[1] and all(self.touched):
            self.x_freeze = k.s.x
        frozen = self.x_freeze is not None
        # Height braked from the first touchdown; no fore-aft braking until all four toes are down.
        g = self.gains
        gains = StanceGains(kz=g.kz, dz=g.dz, kx=0.0, dx=g.dx if frozen else 0.0, kphi=g.kphi, dphi=g.dphi)
        w = stance_wrench(k.s, gains, self.z_m, 0.0, self.x_freeze)
        toe_fx = {li: fx for li, fx in damp.items() if in_stance[0 if C.LEG_IS_FRONT[li] else 1] and li not in lifted}
        return Command(stance=Stance(w, in_stance[0], in_stance[1], mu=self.mu, lifted=tuple(lifted)), legs=legs_cmd,
                       toe_fx=toe_fx)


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


@dataclasses.dataclass
class LedgeStandParams:
    """A stance on a ledge's top after a landing: the landed pairs under a stance PD (height above
    the top, pitch level, x damped) with a least normal force each, and :class:`ToeDamping`."""

    land_height_m: float = param(0.18, "targets", "stand this high above the ledge's top [m]")
    land_kd_x: float = param(25.0, "gains", "[1/s]")
    land_f_min_n: float = param(2.0, "gains", "LAND: least normal force of each landed pair [N]")
    land_toe_damping_nspm: float = param(10.0, "gains", "LAND: fore-aft damping of each landed toe (0: off) [N*s/m]")
    land_toe_fmax_n: float = param(20.0, "gains", "LAND: the toe damping's force at most this [N]")
    land_kphi: float = param(400.0, "gains", "LAND: pitch stiffness [N*m/rad]")
    land_dphi: float = param(40.0, "gains", "LAND: pitch damping [N*m*s/rad]")

    def ledge_stand(self, top_m: float, mu: float) -> list:
        """The stance templates on a top ``top_m`` high [m], QP friction bound ``mu``."""
        gains = StanceGains(kz=100.0, dz=16.0, kx=0.0, dx=self.land_kd_x, kphi=self.land_kphi, dphi=self.land_dphi)
        out: list = [StancePD(gains, z=lambda k: top_m + self.land_height_m, phi=lambda k: 0.0, pairs="landed", mu=mu,
                              f_min=self.land_f_min_n)]
        if self.land_toe_damping_nspm > 0.0:
            out.append(ToeDamping(self.land_toe_damping_nspm, self.land_toe_fmax_n))
        return out


__all__ = ["Carry", "LedgeStandParams", "PairwiseLanding", "ToeDamping"]
