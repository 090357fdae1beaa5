"""Pinned-hip (PH) template, paper section 2.3, eq. 3: the body as a pendulum about its rear hip.

The rear leg holds its extension and angle, pinning the rear hip; a force applied at the front
hip rotates the body about it. With pitch phi [rad] (nose-up positive) and half body length
d [m], eq. 3 is

    phidd = -g / (2 d) cos(phi) + u_phi                         [rad/s^2]

The coefficient g / (2 d) is that of a body whose COM is d from the pivot and whose inertia
about the pivot is 2 m d^2, i.e. kappa = i_b / (m d^2) = 1. For a real body the gravity term is
m g d cos(phi) / (i_b + m d^2) (Minitaur: ~1.23 g/(2d)); ``PinnedHipController.for_body`` uses
that one, so that its compensation cancels the real gravity torque when u_phi is realised
with the body's own inertia by ``front_hip_force``.

This module holds (a) the model, ``ph_dynamics``, and (b) ``PinnedHipController`` (a PD on phi,
or a rate servo on phi_dot for energy injection, each with gravity compensation) returning
u_phi [rad/s^2], and ``front_hip_force``, which turns u_phi into the force at the front hip.

No behavior commands PH: where the paper injects energy with it before a transition (the
dismount's push), :class:`controllers.templates.vertical_push.VerticalPush` does, on all four
legs with the front ground reaction vertical (a departure, ``DSS_four_legs``, docs/behaviors.md);
the take-offs inject energy with FT (eq. 4). The model and its controller stay as tested units
of eq. 3.
"""

from __future__ import annotations

import dataclasses
import math


from robots.minitaur.constants import GRAVITY_MPS2, HIP_X_M, MASS_KG, PITCH_INERTIA_KGM2

__all__ = [
    "ph_dynamics",
    "ph_energy",
    "inertia_about_rear_hip",
    "PinnedHipGains",
    "PinnedHipController",
    "front_hip_force",
]


# --------------------------------------------------------------------------------------------
# (a) the model


def ph_dynamics(phi: float, u_phi: float, d: float = HIP_X_M, g: float = GRAVITY_MPS2) -> float:
    """Eq. 3: pitch acceleration [rad/s^2] of the pinned-hip pendulum at pitch phi [rad] under
    the input u_phi [rad/s^2] (torque about the rear hip over the inertia about it)."""
    return -g / (2.0 * d) * math.cos(phi) + u_phi


def ph_energy(phi: float, phid: float, d: float = HIP_X_M, g: float = GRAVITY_MPS2) -> float:
    """Energy of eq. 3's pendulum per unit pivot inertia [1/s^2]: phid^2 / 2 + g/(2d) sin phi.
    Without input it is conserved; d/dt = phid * u_phi."""
    return 0.5 * phid * phid + g / (2.0 * d) * math.sin(phi)


def inertia_about_rear_hip(i_b: float = PITCH_INERTIA_KGM2, m_b: float = MASS_KG,
                           d: float = HIP_X_M) -> float:
    """Pitch inertia about the rear hip [kg m^2] (parallel axes): i_b + m_b d^2."""
    return i_b + m_b * d * d


# --------------------------------------------------------------------------------------------
# (b) the controller


@dataclasses.dataclass
class PinnedHipGains:
    """PD on phi [1/s^2, 1/s] (default critically damped at 10 rad/s) and the rate-servo gain
    on phi_dot [1/s]."""

    kp: float = 100.0
    kd: float = 20.0
    kv: float = 20.0


class PinnedHipController:
    """u_phi [rad/s^2] for eq. 3.

    ``pd``:   u_phi = kp (phi* - phi) + kd (phid* - phid) + c_g cos(phi)
    ``rate``: u_phi = kv (phid* - phid) + c_g cos(phi)    (energy injection: drive phi_dot)

    The term c_g cos(phi) is the gravity compensation: with it the closed loop of eq. 3 is
    linear, e_dd = -kp e - kd e_d, so at the target (phi = phi*, phid = phid*) the output is
    exactly the compensation c_g cos(phi*). c_g defaults to eq. 3's g / (2 d); use
    ``for_body`` for a real body's m g d / (i_b + m d^2). ``u_max`` [rad/s^2], if given,
    saturates the output symmetrically.
    """

    def __init__(self, gains: PinnedHipGains | None = None, d: float = HIP_X_M,
                 g: float = GRAVITY_MPS2, gravity_coeff: float | None = None,
                 u_max: float | None = None) -> None:
        self.gains = gains or PinnedHipGains()
        self.d = d
        self.gravity_coeff = g / (2.0 * d) if gravity_coeff is None else gravity_coeff
        self.u_max = u_max

    @classmethod
    def for_body(cls, m_b: float = MASS_KG, i_b: float = PITCH_INERTIA_KGM2,
                 d: float = HIP_X_M, g: float = GRAVITY_MPS2,
                 gains: PinnedHipGains | None = None, u_max: float | None = None,
                 ) -> "PinnedHipController":
        """Compensate the real body's gravity torque m g d cos(phi) over its inertia about the
        rear hip instead of eq. 3's kappa = 1 value."""
        c_g = m_b * g * d / inertia_about_rear_hip(i_b, m_b, d)
        return cls(gains, d=d, g=g, gravity_coeff=c_g, u_max=u_max)

    def gravity_compensation(self, phi: float) -> float:
        """c_g cos(phi) [rad/s^2]: the input that holds the pendulum still at phi."""
        return self.gravity_coeff * math.cos(phi)

    def _sat(self, u: float) -> float:
        m = self.u_max
        if m is None:
            return u
        return m if u > m else -m if u < -m else u

    def pd(self, phi: float, phid: float, phi_target: float, phid_target: float = 0.0) -> float:
        """PD to the pitch target phi* [rad] (and rate phid* [rad/s]) plus gravity term."""
        k = self.gains
        return self._sat(k.kp * (phi_target - phi) + k.kd * (phid_target - phid)
                         + self.gravity_compensation(phi))

    def rate(self, phi: float, phid: float, phid_target: float) -> float:
        """Drive phi_dot to phid* [rad/s] (energy injection) plus gravity term."""
        return self._sat(self.gains.kv * (phid_target - phid) + self.gravity_compensation(phi))


def front_hip_force(u_phi: float, phi: float, i_rear_hip: float | None = None,
                    d: float = HIP_X_M, direction: str = "normal") -> tuple[float, float]:
    """World-frame force (F_x, F_z) [N] at the front hip that realises u_phi [rad/s^2] about the
    pinned rear hip: its moment about the rear hip, 2 d (e x F) with e = (cos, sin) phi, equals
    i_rear_hip * u_phi. i_rear_hip [kg m^2] defaults to Minitaur's i_b + m d^2.

    direction "normal": F perpendicular to the body (the smallest force for the moment);
    "vertical": F_z only (a toe pushing straight down on a surface, cf. eq. 8's vertical
    GRF); its lever 2 d cos(phi) is floored at 2 d * 1e-3 to stay finite near phi = +-pi/2.
    """
    if i_rear_hip is None:
        i_rear_hip = inertia_about_rear_hip()
    tau = i_rear_hip * u_phi  # about the rear hip, nose-up [N*m]
    if direction == "normal":
        f = tau / (2.0 * d)
        return -f * math.sin(phi), f * math.cos(phi)
    if direction == "vertical":
        c = math.cos(phi)
        if abs(c) < 1e-3:
            c = math.copysign(1e-3, c)
        return 0.0, tau / (2.0 * d * c)
    raise ValueError(f"direction must be 'normal' or 'vertical', not {direction!r}")
