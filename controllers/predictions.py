"""Reset-map predictions (R of section 3.1): eqs. 6-7, 14 and 17 as objects on edges.

A prediction is evaluated at the guard crossing, from the controller's view, and recorded
(:class:`controllers.records.PredictionRecord`); the judge later fills in what the physics did.
Each formula is also a pure function, unit-tested on hand-made states.
"""

from __future__ import annotations

import math
from typing import Callable

from controllers.hybrid import Tick
from controllers.records import PredictionRecord
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2


def fall_time(zd0: float, z0: float, r: float, theta_a: float, surface_m: float = 0.0) -> float:
    """Eq. 7's flight time [s] until a toe held at (r [m], world angle theta_a [rad]) below a hip
    at height z0 [m] rising at zd0 [m/s] reaches a surface at surface_m [m]:
    t = zd0/g + sqrt(zd0^2 + 2 g (z0 - r cos theta_a - surface)) / g (0 under the surface)."""
    disc = zd0 * zd0 + 2.0 * G * (z0 - r * math.cos(theta_a) - surface_m)
    return (zd0 + math.sqrt(max(disc, 0.0))) / G


def touchdown_times(zd0: float, zr0: float, zf0: float, r_r: float, th_ar: float, r_f: float,
                    th_af: float, l1: float) -> tuple[float, float]:
    """Eq. 7: (t_r, t_f) [s], the rear toe to the ground and the front toe to height L1 [m]."""
    return fall_time(zd0, zr0, r_r, th_ar, 0.0), fall_time(zd0, zf0, r_f, th_af, l1)


def rear_landing_x_eq14(xd0: float, z0: float, r_r: float, th_ar: float) -> float:
    """Eq. 14 as printed: x_RT = xd0 sqrt(2/g (z0 - r_r cos theta_a,r)) [m], the rear toe's
    horizontal travel in a fall from rest in z (it ignores zd0)."""
    return xd0 * math.sqrt(max(2.0 / G * (z0 - r_r * math.cos(th_ar)), 0.0))


def rear_landing_x(x_hip0: float, xd0: float, zd0: float, z_hip0: float, r_r: float, th_ar: float) -> float:
    """Eq. 14 with the take-off's vertical velocity and the rear hip's height kept: the rear
    toe lands at x_hip0 + r_r sin theta_a,r + xd0 t, t from eq. 7 [m]. At the apex guard (13)
    the COM still rises (~1 m/s), which eq. 14 as printed drops."""
    t = fall_time(zd0, z_hip0, r_r, th_ar, 0.0)
    return x_hip0 + r_r * math.sin(th_ar) + xd0 * t


class Prediction:
    """Base: ``predict(k)`` -> records at the crossing."""

    name = "prediction"

    def predict(self, k: Tick) -> list[PredictionRecord]:
        raise NotImplementedError


class _FlightPrediction(Prediction):
    """A flight's touchdowns for legs held at (r, world angle) and the front landing surface at
    L1 [m]: ``postures(k)`` returns (r_f, theta_af, r_r, theta_ar) at the crossing [m, rad]."""

    def __init__(self, postures: Callable[[Tick], tuple[float, float, float, float]], l1_m: float) -> None:
        self.postures, self.l1_m = postures, l1_m

    def _start(self, k: Tick) -> tuple[tuple[float, float, float, float], tuple[float, float], tuple[float, float]]:
        """(the postures, the rear hip's (x, z), the front hip's) at the crossing [m, rad]."""
        return self.postures(k), k.s.hip(False), k.s.hip(True)


class TouchdownEq67(_FlightPrediction):
    """R_DSG,DSS (eqs. 6-7): each hip's x at its pair's touchdown and the touchdown time."""

    name = "R_DSG_DSS"

    def predict(self, k: Tick) -> list[PredictionRecord]:
        s = k.s
        (r_f, th_f, r_r, th_r), (xr0, zr0), (xf0, zf0) = self._start(k)
        # The templates' state is the COM: it carries the body over in flight.
        t_r, t_f = touchdown_times(s.com_zd, zr0, zf0, r_r, th_r, r_f, th_f, self.l1_m)
        return [
            PredictionRecord(self.name, k.t, "touchdown_x_rear_hip", "m", xr0 + s.com_xd * t_r, None),
            PredictionRecord(self.name, k.t, "touchdown_x_front_hip", "m", xf0 + s.com_xd * t_f, None),
            PredictionRecord(self.name, k.t, "touchdown_t", "s", k.t + min(t_r, t_f), None),
        ]


class RearLandingEq14(Prediction):
    """R_SSG,DSG (eq. 14): the rear toe's landing x, as printed and with zd0 kept."""

    name = "R_SSG_DSG"

    def __init__(self, rear_posture: Callable[[Tick], tuple[float, float]]) -> None:
        self.rear_posture = rear_posture

    def predict(self, k: Tick) -> list[PredictionRecord]:
        s = k.s
        r_r, th_r = self.rear_posture(k)
        xr0, zr0 = s.hip(False)
        printed = xr0 + r_r * math.sin(th_r) + rear_landing_x_eq14(s.com_xd, zr0, r_r, th_r)
        kept = rear_landing_x(xr0, s.com_xd, s.com_zd, zr0, r_r, th_r)
        return [PredictionRecord(self.name, k.t, "rear_toe_landing_x_eq14", "m", printed, None),
                PredictionRecord(self.name, k.t, "rear_toe_landing_x", "m", kept, None)]


class TouchdownEq17(_FlightPrediction):
    """R_DSS,DSL (eq. 17): touchdown times of both pairs onto a ledge of height L1 [m]."""

    name = "R_DSS_DSL"

    def predict(self, k: Tick) -> list[PredictionRecord]:
        s = k.s
        (r_f, th_f, r_r, th_r), (_, zr0), (_, zf0) = self._start(k)
        t_r = fall_time(s.com_zd, zr0, r_r, th_r, self.l1_m)
        t_f = fall_time(s.com_zd, zf0, r_f, th_f, self.l1_m)
        return [PredictionRecord(self.name, k.t, "touchdown_t_rear", "s", k.t + t_r, None),
                PredictionRecord(self.name, k.t, "touchdown_t_front", "s", k.t + t_f, None)]
