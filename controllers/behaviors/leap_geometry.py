"""The robot's sagittal outline against a ledge's corner: how far each link passes from it; and
where the leap places the box (its centre, eq. 15's L0).

A fixed box's near top edge (the *corner*, a line across the robot's path at (x_edge, L1)) is
what a leap grazes: the chassis in DSS, the rear motors and legs in A2. The clearance is read
from recorded ground truth (the base's true pose) and the encoders (the legs' five-bar
geometry), in the sagittal plane, since the box is wider than the robot.

Shapes (pybullet's ``minitaur.urdf`` collision geometry, projected on the x-z plane):

* chassis: the base box 0.33 m x 0.07 m (its side rails, 0.34 x 0.04 m, lie inside it);
* motors: discs of radius 0.0434 m about each hip axis;
* legs: each leg's two upper links (hip to knee, 0.115 m) and two lower links (knee to toe
  tip, 0.2 m), 1 cm thick.

Checked against pybullet's ``getClosestPoints`` between the base link and the box: the same
minimum to 0.1 mm; and against a 1 mm probe cylinder on the corner, with the robot posed where
the high box's trials pass closest (``tests/test_leap_pybullet.py``): the lower links, motors
and chassis the same to 0.1 mm, the upper links 0-5 mm conservative (the outline runs them
from the hip axis itself).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from robots.minitaur import constants as C

CHASSIS_HALF_LENGTH_M = 0.165
CHASSIS_HALF_HEIGHT_M = 0.035
MOTOR_RADIUS_M = 0.0434
LINK_HALF_WIDTH_M = 0.005

#: Motor angle channels of the recorded trajectory, in :data:`C.MOTOR_NAMES` order.
MOTOR_CHANNELS = tuple("q." + n.replace("motor_", "").replace("_joint", "") for n in C.MOTOR_NAMES)


def _segment_distance(px: float, pz: float, ax: np.ndarray, az: np.ndarray, bx: np.ndarray,
                      bz: np.ndarray) -> np.ndarray:
    """Distance [m] from the point (px, pz) to the segments a-b (arrays, one per tick)."""
    vx, vz = bx - ax, bz - az
    length2 = np.maximum(vx * vx + vz * vz, 1e-12)
    u = np.clip(((px - ax) * vx + (pz - az) * vz) / length2, 0.0, 1.0)
    return np.hypot(px - (ax + u * vx), pz - (az + u * vz))


def chassis_distance(x: np.ndarray, z: np.ndarray, phi: np.ndarray, cx: np.ndarray, cz: float) -> np.ndarray:
    """Signed distance [m] from the point (cx, cz) to the chassis box of a base at (x, z),
    pitched phi (nose-up positive) [m, rad]; negative inside."""
    c, s = np.cos(phi), np.sin(phi)
    dx, dz = cx - x, cz - z
    bx, bz = c * dx + s * dz, -s * dx + c * dz  # in body axes
    ox, oz = np.abs(bx) - CHASSIS_HALF_LENGTH_M, np.abs(bz) - CHASSIS_HALF_HEIGHT_M
    outside = np.hypot(np.maximum(ox, 0.0), np.maximum(oz, 0.0))
    return np.where((ox < 0.0) & (oz < 0.0), np.maximum(ox, oz), outside)


def corner_clearance_parts(x: np.ndarray, z: np.ndarray, phi: np.ndarray, q: np.ndarray,
                           corner_x: np.ndarray | float, corner_z: float) -> dict[str, np.ndarray]:
    """Per tick, the distance [m] from the corner (corner_x, corner_z) to each part of the
    robot: ``chassis``, ``motor.<leg>``, ``upper.<leg>``, ``lower.<leg>`` (legs FL, RL, FR, RR).

    x, z, phi: the base's pose [m, rad]; q: (8, n) motor angles [rad] in :data:`C.MOTOR_NAMES`
    order (raw angle times direction, as recorded)."""
    x, z, phi = np.asarray(x, float), np.asarray(z, float), np.asarray(phi, float)
    cx = np.broadcast_to(np.asarray(corner_x, float), x.shape)
    c, s = np.cos(phi), np.sin(phi)
    out = {"chassis": chassis_distance(x, z, phi, cx, corner_z)}
    for leg, ab in enumerate(C.LEG_ABBREV):
        q_l, q_r = np.asarray(q[2 * leg], float), np.asarray(q[2 * leg + 1], float)
        fore = 1.0 if C.LEG_IS_FRONT[leg] else -1.0
        hx, hz = x + fore * C.HIP_X_M * c, z + fore * C.HIP_X_M * s
        qm = 0.5 * (q_l + q_r)
        theta_a = C.LEG_SIDE[leg] * 0.5 * (q_l - q_r) + phi  # world leg angle, toe forward +
        r = -C.UPPER_LEG_M * np.cos(qm) + np.sqrt(C.LOWER_LEG_M ** 2 - (C.UPPER_LEG_M * np.sin(qm)) ** 2)
        half_opening = math.pi - qm  # each upper link's angle from the leg axis
        tx, tz = hx + r * np.sin(theta_a), hz - r * np.cos(theta_a)
        out[f"motor.{ab}"] = np.hypot(cx - hx, corner_z - hz) - MOTOR_RADIUS_M
        upper, lower = [], []
        for sign in (1.0, -1.0):
            a = theta_a + sign * half_opening
            kx, kz = hx + C.UPPER_LEG_M * np.sin(a), hz - C.UPPER_LEG_M * np.cos(a)
            upper.append(_segment_distance(cx, corner_z, hx, hz, kx, kz))
            lower.append(_segment_distance(cx, corner_z, kx, kz, tx, tz))
        out[f"upper.{ab}"] = np.minimum(*upper) - LINK_HALF_WIDTH_M
        out[f"lower.{ab}"] = np.minimum(*lower) - LINK_HALF_WIDTH_M
    return out


def lower_link_clearance(hx, hz, tx: float, tz: float, corner_x: float, corner_z: float) -> np.ndarray:
    """Distance [m] from the corner to a leg's two lower links, less their half width, for a
    hip at (hx, hz) (arrays: candidate poses) whose toe stands at (tx, tz): the five-bar's
    knees from the law of cosines (the same outline as :func:`corner_clearance_parts`). What a
    controller can evaluate from its own estimate (the toe from forward kinematics, the corner
    from the sensed ledge) for a pose it is about to command."""
    hx, hz = np.asarray(hx, float), np.asarray(hz, float)
    r = np.clip(np.hypot(tx - hx, tz - hz), C.R_MIN_M + 1e-6, C.R_MAX_M - 1e-6)
    theta_a = np.arctan2(tx - hx, -(tz - hz))
    cos_h = np.clip((C.UPPER_LEG_M ** 2 + r * r - C.LOWER_LEG_M ** 2) / (2.0 * C.UPPER_LEG_M * r), -1.0, 1.0)
    half_opening = np.arccos(cos_h)
    tx_a, tz_a = np.full_like(hx, tx), np.full_like(hz, tz)
    out = []
    for sign in (1.0, -1.0):
        a = theta_a + sign * half_opening
        kx, kz = hx + C.UPPER_LEG_M * np.sin(a), hz - C.UPPER_LEG_M * np.cos(a)
        out.append(_segment_distance(corner_x, corner_z, kx, kz, tx_a, tz_a))
    return np.minimum(*out) - LINK_HALF_WIDTH_M


def corner_clearance(v, corner_x: np.ndarray, corner_z: float, start: int, legs_until: int | None
                     ) -> dict[str, float]:
    """The trial's corner clearances [m] from tick ``start`` on: ``corner_clearance_base_m``
    (chassis), ``corner_clearance_motors_m``, ``corner_clearance_legs_m`` (until tick
    ``legs_until``, the landing on the ledge, after which the toes stand on the top by design;
    None: to the end) and ``corner_clearance_m``, the least of them; ``corner_clearance_t_s``
    when it happened [s]. ``v`` is a :class:`controllers.criteria.TrialView`."""
    sl = slice(start, None)
    q = np.stack([v.get(n)[sl] for n in MOTOR_CHANNELS])
    parts = corner_clearance_parts(v.get("x")[sl], v.get("z")[sl], v.get("phi")[sl], q,
                                   np.asarray(corner_x)[sl], corner_z)
    n = len(parts["chassis"])
    if n == 0:
        return {}
    leg_end = n if legs_until is None else max(1, min(n, legs_until - start))
    base = parts["chassis"]
    motors = np.min([parts[f"motor.{a}"] for a in C.LEG_ABBREV], axis=0)
    legs = np.min([parts[f"{k}.{a}"][:leg_end] for a in C.LEG_ABBREV for k in ("upper", "lower")], axis=0)
    every = np.minimum(base, motors)
    every[:leg_end] = np.minimum(every[:leg_end], legs)
    k = int(np.argmin(every))
    return {"corner_clearance_base_m": float(base.min()), "corner_clearance_motors_m": float(motors.min()),
            "corner_clearance_legs_m": float(legs.min()), "corner_clearance_m": float(every[k]),
            "corner_clearance_t_s": float(v.t[start + k])}


def ledge_metrics(v, near_edge_x_m: float, top_m: float, last_stance: str = "DSS") -> dict[str, float]:
    """A leap's metrics against the box, from the record ``v`` (a :class:`controllers.criteria.TrialView`)
    [m]: ``rear_toes_min_x_from_edge_end_m``, where the rear toes end from the near edge (< 0: behind
    it), and from DSG's entry on :func:`corner_clearance`, the legs until the landing on the ledge
    after ``last_stance`` (their toes then stand on the top by design). ``near_edge_x_m``: the near
    edge's x from the box's centre (recorded as ``obj_x``) [m]."""
    from controllers.criteria import ledge_touchdown_tick

    edge = v.get("obj_x") + near_edge_x_m
    rear_toes = np.minimum(v.get("toe_x.RL"), v.get("toe_x.RR"))
    out = {"rear_toes_min_x_from_edge_end_m": float(rear_toes[-1] - edge[-1])}
    enter = v.transition(dst="DSG")
    if enter is not None:
        out.update(corner_clearance(v, edge, top_m, v.tick_of(enter.t_s), ledge_touchdown_tick(v, last_stance)))
    return out


def box_x_nominal(p: Any, spec: Any) -> float:
    """World x of box ``spec``'s centre for a leap with parameters ``p``: its face ``p.standoff_m``
    ahead of the rear toes at the start (legs ``p.start_leg_angle_rad`` toe-forward) [m]."""
    return -C.HIP_X_M + p.crouch_extension_m * math.sin(p.start_leg_angle_rad) + p.standoff_m - spec.near_edge_x_m


def l0_m(p: Any, spec: Any) -> float:
    """Eq. 15's L0: the distance the front hip must travel to be over the edge [m]."""
    return box_x_nominal(p, spec) + spec.near_edge_x_m - C.HIP_X_M


__all__ = ["MOTOR_CHANNELS", "box_x_nominal", "chassis_distance", "corner_clearance", "corner_clearance_parts",
           "l0_m", "ledge_metrics", "lower_link_clearance"]
