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
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

from controllers.commands import FRONT_LEGS, REAR_LEGS
from controllers.guards import ToesBeyond
from controllers.hybrid import Region, Tick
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


__all__ = ["FootholdBehindEdge", "OverTheEdge", "Recirculate", "SensedLedge", "TuckUntilPast"]
