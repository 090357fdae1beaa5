"""Kinematics of Minitaur's symmetric coaxial five-bar legs, in scalar ``math``.

Each leg has two coaxial motors with angles q_L, q_R [rad] (pybullet's raw angle times the
motor's direction). The mean q_m = (q_L + q_R)/2 sets the extension r (hip axis to toe):

    r = -l1 cos q_m + sqrt(l2^2 - l1^2 sin^2 q_m)

and the half-difference sets the leg angle theta = side * (q_L - q_R)/2, measured in the body
frame from the body's downward axis, positive with the toe forward (+x). A body pitched
nose-up by phi turns a leg of body angle theta to world angle theta_a = theta + phi.

The toe relative to its hip, in body axes (x forward, z up): p = r (sin theta, -cos theta).
Scalar math rather than small numpy arrays: this runs at 1 kHz for four legs, and numpy's
per-call overhead on 2-vectors dominates otherwise (see docs/speed.md).
"""

from __future__ import annotations

import math

from robots.minitaur.constants import LOWER_LEG_M, UPPER_LEG_M

L1 = UPPER_LEG_M
L2 = LOWER_LEG_M


def extension(q_mean: float) -> float:
    """Leg extension r [m] for mean motor angle q_mean [rad]."""
    s = math.sin(q_mean)
    return -L1 * math.cos(q_mean) + math.sqrt(L2 * L2 - L1 * L1 * s * s)


def extension_rate(q_mean: float) -> float:
    """dr/dq_mean [m/rad]."""
    s = math.sin(q_mean)
    c = math.cos(q_mean)
    return L1 * s - L1 * L1 * s * c / math.sqrt(L2 * L2 - L1 * L1 * s * s)


def mean_angle(r: float) -> float:
    """Inverse of :func:`extension`: q_mean [rad] for r [m] (law of cosines)."""
    c = (L2 * L2 - L1 * L1 - r * r) / (2.0 * r * L1)
    return math.acos(max(-1.0, min(1.0, c)))


def leg_polar(q_l: float, q_r: float, side: int) -> tuple[float, float]:
    """(r [m], theta [rad]) of a leg from its motor angles; side +1 left, -1 right."""
    return extension(0.5 * (q_l + q_r)), side * 0.5 * (q_l - q_r)


def motor_angles(r: float, theta: float, side: int) -> tuple[float, float]:
    """(q_L, q_R) [rad] that put the leg at extension r [m] and body angle theta [rad]."""
    qm = mean_angle(r)
    half = side * theta
    return qm + half, qm - half


def knee_angle(q_mean: float) -> float:
    """Knee joint angle [rad] (before the motor direction sign) that closes the five-bar.

    gamma = pi - q_mean is the half opening of the upper links about the leg axis; the
    lower link meets the axis at alpha = asin(l1 sin gamma / l2); the knee turns by
    -(gamma + alpha). At q_mean = pi/2 this is -2.1829, pybullet_envs' -2.1834.
    """
    gamma = math.pi - q_mean
    alpha = math.asin(L1 * math.sin(gamma) / L2)
    return -(gamma + alpha)


def toe_in_body(r: float, theta: float) -> tuple[float, float]:
    """Toe relative to its hip in body axes: (x [m], z [m])."""
    return r * math.sin(theta), -r * math.cos(theta)


def jacobian(q_l: float, q_r: float, side: int) -> tuple[float, float, float, float]:
    """J = d(toe_x, toe_z)/d(q_L, q_R) in body axes, row-major (J00, J01, J10, J11) [m/rad].

    With p = r(q_m) (sin theta, -cos theta), q_m = (q_L+q_R)/2, theta = side (q_L-q_R)/2:
    dp/dq_L = 0.5 r' u + 0.5 side r n,  dp/dq_R = 0.5 r' u - 0.5 side r n,
    u = (sin theta, -cos theta) (along the leg), n = (cos theta, sin theta) (across it).
    """
    qm = 0.5 * (q_l + q_r)
    th = side * 0.5 * (q_l - q_r)
    r = extension(qm)
    dr = extension_rate(qm)
    st, ct = math.sin(th), math.cos(th)
    ax, az = 0.5 * dr * st, -0.5 * dr * ct
    bx, bz = 0.5 * side * r * ct, 0.5 * side * r * st
    return ax + bx, ax - bx, az + bz, az - bz


def motor_torques_for_force(
    q_l: float, q_r: float, side: int, phi: float, fx: float, fz: float
) -> tuple[float, float]:
    """Motor torques (tau_L, tau_R) [N*m] for a ground reaction force (fx, fz) [N] on the toe.

    (fx, fz) is the force the ground exerts ON the robot, in world axes; the leg must push
    the ground with the opposite force, so tau = -J_w^T f with J_w = R(phi) J the Jacobian
    in world axes (pitch phi positive nose-up rotates body x toward +z).
    """
    j00, j01, j10, j11 = jacobian(q_l, q_r, side)
    c, s = math.cos(phi), math.sin(phi)
    # Force in body axes: f_b = R^T f.
    fbx = c * fx + s * fz
    fbz = -s * fx + c * fz
    return -(j00 * fbx + j10 * fbz), -(j01 * fbx + j11 * fbz)


def torque_matrix(q_l: float, q_r: float, side: int, phi: float) -> tuple[float, float, float, float]:
    """The 2x2 matrix T with (tau_L, tau_R) = T @ (fx, fz), row-major, for world-axis forces."""
    qm = 0.5 * (q_l + q_r)
    return torque_matrix_polar(extension(qm), extension_rate(qm), side * 0.5 * (q_l - q_r) + phi, side)


def torque_matrix_polar(r: float, dr: float, theta_a: float, side: int) -> tuple[float, float, float, float]:
    """:func:`torque_matrix` from the leg's extension r [m], dr/dq_mean [m/rad] and world
    angle theta_a = theta + phi [rad] (what the sagittal state already holds).

    In world axes the Jacobian's columns are 0.5 r' u +- 0.5 side r n with u = (sin th_a,
    -cos th_a) and n = (cos th_a, sin th_a); T = -J_w^T.
    """
    st, ct = math.sin(theta_a), math.cos(theta_a)
    ax, az = 0.5 * dr * st, -0.5 * dr * ct
    bx, bz = 0.5 * side * r * ct, 0.5 * side * r * st
    return -(ax + bx), -(az + bz), -(ax - bx), -(az - bz)
