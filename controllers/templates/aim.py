"""Leg targets for legs in flight: a toe aimed at a world point chosen per tick, or a posture.

:class:`AimToes` drives each leg of a pair, alike, by the PGC template's leg-space P-D toward a
world point (the front toes over a ledge's edge, the rear toes recirculated toward their next
foothold, a stepping toe) or holds a posture; a pair that has landed since the mode began is
left to the stance template. The target callables are the behaviors' own geometry.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

from controllers.commands import Command, LegPD, Posture
from controllers.hybrid import Tick
from controllers.templates.pregrasp_cage import PGCGains, leg_target_for_point
from robots.minitaur import constants as C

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


def clamp(v: float, lo: float, hi: float) -> float:
    """v limited to [lo, hi]."""
    return lo if v < lo else hi if v > hi else v


def world_angle_to(hx: float, hz: float, tx: float, tz: float) -> float:
    """World leg angle [rad] (toe forward positive) pointing from a hip to a world point."""
    return math.atan2(tx - hx, -(tz - hz))


__all__ = ["AimToes", "LegTarget", "clamp", "world_angle_to"]
