"""The dismount's push off the object (paper section 3.3, eqs. 8 and 10): energy injected with
the front toes' ground reaction kept vertical, so the released object feels no horizontal force.

:class:`VerticalPush` is the DSS template: a body wrench on both pairs with the front pair's
friction bound 0. That bound is the QP's statement of eq. 8: as printed, u_theta,f = -(u_r,f /
r_f) tan(theta_a,f) reads as a torque per metre; with u_theta the tangential force at the toe,
the ground reaction is vertical iff u_theta = -u_r tan(theta_a) (r drops out), which is what a
front force with f_x = 0 is (tests/test_dismount_pybullet.py checks the allocated f_x).
"""

from __future__ import annotations

from controllers.commands import Command, Stance
from controllers.hybrid import Tick
from controllers.templates.stance import pitch_moment
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2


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


__all__ = ["VerticalPush"]
