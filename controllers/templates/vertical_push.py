"""The dismount's push off the object (paper section 3.3, eqs. 8 and 10): energy injected with
the front toes' ground reaction kept vertical, so the released object feels no horizontal force.

* :func:`eq8_vertical_push` and :func:`leg_force_to_grf`: eq. 8's leg inputs and the ground
  reaction they make.
* :class:`VerticalPush`: the DSS template — a body wrench on both pairs with the front pair's
  friction bound 0 (the QP's statement of eq. 8), pitch ramped toward a target.
"""

from __future__ import annotations

import math

from controllers.commands import Command, Stance
from controllers.hybrid import Tick
from controllers.templates.stance import pitch_moment
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2


def eq8_vertical_push(u_r: float, r: float, theta_a: float) -> float:
    """Eq. 8: the tangential input u_theta [N] that keeps a leg's ground reaction force vertical
    for a push u_r [N] along the leg of extension r [m] at world angle theta_a [rad].

    Our reading: eq. 8 as printed, u_theta = -(u_r / r) tan theta_a, is a torque per metre; with
    u_theta the tangential force at the toe (the leg torque over r, :func:`leg_force_to_grf`)
    the GRF is vertical iff u_theta = -u_r tan theta_a (r drops out; the leg torque is r times
    it). In the behavior the allocation QP's front friction bound 0 imposes the same condition."""
    del r  # the tangential force does not depend on the extension; the torque would be r u_theta
    return -u_r * math.tan(theta_a)


def leg_force_to_grf(u_r: float, u_theta: float, theta_a: float) -> tuple[float, float]:
    """World ground reaction force (f_x, f_z) [N] on the toe of a leg at world angle theta_a
    [rad] (toe forward positive) from its inputs: u_r [N], the push along the leg, and u_theta
    [N], the tangential force the leg puts on the ground (positive toward the toe's forward swing).
    With e_r = (sin, -cos) theta_a the unit vector hip -> toe and e_t = (cos, sin) theta_a, the
    ground pushes back: GRF = -u_r e_r - u_theta e_t."""
    s, c = math.sin(theta_a), math.cos(theta_a)
    return -u_r * s - u_theta * c, u_r * c - u_theta * s


class VerticalPush:
    """The dismount's DSS: the body wrench (F_x, F_z, M) = (-m a_x, m (g + a_z), pitch P-D toward
    phi*(t)) on both pairs, the front toes' ground reaction vertical (eq. 8, realised by the
    QP's front friction bound 0; the rear toes carry the horizontal force at bound ``mu``).
    phi*(t) ramps from the pitch at mode entry at ``phi_rate_radps`` toward ``phi_max_rad``
    (never below the entry pitch). Accelerations [m/s^2], pitch gains [1/s^2, 1/s]."""

    name = "dss_vertical_push"

    def __init__(self, ax_mps2: float, az_mps2: float, phi_max_rad: float, phi_rate_radps: float,
                 kphi: float, dphi: float, mu: float) -> None:
        self.ax, self.az, self.phi_max, self.phi_rate = ax_mps2, az_mps2, phi_max_rad, phi_rate_radps
        self.kphi, self.dphi, self.mu = kphi, dphi, mu
        self.phi0 = self.t0 = 0.0

    def reset(self, k: Tick) -> None:
        self.phi0, self.t0 = k.s.phi, k.t

    def phi_target(self, k: Tick) -> float:
        """phi*(t) [rad]."""
        return min(self.phi0 + self.phi_rate * (k.t - self.t0), max(self.phi_max, self.phi0))

    def command(self, k: Tick) -> Command:
        m = pitch_moment(k.s, self.kphi, self.dphi, self.phi_target(k))
        w = (-C.MASS_KG * self.ax, C.MASS_KG * (G + self.az), m)
        return Command(stance=Stance(w, True, True, mu=(0.0, self.mu), yaw_pairs=(False, True)))


__all__ = ["VerticalPush", "eq8_vertical_push", "leg_force_to_grf"]
