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
from typing import Protocol

from robots.minitaur import kinematics as K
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


@dataclasses.dataclass
class PGCGains:
    """Leg-space P-D: extension [N/m, N*s/m] and angle [N*m/rad, N*m*s/rad]."""

    kp_r: float = 900.0
    kd_r: float = 20.0
    kp_theta: float = 25.0
    kd_theta: float = 0.5


def leg_target_for_point(hip_x: float, hip_z: float, phi: float, tx: float, tz: float,
                         r_min: float, r_max: float) -> tuple[float, float]:
    """(r [m], body-frame angle theta [rad]) that put the toe at world point (tx, tz) from a
    hip at (hip_x, hip_z), extension clamped to [r_min, r_max]."""
    dx, dz = tx - hip_x, tz - hip_z
    r = math.hypot(dx, dz)
    theta_a = math.atan2(dx, -dz)
    return min(max(r, r_min), r_max), theta_a - phi


def leg_target_rates(hip_x: float, hip_z: float, hip_xd: float, hip_zd: float, phid: float,
                     tx: float, tz: float) -> tuple[float, float]:
    """(r_dot*, theta_dot*) [m/s, rad/s] that keep the toe on a fixed world point (tx, tz)
    while the hip moves: the P-D tracks them so the toe arrives with no velocity of its own
    in the world (it would otherwise shove a rolling object on touchdown)."""
    dx, dz = tx - hip_x, tz - hip_z
    r2 = dx * dx + dz * dz
    if r2 < 1e-8:
        return 0.0, 0.0
    r = math.sqrt(r2)
    return -(dx * hip_xd + dz * hip_zd) / r, (dz * hip_xd - dx * hip_zd) / r2 - phid


def leg_pd_torques(q_l: float, q_r: float, qd_l: float, qd_r: float, side: int, r_t: float,
                   theta_t: float, g: PGCGains, rd_t: float = 0.0, thetad_t: float = 0.0) -> tuple[float, float]:
    """Motor torques [N*m] of the leg-space P-D toward (r_t, theta_t) at rates (rd_t, thetad_t).

    F_r = kp_r (r* - r) + kd_r (r_dot* - r_dot) and tau_th = kp_th (theta* - theta) +
    kd_th (theta_dot* - theta_dot) are generalized forces on (r, theta); with r = r(q_m),
    q_m = (q_L+q_R)/2 and theta = side (q_L - q_R)/2 the motor torques are
    tau_L,R = (F_r r' +- side tau_theta) / 2.
    """
    qm = 0.5 * (q_l + q_r)
    dr = K.extension_rate(qm)
    r = K.extension(qm)
    rdot = dr * 0.5 * (qd_l + qd_r)
    th = side * 0.5 * (q_l - q_r)
    thdot = side * 0.5 * (qd_l - qd_r)
    f_r = g.kp_r * (r_t - r) + g.kd_r * (rd_t - rdot)
    t_th = g.kp_theta * (theta_t - th) + g.kd_theta * (thetad_t - thdot)
    return 0.5 * (f_r * dr + side * t_th), 0.5 * (f_r * dr - side * t_th)


def approach_point(toe_x: float, toe_z: float, hip_x: float, x_outer: float, x_over: float,
                   z_over: float, x_cage: float, z_cage: float, lead_m: float) -> tuple[float, float]:
    """Where the toe should head for, in the world (x, z) [m], in three phases:

    1. rise: while the toe is below the crossing height and short of the rim's or lip's
       outer face ``x_outer``, go up to ``z_over`` without passing ``x_outer`` minus 2 cm and
       at most ``lead_m`` ahead of the hip (reaching straight for the cage would fling the
       toe into the rim from outside);
    2. cross: at height, go forward over the rim to the cage's x;
    3. descend: once past ``x_over`` (the inner face plus a margin), down onto
       (x_cage, z_cage).
    """
    if toe_x >= x_over:
        return x_cage, z_cage
    if toe_z < z_over - 0.01 and toe_x < x_outer:
        return min(x_outer - 0.02, hip_x + lead_m), z_over
    return x_cage, z_over


__all__ = ["PGCGains", "approach_point", "leg_pd_torques", "leg_target_for_point", "leg_target_rates", "to_object_frame",
           "toe_in_cage", "LEG_SIDE"]
