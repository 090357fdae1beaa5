"""Leg targets that take toes off an object and keep the legs clear of it: the dismount's (paper
Fig. 4, with its departures) front legs in SSG and A, and its rear legs' swing in A.

* :class:`RiseThenFold`: the toes go straight up from where they stood until they are over the
  object's top (RISE), are led back over it in leg space while still ahead of a given x (LEAD,
  optional), then the legs fold back (FOLD): the front toes leaving a rim or lip.
* :class:`BackBehindFace`: the toes are led back over the top in leg space while still over the
  object (LEAD: a point above it behind its near outer face, so that a leg keeps its height
  while it swings back; a joint-space fold dipped a toe onto the object at torque saturation),
  then held behind the hips and swung forward only as far as keeps them behind that face (SWING).
* :class:`SwingShortThenExtend`: a leg swung to its landing angle short, extended once there
  (a long leg swinging in flight pitches the body).

Each sub-mode is a :class:`controllers.hybrid.Region` of the legs (recorded per tick as
``region.NAME``), entered on the mode's entry, advanced where the targets are computed.
"""

from __future__ import annotations

import math
from typing import Callable

from controllers.commands import Posture, pair_mid
from controllers.guards import ToesBeyond
from controllers.hybrid import Region, Tick
from controllers.templates.aim import AimToes, LegTarget, clamp
from robots.minitaur import constants as C


def _pair(legs: tuple[int, ...]) -> str:
    return "front" if C.LEG_IS_FRONT[legs[0]] else "rear"


class RiseThenFold(AimToes):
    """RISE: the toes of ``legs`` (a pair, alike) aimed straight up, at the x their pair's
    midpoint had on the mode's entry, to ``rise_z_m`` + 1 cm (PGC leg-space P-D, extension
    0.10 m to ``r_max_m``) until every toe is above ``rise_z_m`` - 5 mm. With ``lead`` =
    (x(), z): LEAD, the toes led back over the top in leg space, aimed at (x(), z) (extension
    0.10-0.22 m), until every toe is 1 cm behind x() [m] (at once if they already are). FOLD:
    the posture ``fold`` (extension [m], world angle [rad]). Heights are world z [m].

    Without LEAD, a fold begun while the toes are still over the object swings them back in
    joint space, and at torque saturation a lagging leg's toe dips onto it."""

    name = "rise_then_fold"

    def __init__(self, legs: tuple[int, ...], rise_z_m: float, fold: Posture, r_max_m: float = 0.28,
                 region: str = "ssg_front", lead: tuple[Callable[[], float], float] | None = None) -> None:
        self.legs, self.rise_z_m, self.fold, self.r_max_m, self.lead = legs, rise_z_m, fold, r_max_m, lead
        self.x = 0.0  # the toes' x on entry [m]
        over = ToesBeyond(legs, 2, lambda k: rise_z_m - 0.005, name=f"{_pair(legs)}_toes_over_top")
        if lead is None:
            self.region = Region(region, ("RISE", "FOLD"), [("RISE", "FOLD", over)])
        else:
            behind = ToesBeyond(legs, 0, lambda k: lead[0]() + 0.01, direction=-1, name=f"{_pair(legs)}_toes_behind")
            self.region = Region(region, ("RISE", "LEAD", "FOLD"), [("RISE", "LEAD", over), ("LEAD", "FOLD", behind)])
        super().__init__(legs, self.target, unless_landed=False, on_reset=self._enter)

    def _enter(self, k: Tick) -> None:
        self.x = pair_mid(k.o.toe_pos, front=C.LEG_IS_FRONT[self.legs[0]])
        self.region.enter(k)

    def target(self, k: Tick) -> LegTarget:
        """The pair's target in the current sub-mode (advancing it first)."""
        ph = self.region.advance(k)
        if ph == "RISE":
            return ("point", self.x, self.rise_z_m + 0.01, 0.10, self.r_max_m)
        if ph == "LEAD":
            return ("point", self.lead[0](), self.lead[1], 0.10, 0.22)
        return ("posture", self.fold.r, self.fold.theta_a)


class BackBehindFace(AimToes):
    """A front pair in flight leaving an object whose near outer face is at world x
    ``face_x()`` [m] (read each tick: the plan may move it).

    LEAD: the toes aimed at (face - ``over_back_m``, ``over_z_m``) (PGC leg-space P-D,
    extension 0.10-0.22 m) until every toe is 1 cm behind that x. SWING: the legs at ``back``
    (extension [m], world angle [rad]) while the hip, ``lookahead_s`` [s] ahead on its
    velocity, is not ``clear_m`` [m] behind the face; then at ``back``'s extension and the
    angle that reaches no further than ``clear_m`` behind the face, up to the ``land``
    posture, taken once that angle reaches it."""

    name = "back_behind_face"

    def __init__(self, legs: tuple[int, ...], face_x: Callable[[], float], over_back_m: float, over_z_m: float,
                 back: Posture, land: Posture, clear_m: float, lookahead_s: float, region: str = "a_front") -> None:
        if not C.LEG_IS_FRONT[legs[0]]:
            raise ValueError("BackBehindFace is for the front pair (the legs ahead of the body leaving the object)")
        self.legs, self.face_x, self.over_back_m, self.over_z_m = legs, face_x, over_back_m, over_z_m
        self.back, self.land, self.clear_m, self.lookahead_s = back, land, clear_m, lookahead_s
        self.region = Region(region, ("LEAD", "SWING"), [
            ("LEAD", "SWING", ToesBeyond(legs, 0, lambda k: self.face_x() - over_back_m + 0.01, direction=-1,
                                         name="front_toes_behind_face"))])
        super().__init__(legs, self.target, unless_landed=False, on_reset=self.region.enter)

    def target(self, k: Tick) -> LegTarget:
        """The pair's target in the current sub-mode (advancing it first)."""
        if self.region.advance(k) == "LEAD":
            return ("point", self.face_x() - self.over_back_m, self.over_z_m, 0.10, 0.22)
        hx, _ = k.s.hip(True)
        hxd, _ = k.s.hip_velocity(True)
        hx_ahead = max(hx, hx + hxd * self.lookahead_s)
        room = self.face_x() - self.clear_m - hx_ahead  # how far ahead of the hip the leg may reach
        r, back, land = self.back.r, self.back.theta_a, self.land.theta_a
        if room <= 0.0:  # the hip itself is not yet clear of the face: the whole leg stays behind it
            return ("posture", r, back)
        ang = clamp(math.asin(clamp(room / r, -1.0, 1.0)), back, land)
        if ang >= land - 1e-9:
            return ("posture", self.land.r, land)
        return ("posture", r, ang)

class SwingShortThenExtend(AimToes):
    """The legs of a pair (alike) at ``swing_r_m`` [m] while their pair's world angle is more
    than ``tol_rad`` from ``posture``'s, then at ``posture`` (extension [m], world angle [rad])."""

    name = "swing_short_then_extend"

    def __init__(self, legs: tuple[int, ...], posture: Posture, swing_r_m: float, tol_rad: float = 0.15) -> None:
        self.posture, self.swing_r_m, self.tol_rad = posture, swing_r_m, tol_rad
        super().__init__(legs, self.target, unless_landed=False)

    def target(self, k: Tick) -> LegTarget:
        theta = k.s.theta_a_f if C.LEG_IS_FRONT[self.legs[0]] else k.s.theta_a_r
        if abs(theta - self.posture.theta_a) > self.tol_rad:
            return ("posture", self.swing_r_m, self.posture.theta_a)
        return ("posture", self.posture.r, self.posture.theta_a)


__all__ = ["BackBehindFace", "RiseThenFold", "SwingShortThenExtend"]
