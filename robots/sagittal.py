"""The extended sagittal-plane biped, the anchor of every template (paper section 2).

q = (x, z, phi, r_f, r_r, theta_f, theta_r): body COM position [m], pitch [rad, nose-up
positive], front/rear virtual-leg extensions [m] and body-frame leg angles [rad, toe forward
positive]. A virtual leg is a pair of physical legs (front pair, rear pair) commanded alike;
its extension and angle are the means of the pair's.
"""

from __future__ import annotations

import dataclasses
import math

from robots.backend import Observation
from robots.minitaur import constants as C

#: Mass of one leg's four links [kg] and where, along the leg axis, their COM sits as a
#: multiple of -l1 cos q_m (measured on minitaur.urdf: upper links 0.52 l1, lower links l1).
LEG_MASS_KG = 0.2
LEG_COM_K = 0.76

_L1 = C.UPPER_LEG_M
_L1SQ = C.UPPER_LEG_M * C.UPPER_LEG_M
_L2SQ = C.LOWER_LEG_M * C.LOWER_LEG_M
_KL = LEG_COM_K * C.UPPER_LEG_M
#: (leg, side * 0.5, left motor index, right motor index) per leg, for SagittalState.update.
_LEGS = tuple((li, C.LEG_SIDE[li] * 0.5, 2 * li, 2 * li + 1) for li in range(4))

FRONT_LEGS = (0, 2)  # FL, FR in observation leg order
REAR_LEGS = (1, 3)  # RL, RR


@dataclasses.dataclass
class SagittalState:
    """The sagittal biped's state, refreshed in place from an observation each tick."""

    x: float = 0.0
    z: float = 0.0
    phi: float = 0.0
    xd: float = 0.0
    zd: float = 0.0
    phid: float = 0.0
    r_f: float = 0.0
    r_r: float = 0.0
    theta_f: float = 0.0
    theta_r: float = 0.0
    # Per physical leg (FL, RL, FR, RR): extension [m] and body-frame angle [rad].
    r: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 4)
    theta: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 4)
    dr: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 4)  # dr/dq_mean [m/rad]
    # sin and cos of each leg's world angle theta + phi (the driver's torque maps reuse them).
    sin_a: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 4)
    cos_a: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 4)
    # The whole robot's COM and its velocity, estimated from the body state, the encoders and
    # the link masses [m, m/s] (the templates' state: the paper's x, z are the COM's).
    com_x: float = 0.0
    com_z: float = 0.0
    com_xd: float = 0.0
    com_zd: float = 0.0

    def update(self, o: Observation) -> "SagittalState":
        """Refresh from ``o``: body, per-leg polar coordinates and the whole-robot COM.

        The COM: the body-fixed links (base, chassis, motors; 5.2 kg) have theirs at the base
        origin. Each leg's four links (0.2 kg) sit, averaged over the leg's two sides, on the leg
        axis: the upper links' COMs at 0.52 l1 and the lower links' (at their knee frames) at l1
        from the hip, both at the half-opening gamma = pi - q_m from the axis, so the pair averages
        to c = -LEG_COM_K l1 cos q_m along u = (sin theta_a, -cos theta_a). The hips' offsets cancel
        over the four legs, so COM = base + (m_leg / M) sum_legs c u."""
        self.x, self.z, self.phi = o.x, o.z, o.phi
        self.xd, self.zd, self.phid = o.xd, o.zd, o.phid
        q, qd = o.q, o.qd
        phi, phid = o.phi, o.phid
        l1 = _L1
        kl = _KL
        sin, cos, sqrt = math.sin, math.cos, math.sqrt
        sx = sz = svx = svz = 0.0
        r, dr, theta, sin_a, cos_a = self.r, self.dr, self.theta, self.sin_a, self.cos_a
        # Per leg: (index, side * 0.5, its motors' indices); the arithmetic is the formulas'
        # own, in their order, with the constants and functions bound locally (1 kHz path).
        for li, hs, ka, kb in _LEGS:
            a, b = q[ka], q[kb]
            qm = 0.5 * (a + b)
            sq, cq = sin(qm), cos(qm)
            root = sqrt(_L2SQ - _L1SQ * sq * sq)
            r[li] = -l1 * cq + root  # robots.minitaur.kinematics.extension, inlined
            dr[li] = l1 * sq - _L1SQ * sq * cq / root  # .extension_rate
            th = hs * (a - b)
            theta[li] = th
            th_a = th + phi
            qda, qdb = qd[ka], qd[kb]
            th_ad = hs * (qda - qdb) + phid
            c = -kl * cq
            cd = kl * sq * 0.5 * (qda + qdb)
            st, ct = sin(th_a), cos(th_a)
            sin_a[li], cos_a[li] = st, ct
            sx += c * st
            sz -= c * ct
            svx += cd * st + c * ct * th_ad
            svz += -cd * ct + c * st * th_ad
        f = LEG_MASS_KG / C.MASS_KG
        self.com_x, self.com_z = o.x + f * sx, o.z + f * sz
        self.com_xd, self.com_zd = o.xd + f * svx, o.zd + f * svz
        self.r_f = 0.5 * (r[0] + r[2])
        self.r_r = 0.5 * (r[1] + r[3])
        self.theta_f = 0.5 * (theta[0] + theta[2])
        self.theta_r = 0.5 * (theta[1] + theta[3])
        return self

    @property
    def theta_a_f(self) -> float:
        """Front leg angle in the world frame [rad] (theta + phi)."""
        return self.theta_f + self.phi

    @property
    def theta_a_r(self) -> float:
        """Rear leg angle in the world frame [rad]."""
        return self.theta_r + self.phi

    def toe_xd(self, li: int, qd: list[float]) -> float:
        """World fore-aft velocity of leg ``li``'s toe [m/s] from the body's velocity and the
        encoders' rates ``qd`` [rad/s] (the leg's polar state refreshed by :meth:`update`): the
        hip's velocity plus r_dot sin(theta_a) + r cos(theta_a) theta_a_dot. No position is
        differenced, so noise on the position estimate does not enter it."""
        _, hs, ka, kb = _LEGS[li]
        qda, qdb = qd[ka], qd[kb]
        hip_xd = self.hip_velocity(li in FRONT_LEGS)[0]
        th_ad = hs * (qda - qdb) + self.phid
        return hip_xd + self.dr[li] * 0.5 * (qda + qdb) * self.sin_a[li] + self.r[li] * self.cos_a[li] * th_ad

    def hip(self, front: bool, d: float = C.HIP_X_M) -> tuple[float, float]:
        """World (x, z) of the front or rear hip [m]: (x, z) +- d (cos phi, sin phi)."""
        s = d if front else -d
        return self.x + s * math.cos(self.phi), self.z + s * math.sin(self.phi)

    def hip_velocity(self, front: bool, d: float = C.HIP_X_M) -> tuple[float, float]:
        """World (x_dot, z_dot) of a hip [m/s]."""
        s = d if front else -d
        return self.xd - s * math.sin(self.phi) * self.phid, self.zd + s * math.cos(self.phi) * self.phid
