"""Pre-grasp cage (PGC) template, paper section 2.4.

A point "finger" (the robot's toe, free in the sagittal plane) and a virtual finger (the
ground's normal force on the object) form a squeezing cage when the toe rests inside the
object's cage region: the rim or lip then stops the object from rolling away, and a downward
load on the toe adds friction. The model has no dynamics of its own: as the paper does, it is
enforced at the anchor with simple P-D loops on leg extension and leg angle that drive the toe
into the cage. On a rolling object the squeeze itself must push *down only*: casters resist
nothing horizontally, so any net horizontal toe force would roll the object away.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Protocol

from controllers.commands import Command, LegPD, PGCGains
from robots.minitaur.constants import LEG_SIDE


class Region(Protocol):
    """An axis-aligned box in the object frame (see objects.CageRegion)."""

    def contains(self, x: float, y: float, z: float) -> bool: ...


def to_object_frame(px: float, py: float, pz: float, ox: float, oy: float, oz: float,
                    oyaw: float) -> tuple[float, float, float]:
    """World point -> object frame (origin (ox, oy, oz), rotated by oyaw about z) [m]."""
    dx, dy = px - ox, py - oy
    c, s = math.cos(oyaw), math.sin(oyaw)
    return c * dx + s * dy, -s * dx + c * dy, pz - oz


def toe_in_cage(toe: tuple[float, float, float] | list[float], obj_pose: tuple[float, float, float, float],
                region: Region) -> bool:
    """Cage membership of a toe at world position ``toe`` for an object at (x, y, z, yaw)."""
    return region.contains(*to_object_frame(toe[0], toe[1], toe[2], *obj_pose))


def leg_target_for_point(hip_x: float, hip_z: float, phi: float, tx: float, tz: float,
                         r_min: float, r_max: float) -> tuple[float, float]:
    """(r [m], body-frame angle theta [rad]) that put the toe at world point (tx, tz) from a
    hip at (hip_x, hip_z), extension clamped to [r_min, r_max]."""
    dx, dz = tx - hip_x, tz - hip_z
    r = math.hypot(dx, dz)
    theta_a = math.atan2(dx, -dz)
    return min(max(r, r_min), r_max), theta_a - phi




def approach_point(toe_x: float, toe_z: float, hip_x: float, x_outer: float, x_over: float,
                   z_over: float, x_cage: float, z_cage: float, lead_m: float,
                   outer_margin_m: float = 0.02) -> tuple[float, float]:
    """Where the toe should head for, in the world (x, z) [m], in three phases:

    1. rise: while the toe is below the crossing height and short of the rim's or lip's
       outer face ``x_outer``, go up to ``z_over`` without passing ``x_outer - outer_margin_m`` and
       at most ``lead_m`` ahead of the hip (reaching straight for the cage would fling the
       toe into the rim from outside);
    2. cross: at height, go forward over the rim to the cage's x;
    3. descend: once past ``x_over`` (the inner face plus a margin), down onto
       (x_cage, z_cage).
    """
    if toe_x >= x_over:
        return x_cage, z_cage
    if toe_z < z_over - 0.01 and toe_x < x_outer:
        return min(x_outer - outer_margin_m, hip_x + lead_m), z_over
    return x_cage, z_over


def within_reach(hip_x: float, hip_z: float, tx: float, tz: float, r_min: float) -> float:
    """The height [m] to aim the toe at so that point (tx, tz) is no nearer the hip than the
    leg's shortest extension ``r_min``: ``tz`` itself when it is far enough; else the height,
    below the hip, at which the leg ``r_min`` long puts the toe at ``tx`` (it exists: a nearer
    point has |tx - hip_x| < r_min). Clamped along the ray to a point too near, the leg moves the
    toe past ``tx``: on a high basin floor the cage point, raised with the rear toes, comes within
    0.12 m of the hip, and the toes landed past the cage."""
    dx, dz = tx - hip_x, tz - hip_z
    if dx * dx + dz * dz >= r_min * r_min:
        return tz
    return hip_z - math.sqrt(max(0.0, r_min * r_min - dx * dx))


@dataclasses.dataclass(frozen=True)
class CageGeometry:
    """Where the cage is, in the world, as the controller knows it (sensed placement) [m].

    x_outer: the rim's or lip's outer face; inner_face(y): its inner face at lateral offset y;
    z_over: the height to cross it at; inset: how far inside the inner face to aim; over_margin:
    how far past the inner face before descending; lead: how far ahead of its hip the toe may
    be while rising; r_min, r_max: the leg's extension range in the approach; outer_margin: how
    far short of the outer face the toe stays until it is at the crossing height.

    The leg is wider than its toe: its two lower links pass either side of the toe's line, the
    outer side of each ``link_offset`` from it, and on a round basin the face is farther in at
    the outboard one. The face a leg must clear is the farther of the two (:meth:`face_x`);
    ``link_offset`` 0 reads it on the toe's line. ``keep_x``: a cage point nearer the hip than
    ``r_min`` is aimed at lower, at the cage point's x (:func:`within_reach`), not reached for along
    the ray to it."""

    x_outer: float
    inner_face: Callable[[float], float]
    z_over: float
    inset: float
    over_margin: float
    lead: float
    r_min: float
    r_max: float
    outer_margin: float = 0.02  # while rising, stay this far short of the outer face
    link_offset: float = 0.0
    keep_x: bool = False

    def face_x(self, y: float) -> float:
        """The inner face a leg whose toe is at lateral offset ``y`` [m] must clear: the farther
        one of its two lower links' [m]."""
        if self.link_offset == 0.0:
            return self.inner_face(y)
        return max(self.inner_face(y - self.link_offset), self.inner_face(y + self.link_offset))

    def cage_x(self, y: float) -> float:
        """The cage point's x for a toe at lateral offset ``y``: ``inset`` past :meth:`face_x` [m]."""
        return self.face_x(y) + self.inset


class PGCApproach:
    """The PGC template's approach: each of ``legs`` (toes not yet landed) is driven by the
    leg-space P-D over the rim and down onto the cage point at height ``z_cage(k)``.

    The geometry is read once on entry to the mode (:meth:`reset`) and held for the mode: the
    sensed placement it derives from is fixed by then, and a geometry built on demand (as the
    mount's, known only at the trial's reset) would otherwise be rebuilt on each of the nine
    reads per leg and tick. Without a reset (a template used on its own) it is read per tick."""

    name = "PGC"

    def __init__(self, geometry: CageGeometry, z_cage: Callable, gains: PGCGains,
                 legs: tuple[int, ...] = (0, 2), until_landed: bool = True) -> None:
        self.geo, self.z_cage, self.gains, self.legs = geometry, z_cage, gains, legs
        self.until_landed = until_landed  # in flight the toes may still skim the floor: keep going
        self._held: CageGeometry | None = None

    def reset(self, k) -> None:
        g = self.geo
        self._held = CageGeometry(**{f.name: getattr(g, f.name) for f in dataclasses.fields(CageGeometry)})

    def command(self, k):

        if self.until_landed and k.landed[0]:
            return Command()
        o, s = k.o, k.s
        g = self._held if self._held is not None else self.geo
        hx, hz = s.hip(True)
        z_cage = self.z_cage(k)
        out = {}
        for li in self.legs:
            toe = o.toe_pos[li]
            tx, tz = approach_point(toe[0], toe[2], hx, g.x_outer, g.face_x(toe[1]) + g.over_margin, g.z_over,
                                    g.cage_x(toe[1]), z_cage, g.lead, g.outer_margin)
            if g.keep_x:
                tz = within_reach(hx, hz, tx, tz, g.r_min)
            r_t, th_t = leg_target_for_point(hx, hz, s.phi, tx, tz, g.r_min, g.r_max)
            out[li] = LegPD(r_t, th_t, self.gains)
        return Command(legs=out)


class CageHold:
    """The cage hold: a toe on a rolling object sticks to it, so its world motion is the
    object's; a fore-aft P-D on each toe's motion [N/m, N*s/m, clipped to max_n N], added at the
    toe after the QP (which gave it vertical force only), stops the object. The D term reads the
    toe's velocity from the body's velocity and the encoders' rates
    (:meth:`robots.sagittal.SagittalState.toe_xd`): differencing the toe's position at 1 kHz made
    1 mm of position-estimate noise into ~1.4 m/s of velocity noise, and at kd 30 N*s/m a force
    noise at the clip that rocked the object (``--randomize lab``: 28 of 60 mounts failed the
    grasp's stillness; docs/experiments/mount-lab-noise.md)."""

    name = "cage_hold"

    def __init__(self, kp: float, kd: float, max_n: float, legs: tuple[int, ...] = (0, 2)) -> None:
        self.kp, self.kd, self.max_n, self.legs = kp, kd, max_n, legs
        self._x0: dict[int, float] = {}

    def reset(self, k) -> None:
        self._x0 = {}

    def command(self, k):
        if self.kp <= 0.0 and self.kd <= 0.0:
            return Command()
        out = {}
        x0, toes, s, qd = self._x0, k.o.toe_pos, k.s, k.o.qd
        kp, kd, cap = self.kp, self.kd, self.max_n
        for li in self.legs:
            x = toes[li][0]
            if li not in x0:
                x0[li] = x
            # max(-cap, min(cap, f)), written out (the same picks, NaN included).
            f = -kp * (x - x0[li]) - kd * s.toe_xd(li, qd)
            f = f if f < cap else cap
            f_obj = f if f > -cap else -cap
            out[li] = -f_obj  # the force on the robot at the toe pushes the object back
        return Command(toe_fx=out)


__all__ = ["CageGeometry", "CageHold", "PGCApproach", "PGCGains", "approach_point",
           "leg_target_for_point", "to_object_frame", "toe_in_cage", "LEG_SIDE"]
