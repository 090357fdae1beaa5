"""Leg targets for flights onto a ledge (:class:`controllers.templates.aim.AimToes` targets).

* :class:`OverTheEdge`: the front toes tucked until they are above the top, aimed over the
  edge until they are past it, then down onto the top in step with the rear toes (a leg
  region TUCK -> OVER -> DESCEND, its switches recorded);
* :class:`Recirculate`: the rear legs swung toward a foothold on the floor, tucked while the
  body rises and reaching for it once the COM falls (eq. 6's form);
* :class:`FootholdBehindEdge`: that foothold, a fixed distance behind the edge or moving with
  the body;
* :class:`TuckUntilPast`: a pair tucked until its toes are past the edge, then at the
  posture it lands with.

Each reads the ledge as the controller sensed it (:class:`SensedLedge`), set once per trial.
Their parameters are declared here, once, as blocks a behavior's parameters inherit (the flat
``--set`` names: ``front_*``, ``rear_*``, ``a2_*``), each with the method that builds its piece.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

from controllers.commands import FRONT_LEGS, REAR_LEGS
from controllers.guards import ToesBeyond
from controllers.hybrid import Region, Tick
from controllers.params import param
from controllers.templates.aim import LegTarget, clamp, world_angle_to


@dataclasses.dataclass
class SensedLedge:
    """The ledge the controller plans with: its near top edge's x [m] (sensed once per trial)
    and its top's height L1 [m]."""

    edge_x: float = 0.0
    top_m: float = 0.0


class OverTheEdge:
    """The front toes' target in a flight onto the ledge and while the pairs land (region
    ``front``): TUCK, posture (tuck_r_m, tuck_angle_rad) until the toes are ``rise_m`` above the
    top; OVER, aimed at (edge + land_dx_m, top + over_m) until they are ``past_m`` past the edge;
    DESCEND, aimed at (edge + land_dx_m, top + hover_m). While the rear pair has not landed the
    descent is raised by the rear toes' height above the floor, so both pairs land together
    (a pair landing alone pivots the body), never above the crossing height; ``hover_until_rear``
    holds the toes 2 cm above the top until then. Aimed points are reached with the leg between
    ``tuck_r_m`` and ``r_max_m`` long [m, rad]."""

    def __init__(self, ledge: SensedLedge, tuck_r_m: float, tuck_angle_rad: float, rise_m: float, over_m: float,
                 past_m: float, land_dx_m: float, hover_m: float, hover_until_rear: bool, r_max_m: float) -> None:
        self.ledge = ledge
        self.tuck_r_m, self.tuck_angle_rad, self.over_m = tuck_r_m, tuck_angle_rad, over_m
        self.land_dx_m, self.hover_m, self.hover_until_rear, self.r_max_m = land_dx_m, hover_m, hover_until_rear, r_max_m
        self.region = Region("front", ("TUCK", "OVER", "DESCEND"), [
            ("TUCK", "OVER", ToesBeyond(FRONT_LEGS, 2, lambda k: ledge.top_m + rise_m, name="front_toes_above_top")),
            ("OVER", "DESCEND", ToesBeyond(FRONT_LEGS, 0, lambda k: ledge.edge_x + past_m,
                                           name="front_toes_past_edge"))])

    def __call__(self, k: Tick) -> LegTarget:
        top = self.ledge.top_m
        phase = self.region.advance(k)
        tx = self.ledge.edge_x + self.land_dx_m
        if phase == "TUCK":
            return ("posture", self.tuck_r_m, self.tuck_angle_rad)
        if phase == "OVER":
            return ("point", tx, top + self.over_m, self.tuck_r_m, self.r_max_m)
        tz = top + self.hover_m
        if not k.landed[1]:
            tp = k.o.toe_pos
            rear_h = max(0.0, min(tp[REAR_LEGS[0]][2], tp[REAR_LEGS[1]][2]))
            tz += (0.02 - self.hover_m + rear_h) if self.hover_until_rear else rear_h
            tz = min(tz, top + self.over_m)
        return ("point", tx, tz, self.tuck_r_m, self.r_max_m)


class FootholdBehindEdge:
    """A rear foothold's world x [m]: ``behind_m`` behind the sensed edge, moved by ``follow``
    times how far the body is ahead of ``body_behind_m`` behind the edge (``follow`` 0: fixed
    to the edge; 1: the foothold moves with the body, so a body landing forward does not leave
    a long rear leg)."""

    def __init__(self, ledge: SensedLedge, behind_m: float, follow: float = 0.0, body_behind_m: float = 0.0) -> None:
        self.ledge, self.behind_m, self.follow, self.body_behind_m = ledge, behind_m, follow, body_behind_m

    def __call__(self, k: Tick) -> float:
        edge = self.ledge.edge_x
        fx = edge - self.behind_m
        if self.follow != 0.0:
            fx += self.follow * (k.s.x - (edge - self.body_behind_m))
        return fx


class Recirculate:
    """The rear legs in flight pointed at a foothold on the floor (world angle clamped to
    ``angle_range_rad``), ``tuck_r_m`` long while the COM rises, then reaching for it (the
    hip-foothold distance, between ``tuck_r_m`` and ``reach_r_m``) [m, rad]."""

    def __init__(self, foothold_x: Callable[[Tick], float], angle_range_rad: tuple[float, float], tuck_r_m: float,
                 reach_r_m: float) -> None:
        self.foothold_x, self.angle_range_rad = foothold_x, angle_range_rad
        self.tuck_r_m, self.reach_r_m = tuck_r_m, reach_r_m

    def __call__(self, k: Tick) -> LegTarget:
        hx, hz = k.s.hip(False)
        fx = self.foothold_x(k)
        ang = clamp(world_angle_to(hx, hz, fx, 0.0), *self.angle_range_rad)
        r = self.tuck_r_m
        if k.s.com_zd < 0.0:
            r = clamp(math.hypot(fx - hx, hz), self.tuck_r_m, self.reach_r_m)
        return ("posture", r, ang)


class TuckUntilPast:
    """A pair held at ``tuck`` (r [m], world angle [rad]) until both its toes are ``past_m`` past
    the sensed edge, then at ``land`` (the posture it meets the top with)."""

    def __init__(self, ledge: SensedLedge, legs: tuple[int, int], past_m: float, tuck: tuple[float, float],
                 land: tuple[float, float]) -> None:
        self.ledge, self.legs, self.past_m = ledge, legs, past_m
        self.tuck, self.land = ("posture", *tuck), ("posture", *land)

    def __call__(self, k: Tick) -> LegTarget:
        tp = k.o.toe_pos
        a, b = self.legs
        return self.land if min(tp[a][0], tp[b][0]) > self.ledge.edge_x + self.past_m else self.tuck


@dataclasses.dataclass
class FrontOverEdgeParams:
    """The front toes' flight over the edge (:class:`OverTheEdge`)."""

    front_tuck_r_m: float = param(0.12, "settings")
    front_tuck_angle_rad: float = param(-0.6, "settings", "world [rad]")
    front_over_m: float = param(0.04, "settings", "front toes this high above L1 crossing the edge [m]")
    front_rise_m: float = param(0.03, "settings", "tucked until the front toes are this far above L1 [m]")
    front_land_dx_m: float = param(0.18, "settings", "front toes land this far past the edge [m]")
    front_past_m: float = param(0.02, "settings", "descend once the toes are this far past the edge [m]")
    front_hover_m: float = param(-0.03, "settings", "aim this far above L1 while descending [m]")
    front_hover_until_rear: bool = param(False, "settings", "descending, 2 cm above L1 until the rear pair is down")

    def over_the_edge(self, ledge: SensedLedge, r_max_m: float) -> OverTheEdge:
        """The front toes' target, legs at most ``r_max_m`` long [m]."""
        return OverTheEdge(ledge, self.front_tuck_r_m, self.front_tuck_angle_rad, self.front_rise_m, self.front_over_m,
                           self.front_past_m, self.front_land_dx_m, self.front_hover_m, self.front_hover_until_rear,
                           r_max_m)


@dataclasses.dataclass
class RearRecirculateParams:
    """The rear legs recirculated toward a foothold behind the edge (:class:`Recirculate`,
    :class:`FootholdBehindEdge`)."""

    rear_foothold_m: float = param(0.27, "settings", "rear toes aim this far behind the face [m]")
    rear_foothold_follow: float = param(0.0, "settings", "the foothold moves this fraction of how far the body is "
                                        "ahead of rear_foothold_body_m behind the edge (0: fixed to the edge) [-]")
    rear_foothold_body_m: float = param(0.24, "settings", "the body's x behind the edge where the foothold is "
                                        "rear_foothold_m behind it [m]")
    rear_angle_min_rad: float = param(-0.3, "settings")
    rear_angle_max_rad: float = param(0.6, "settings")
    rear_tuck_r_m: float = param(0.12, "settings")
    rear_reach_r_m: float = param(0.22, "settings", "rear leg extension limit reaching for the foothold [m]")

    def recirculate(self, ledge: SensedLedge) -> Recirculate:
        """The rear legs' target in flight."""
        foothold = FootholdBehindEdge(ledge, self.rear_foothold_m, self.rear_foothold_follow, self.rear_foothold_body_m)
        return Recirculate(foothold, (self.rear_angle_min_rad, self.rear_angle_max_rad), self.rear_tuck_r_m,
                           self.rear_reach_r_m)


@dataclasses.dataclass
class LedgeLandingPostureParams:
    """The legs' postures in the flight onto the top (the leap's A2): the rear pair tucked until
    past the edge (:class:`TuckUntilPast`), both at the posture they land with (eq. 17's)."""

    a2_rear_tuck_r_m: float = param(0.10, "settings")
    a2_rear_tuck_angle_rad: float = param(0.0, "settings")
    a2_rear_past_m: float = param(0.03, "settings", "rear toes this far past the edge before reaching down [m]")
    a2_rear_land_r_m: float = param(0.20, "settings")
    a2_rear_land_angle_rad: float = param(0.1, "settings")
    a2_front_r_m: float = param(0.18, "settings")
    a2_front_angle_rad: float = param(0.0, "settings")

    def rear_tuck_until_past(self, ledge: SensedLedge) -> TuckUntilPast:
        """The rear pair's target in the flight and until it has landed."""
        tuck = (self.a2_rear_tuck_r_m, self.a2_rear_tuck_angle_rad)
        land = (self.a2_rear_land_r_m, self.a2_rear_land_angle_rad)
        return TuckUntilPast(ledge, REAR_LEGS, self.a2_rear_past_m, tuck, land)

    def landing_postures(self) -> tuple[float, float, float, float]:
        """Eq. 17's leg postures (r_f, theta_af, r_r, theta_ar) [m, rad]: the ones the pairs land with."""
        return self.a2_front_r_m, self.a2_front_angle_rad, self.a2_rear_land_r_m, self.a2_rear_land_angle_rad


__all__ = ["FootholdBehindEdge", "FrontOverEdgeParams", "LedgeLandingPostureParams", "OverTheEdge",
           "RearRecirculateParams", "Recirculate", "SensedLedge", "TuckUntilPast"]
