"""Floating torso (FT) template, paper eq. 1, as servoed in mode DSG by eq. 4.

The body's pitch is held by a fast PD; the control affordance left over drives the COM as a
point mass. The paper prints eq. 1 with -k_P(phi* - phi), which would push pitch *away* from
its target; the controller it composes (eq. 4, u_phi = k_p (phi* - phi) - k_d phi_dot) has the
stabilising sign, and that is the one implemented and tested here.
"""

from __future__ import annotations

import dataclasses

from controllers.commands import Command, Stance
from robots.minitaur.constants import GRAVITY_MPS2, MASS_KG, PITCH_INERTIA_KGM2


@dataclasses.dataclass
class FTGains:
    """Pitch PD [1/s^2, 1/s] and horizontal velocity P [1/s] (eq. 4)."""

    kp_phi: float = 4900.0
    kd_phi: float = 140.0
    kp_x: float = 60.0


def ft_pitch_dynamics(phi: float, phid: float, phi_target: float, kp: float, kd: float) -> float:
    """Closed-loop pitch acceleration [rad/s^2] of the template (eq. 1 with eq. 4's signs)."""
    return kp * (phi_target - phi) - kd * phid


def ft_wrench(
    phi: float,
    phid: float,
    xd: float,
    phi_target: float,
    xd_target: float,
    zdd_target: float,
    gains: FTGains,
    mass_kg: float = MASS_KG,
    inertia_kgm2: float = PITCH_INERTIA_KGM2,
) -> tuple[float, float, float]:
    """Body wrench (F_x [N], F_z [N], M [N*m], nose-up) that realises eq. 4.

    u_phi = kp_phi (phi* - phi) - kd_phi phi_dot   -> M = i_b u_phi
    u_x   = kp_x (xd* - xd)                        -> F_x = m u_x
    u_z   = zdd*  (constant acceleration)          -> F_z = m (g + zdd*)
    At the target (phi = phi*, phi_dot = 0, xd = xd*) only gravity and zdd* remain.
    """
    u_phi = ft_pitch_dynamics(phi, phid, phi_target, gains.kp_phi, gains.kd_phi)
    u_x = gains.kp_x * (xd_target - xd)
    return mass_kg * u_x, mass_kg * (GRAVITY_MPS2 + zdd_target), inertia_kgm2 * u_phi


class FloatingTorso:
    """The FT template as a command: eq. 4's wrench for the pairs in stance.

    ``targets(k)`` -> (phi* [rad], xd* [m/s], zdd* [m/s^2]); the velocity servoed is the COM's
    (the template's point mass is the COM; the base runs ahead of it while the legs extend).

    Optional, each off by default (eq. 4 as written, bit for bit):

    * ``kz`` [1/s]: eq. 4's constant z_ddot* closed on the vertical speed, u_z = zdd* +
      kz (zd_ref - zd) with zd_ref rising at zdd* from its value at the mode's entry: a motor
      weaker than the model's, or a heavier body, is met by asking more of the margin, not by
      running out of stroke at a lower acceleration;
    * ``fx_cone`` [-]: F_x clamped to +-fx_cone F_z, the friction cone the QP will enforce, so
      that the QP is not asked for more forward force than it may give (it would buy it with
      extra F_z, i.e. a larger z_ddot than the template's).
    """

    name = "FT"

    def __init__(self, targets, gains: FTGains, front: bool = True, rear: bool = True, mu=None,
                 f_min=None, kz: float = 0.0,
                 fx_cone: float | None = None) -> None:
        self.targets, self.gains = targets, gains
        self.front, self.rear, self.mu, self.f_min = front, rear, mu, f_min
        self.kz, self.fx_cone = kz, fx_cone
        self._t0 = self._zd0 = 0.0  # the mode's entry: time [s] and vertical speed [m/s]

    def reset(self, k) -> None:
        self._t0, self._zd0 = k.t, k.s.com_zd

    def command(self, k):

        s = k.s
        phi_t, xd_t, zdd_t = self.targets(k)
        if self.kz:
            zd_ref = self._zd0 + zdd_t * (k.t - self._t0)
            zdd_t = zdd_t + self.kz * (zd_ref - s.com_zd)
        w = ft_wrench(s.phi, s.phid, s.com_xd, phi_t, xd_t, zdd_t, self.gains)
        if self.fx_cone is not None:
            cap = self.fx_cone * w[1]
            w = (max(-cap, min(cap, w[0])), w[1], w[2])
        return Command(stance=Stance(w, self.front, self.rear, self.mu, self.f_min))
