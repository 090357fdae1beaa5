"""Fore-aft slot hopper (FSH) template, paper section 2.2, eq. 2.

The FSH is the sagittal body in single stance (here: on the rear leg) whose *aerial* front hip
is the point that interacts with objects. Its control affordances (u_x, u_z) [N] are the
horizontal and vertical force the stance leg puts on the body (the paper's eqs. 9-10 use them
that way: u_z = u_x / mu keeps the stance toe inside the friction cone).

This module holds
(a) the template's kinematics and its model dynamics (eq. 2, reproduced as printed), for
    simulating and testing the template itself, and
(b) ``FrontHipServo``, a PD on the front hip position/velocity that returns (u_x, u_z), and
    ``fsh_wrench``, which turns (u_x, u_z) into the body wrench request (F_x, F_z, M) that the
    force allocation consumes, and
(c) the template as the behaviors command it, open loop in single stance on the rear pair:
    ``PinnedToePush`` (eqs. 9-10, the dismount's SSG: eq. 10's map is the driver's J^T)
    and ``RearPush`` (eq. 15's constant u_x, the leap's SSG). No behavior servoes the front hip
    in closed loop (the servo's template command was removed for that reason). The leap's SSG
    parameters (``ssg_*``) are declared here in :class:`RearPushParams`.

Conventions (DESIGN.md): x forward, z up, pitch phi positive nose-up; d is half the hip-to-hip
length. The paper writes the hips as [x z] +- d [cos phi, sin phi] with the +- paired to r/f;
with x forward the *front* hip is the + one (front hip height ~ z + d phi), as in
robots/sagittal.py.
"""

from __future__ import annotations

import dataclasses
import math

from controllers.commands import REAR_LEGS, Command, Stance, ToeForce, pair_mid
from controllers.params import param
from robots.minitaur.constants import GRAVITY_MPS2, HIP_X_M, MASS_KG, PITCH_INERTIA_KGM2

__all__ = [
    "hip_positions",
    "hip_positions_small_angle",
    "hip_velocities",
    "kappa",
    "fsh_dynamics",
    "FrontHipGains",
    "FrontHipTarget",
    "FrontHipServo",
    "fsh_wrench",
    "front_hip_acceleration",
    "ssg_toe_force",
    "PinnedToePush",
    "RearPush",
    "RearPushParams",
]


# --------------------------------------------------------------------------------------------
# (a) kinematics and the model dynamics


def hip_positions(x: float, z: float, phi: float, d: float = HIP_X_M
                  ) -> tuple[float, float, float, float]:
    """Exact hip positions (x_r, z_r, x_f, z_f) [m] from the COM (x, z) [m], pitch phi [rad]
    and half body length d [m]: [x z] -/+ d [cos phi, sin phi]."""
    c, s = d * math.cos(phi), d * math.sin(phi)
    return x - c, z - s, x + c, z + s


def hip_positions_small_angle(x: float, z: float, phi: float, d: float = HIP_X_M
                              ) -> tuple[float, float, float, float]:
    """The paper's approximation [x z] -/+ d [1, phi] (sin phi ~ phi, cos phi ~ 1) [m].
    Its error is O(phi^2): d (1 - cos phi) ~ d phi^2 / 2 in x, d (phi - sin phi) ~ d phi^3 / 6
    in z."""
    return x - d, z - d * phi, x + d, z + d * phi


def hip_velocities(xd: float, zd: float, phi: float, phid: float, d: float = HIP_X_M
                   ) -> tuple[float, float, float, float]:
    """Exact hip velocities (xd_r, zd_r, xd_f, zd_f) [m/s] from the COM velocity [m/s], pitch
    [rad] and pitch rate [rad/s]: the time derivative of ``hip_positions``."""
    vx, vz = -d * math.sin(phi) * phid, d * math.cos(phi) * phid
    return xd - vx, zd - vz, xd + vx, zd + vz


def kappa(i_b: float = PITCH_INERTIA_KGM2, m_b: float = MASS_KG, d: float = HIP_X_M) -> float:
    """Non-dimensional pitch inertia kappa = i_b / (m_b d^2) [-] (the slot hopper's [27]);
    kappa = 1 is the dumbbell whose hips are each other's centres of percussion.
    Minitaur: 0.165 / (6 * 0.21^2) ~ 0.62."""
    return i_b / (m_b * d * d)


def fsh_dynamics(x_r: float, z_r: float, u_x: float, u_z: float, m_b: float, kappa: float,
                 g: float = GRAVITY_MPS2) -> tuple[float, float, float, float]:
    """Eq. 2 of the paper, reproduced term by term AS PRINTED, O(eps^2) dropped.

    Returns (zdd_r, zdd_f, xdd_r, xdd_f) [m/s^2], the rear (stance) and front (aerial) hip
    accelerations in single stance, from the rear hip position (x_r, z_r) [m] relative to the
    stance toe (so sqrt(x_r^2 + z_r^2) is the stance leg's length; the paper does not say,
    the square root implies it), the affordances u_x, u_z [N], body mass m_b [kg] and
    non-dimensional inertia kappa [-]:

        zdd_r = -g m_b kappa + u_z (m_b + 1) / m_b - u_x (1 + kappa) x_r / (m_b kappa l)
        zdd_f = -g + u_z (1 - kappa) / (m_b kappa) + u_x (-1 + kappa) x_r / (m_b kappa l)
        xdd_r = u_x / m_b + u_z x_r / (m_b l)
        xdd_f = u_x / m_b                                  with l = sqrt(x_r^2 + z_r^2)

    Read with care, it is a model to compare against, not one to invert for control: as
    printed the terms are not all dimensionally consistent (-g m_b kappa; (m_b + 1) / m_b
    adds 1 to a mass), and for a rigid body of inertia kappa m_b d^2 a vertical force u at the
    rear hip gives the front hip u (kappa - 1) / (m_b kappa), the opposite sign of the printed
    u_z (1 - kappa) / (m_b kappa). ``FrontHipServo`` and ``fsh_wrench`` therefore use only its
    exact row xdd_f = u_x / m_b plus rigid-body kinematics (see ``fsh_wrench``).
    """
    l = math.sqrt(x_r * x_r + z_r * z_r)
    zdd_r = -g * m_b * kappa + u_z * (m_b + 1.0) / m_b - u_x * (1.0 + kappa) * x_r / (m_b * kappa * l)
    zdd_f = -g + u_z * (1.0 - kappa) / (m_b * kappa) + u_x * (-1.0 + kappa) * x_r / (m_b * kappa * l)
    xdd_r = u_x / m_b + u_z * x_r / (m_b * l)
    xdd_f = u_x / m_b
    return zdd_r, zdd_f, xdd_r, xdd_f


# --------------------------------------------------------------------------------------------
# (b) the controller


@dataclasses.dataclass
class FrontHipGains:
    """PD gains on the front hip [1/s^2, 1/s]. Default: critically damped at 15 rad/s
    (settling ~0.3 s, the scale of a single-stance phase)."""

    kp_x: float = 225.0
    kd_x: float = 30.0
    kp_z: float = 225.0
    kd_z: float = 30.0


@dataclasses.dataclass
class FrontHipTarget:
    """Front hip target: position [m], velocity [m/s], feed-forward acceleration [m/s^2]."""

    x_f: float
    z_f: float
    xd_f: float = 0.0
    zd_f: float = 0.0
    xdd_f: float = 0.0
    zdd_f: float = 0.0


class FrontHipServo:
    """PD servo of the aerial front hip, returning the FSH affordances (u_x, u_z) [N].

    The front hip is servoed as a point of mass m_b, which is eq. 2's own reading in x
    (xdd_f = u_x / m_b, exact there):

        a = kp (p* - p) + kd (v* - v) + a*_ff            desired front-hip acceleration
        u = m_b a + (0, m_b g)                           the (0, m_b g) is the gravity
                                                         feed-forward (``gravity_ff``)

    so at the target (p = p*, v = v*, no feed-forward) the output is exactly (0, m_b g) with
    the feed-forward on, (0, 0) with it off. ``fsh_wrench`` then turns u into the body wrench
    that gives the real (rigid) body's front hip the acceleration u / m_b - g z_hat.
    """

    def __init__(self, gains: FrontHipGains | None = None, m_b: float = MASS_KG,
                 g: float = GRAVITY_MPS2, gravity_ff: bool = True) -> None:
        self.gains = gains or FrontHipGains()
        self.m_b = m_b
        self.g = g
        self.gravity_ff = gravity_ff

    def acceleration(self, x_f: float, z_f: float, xd_f: float, zd_f: float,
                     target: FrontHipTarget) -> tuple[float, float]:
        """Desired front-hip acceleration (a_x, a_z) [m/s^2] (PD + feed-forward)."""
        k = self.gains
        a_x = k.kp_x * (target.x_f - x_f) + k.kd_x * (target.xd_f - xd_f) + target.xdd_f
        a_z = k.kp_z * (target.z_f - z_f) + k.kd_z * (target.zd_f - zd_f) + target.zdd_f
        return a_x, a_z

    def __call__(self, x_f: float, z_f: float, xd_f: float, zd_f: float,
                 target: FrontHipTarget) -> tuple[float, float]:
        """Affordances (u_x, u_z) [N] from the front hip position [m] and velocity [m/s]."""
        a_x, a_z = self.acceleration(x_f, z_f, xd_f, zd_f, target)
        u_z = self.m_b * a_z
        if self.gravity_ff:
            u_z += self.m_b * self.g
        return self.m_b * a_x, u_z


def front_hip_acceleration(F_x: float, F_z: float, M: float, phi: float, phid: float,
                           m_b: float = MASS_KG, i_b: float = PITCH_INERTIA_KGM2,
                           d: float = HIP_X_M, g: float = GRAVITY_MPS2) -> tuple[float, float]:
    """Rigid-body forward model: front hip acceleration (a_x, a_z) [m/s^2] of a free planar
    body under the wrench (F_x, F_z [N], M [N*m] nose-up about the COM) and gravity:
    a_f = F / m_b - g z_hat + phidd n - phid^2 r, with r = d (cos, sin) phi the hip from the
    COM, n = d (-sin, cos) phi, phidd = M / i_b."""
    c, s = math.cos(phi), math.sin(phi)
    alpha = M / i_b
    w2 = phid * phid
    return (F_x / m_b - alpha * d * s - w2 * d * c,
            F_z / m_b - g + alpha * d * c - w2 * d * s)


def fsh_wrench(u_x: float, u_z: float, phi: float, phid: float, *,
               m_b: float = MASS_KG, i_b: float = PITCH_INERTIA_KGM2, d: float = HIP_X_M,
               p_stance: tuple[float, float] | None = None, M: float = 0.0,
               ) -> tuple[float, float, float]:
    """Body wrench (F_x, F_z [N], M [N*m] nose-up) that gives the front hip of the rigid body
    (mass m_b [kg], pitch inertia i_b [kg m^2], hip at d [m] from the COM, pitch phi [rad],
    rate phid [rad/s]) the acceleration the servo asked for, u / m_b - g z_hat.

    Rigid-body kinematics of the hip point (see ``front_hip_acceleration``) give two
    equations for three unknowns; the third comes from the contact:

    - ``p_stance`` = (px, pz) [m], the stance toe relative to the COM (single stance, the
      FSH's case): the force must act through that toe, M = px F_z - pz F_x, so the
      allocation with only that leg in contact can meet the wrench exactly. A 2x2 solve; it
      is singular when the toe lies where a push moves the front hip not at all (for a toe
      under the rear hip, kappa = 1), where a damped least-squares solve keeps it finite.
    - otherwise the moment is chosen by the caller (``M``, e.g. a pitch template's), and
      F = u + m_b phid^2 r - m_b (M / i_b) n. With M = 0 and phid = 0 this is F = u: the
      front hip then moves like the COM (the remark after eq. 2).

    In single stance the two outputs use up the wrench: the pitch is then the internal
    dynamics of servoing the front hip and nothing stabilises it (in a test from rest it
    diverges after ~0.15 s). That suits the FSH's short single-stance phases (SSG ends at the
    front hip's apex or over the ledge); hold it longer only with a pitch objective.
    """
    c, s = math.cos(phi), math.sin(phi)
    rx, rz = d * c, d * s  # front hip from the COM
    nx, nz = -rz, rx  # d/dphi of r
    w2 = phid * phid
    if p_stance is None:
        a = M / i_b
        return (u_x + m_b * (w2 * rx - a * nx), u_z + m_b * (w2 * rz - a * nz), M)
    px, pz = p_stance
    # F / m_b + (px F_z - pz F_x) n / i_b = u / m_b + phid^2 r    ->    B F = b
    b0 = u_x / m_b + w2 * rx
    b1 = u_z / m_b + w2 * rz
    B00, B01 = 1.0 / m_b - pz * nx / i_b, px * nx / i_b
    B10, B11 = -pz * nz / i_b, 1.0 / m_b + px * nz / i_b
    det = B00 * B11 - B01 * B10
    scale = 1.0 / (m_b * m_b)
    if abs(det) > 1e-3 * scale:
        F_x = (B11 * b0 - B01 * b1) / det
        F_z = (B00 * b1 - B10 * b0) / det
    else:  # damped least squares F = B^T (B B^T + eps I)^-1 b: finite, best effort
        eps = 1e-3 * scale
        S00 = B00 * B00 + B01 * B01 + eps
        S01 = B00 * B10 + B01 * B11
        S11 = B10 * B10 + B11 * B11 + eps
        dS = S00 * S11 - S01 * S01
        y0 = (S11 * b0 - S01 * b1) / dS
        y1 = (S00 * b1 - S01 * b0) / dS
        F_x = B00 * y0 + B10 * y1
        F_z = B01 * y0 + B11 * y1
    return F_x, F_z, px * F_z - pz * F_x


def ssg_toe_force(u_x_n: float, mu: float) -> tuple[float, float]:
    """Eq. 9: the rear stance force on the robot (f_x, f_z) [N] = (-u_x, u_x / mu): u_x backward
    [N], u_z = u_x / mu the least normal force that keeps the toe pinned for friction mu."""
    if mu <= 0.0:
        raise ValueError("mu must be > 0")
    return -u_x_n, u_x_n / mu


class PinnedToePush:
    """The FSH template's open-loop affordance in single stance (the dismount's SSG, eqs. 9-10):
    each toe of ``legs`` pushes with its share of eq. 9's force (-u_x, u_x / mu) [N] through
    the leg's J^T (eq. 10's map), u_z = u_x / mu the least normal force that keeps it pinned."""

    name = "ssg_rear_eq9"

    def __init__(self, u_x_n: float, mu: float, legs: tuple[int, ...] = REAR_LEGS) -> None:
        fx, fz = ssg_toe_force(u_x_n, mu)
        self.legs = legs
        self.force = ToeForce(fx / len(legs), fz / len(legs))

    def command(self, k) -> Command:
        return Command(legs={li: self.force for li in self.legs})


class RearPush:
    """The FSH template's constant-acceleration push in rear stance (the leap's SSG, eq. 15's
    u_x): a force on the rear toes along the line from the toes to the COM, so it carries no
    pitch moment, with horizontal component m u_x [N] (u_x [m/s^2]); by eq. 2 the aerial front
    hip then accelerates at u_x toward the ledge."""

    name = "rear_push"

    def __init__(self, u_x_mps2: float, mu: float | tuple[float, float] | None = None) -> None:
        self.u_x, self.mu = u_x_mps2, mu

    def command(self, k) -> Command:
        tp, s = k.o.toe_pos, k.s
        dx = s.com_x - pair_mid(tp, front=False, axis=0)
        dz = s.com_z - pair_mid(tp, front=False, axis=2)
        fx = MASS_KG * self.u_x
        fz = fx * dz / max(dx, 0.05)  # along the toe-COM line
        return Command(stance=Stance((fx, fz, 0.0), False, True, self.mu))


@dataclasses.dataclass
class RearPushParams:
    """The leap's SSG: the rear pair's push (:class:`RearPush`, eq. 15's u_x) and its timeout."""

    ssg_ux_mps2: float = param(5.0, "targets", "eq. 15's u_x: SSG's horizontal acceleration [m/s^2]")
    ssg_timeout_s: float = param(0.15, "settings")
    ssg_push: bool = param(True, "settings", "SSG pushes with the rear pair (eq. 15's u_x); off: the rear legs "
                           "recirculate as in A1 and the rear toes roll off with the pitch-up")

    def rear_push(self, mu: float | tuple[float, float] | None = None) -> RearPush:
        """SSG's push at ``ssg_ux_mps2``; ``mu``: the QP's friction bound."""
        return RearPush(self.ssg_ux_mps2, mu)
