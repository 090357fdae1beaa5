"""A body target moved along a trapezoidal velocity profile: the push's stroke.

:func:`trapezoid` is the profile itself (accelerate at ``a``, cruise at ``v``, decelerate at
``a``; a triangle when the distance is too short to reach ``v``); :class:`TrapezoidRamp` is a
target for a stance template: on its mode's entry it takes the body's x and the stroke's
length, and then gives per tick the x target, its velocity and its acceleration (the feed-
forward a tracking P-D needs), and how long the stroke lasts.
"""

from __future__ import annotations

import math
from typing import Callable

from controllers.hybrid import Tick


def trapezoid(distance_m: float, v_max_mps: float, a_max_mps2: float, t_s: float) -> tuple[float, float, float]:
    """(s [m], v [m/s], a [m/s^2]) at time ``t_s`` [s] of a rest-to-rest move over ``distance_m``
    (either sign) at speed <= ``v_max_mps`` and acceleration <= ``a_max_mps2`` (both > 0)."""
    if v_max_mps <= 0.0 or a_max_mps2 <= 0.0:
        raise ValueError("the ramp's speed and acceleration must be > 0")
    sign = 1.0 if distance_m >= 0.0 else -1.0
    d = abs(distance_m)
    v = min(v_max_mps, math.sqrt(d * a_max_mps2))  # a triangle if v_max is not reached
    t_acc = v / a_max_mps2
    t_cruise = (d - v * t_acc) / v if v > 0.0 else 0.0
    t_end = 2.0 * t_acc + t_cruise
    t = min(max(t_s, 0.0), t_end)
    if t < t_acc:
        s, vt, at = 0.5 * a_max_mps2 * t * t, a_max_mps2 * t, a_max_mps2
    elif t < t_acc + t_cruise:
        s, vt, at = 0.5 * v * t_acc + v * (t - t_acc), v, 0.0
    elif t < t_end:
        tr = t_end - t
        s, vt, at = d - 0.5 * a_max_mps2 * tr * tr, a_max_mps2 * tr, -a_max_mps2
    else:
        s, vt, at = d, 0.0, 0.0
    return sign * s, sign * vt, sign * at


def trapezoid_duration(distance_m: float, v_max_mps: float, a_max_mps2: float) -> float:
    """How long :func:`trapezoid` takes to cover ``distance_m`` [s]."""
    d = abs(distance_m)
    v = min(v_max_mps, math.sqrt(d * a_max_mps2))
    return 2.0 * v / a_max_mps2 + ((d - v * v / a_max_mps2) / v if v > 0.0 else 0.0)


class TrapezoidRamp:
    """A body x target on a trapezoidal ramp: on :meth:`reset` (its mode's entry) the start is
    the body's x and the length ``length(k)`` [m] (signed; chosen then, e.g. the distance still
    to go, at most one stroke); speed ``v_mps`` [m/s] and acceleration ``a_mps2`` [m/s^2]."""

    def __init__(self, length: Callable[[Tick], float], v_mps: float, a_mps2: float) -> None:
        if v_mps <= 0.0 or a_mps2 <= 0.0:
            raise ValueError("the ramp's speed and acceleration must be > 0")
        self.length, self.v, self.a = length, v_mps, a_mps2
        self.x0 = self.t0 = self.d = 0.0

    def reset(self, k: Tick) -> None:
        self.x0, self.t0, self.d = k.s.x, k.t, float(self.length(k))

    def at(self, k: Tick) -> tuple[float, float, float]:
        """(offset from the start [m], velocity [m/s], acceleration [m/s^2]) at this tick."""
        return trapezoid(self.d, self.v, self.a, k.t - self.t0)

    def x_target(self, k: Tick) -> float:
        """The body's x target [m]."""
        return self.x0 + self.at(k)[0]

    def duration(self, k: Tick | None = None) -> float:
        """The stroke's duration [s] (the length chosen at the last reset)."""
        return trapezoid_duration(self.d, self.v, self.a)


__all__ = ["TrapezoidRamp", "trapezoid", "trapezoid_duration"]
