"""Anchoring templates in Minitaur: body wrench -> toe forces (QP) -> motor torques (J^T f).

Templates return a :class:`controllers.commands.Command`; :meth:`LegDriver.execute` is the only
writer of motor torques. A command's body wrench in the sagittal plane becomes
forces at the front and rear virtual toes through the allocation QP, splits each virtual
leg's force evenly between its left and right legs, adds a small roll/yaw correction that
shifts vertical and fore-aft force between left and right (nothing in the sagittal templates
holds roll or yaw), and maps each physical leg's force to its two motor torques
(tau = -J^T f). Legs not in stance follow their leg command: a joint-space posture hold, a
leg-space P-D, an open-loop toe force, or a release.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from controllers.allocation import AllocationProblem, AllocationResult, Allocator
from controllers.commands import Command, LegPD, PGCGains, Posture, ToeForce
from robots.backend import Observation
from robots.minitaur import constants as C
from robots.minitaur import kinematics as K
from robots.minitaur import motor as M

# Allocation leg order (FL, FR, RL, RR) -> observation leg index (FL=0, RL=1, FR=2, RR=3).
_ALLOC_TO_OBS = (0, 2, 1, 3)
#: Per allocation leg k: (k, observation leg, its side, its two motors' indices).
_STANCE_LEGS = tuple((k, li, C.LEG_SIDE[li], 2 * li, 2 * li + 1) for k, li in enumerate(_ALLOC_TO_OBS))
#: Posture (r [m], world angle [rad]) of a leg lifted during stance when none is given.
DEFAULT_SWING = (0.20, 0.0)
_NO_SINGLE = (None, None)  # no pair carried by one toe (no leg lifted in stance)


@dataclasses.dataclass
class LateralGains:
    """Roll and yaw PD [N*m/rad, N*m*s/rad] of the left/right force shift."""

    kp_roll: float = 50.0
    kd_roll: float = 3.5
    kp_yaw: float = 30.0
    kd_yaw: float = 2.0


@dataclasses.dataclass
class PostureGains:
    """Joint-space PD on motor angles for legs held at a posture [N*m/rad, N*m*s/rad]."""

    kp: float = 30.0
    kd: float = 0.6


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


class LegDriver:
    """Per-tick map from template requests to the 8 motor torques (our sign convention)."""

    def __init__(
        self,
        allocator: Allocator | None = None,
        mu: float = 0.5,
        f_min_n: float = 2.0,
        lateral: LateralGains | None = None,
        posture: PostureGains | None = None,
    ) -> None:
        self.allocator = allocator or Allocator()
        self.mu = mu
        self.f_min_n = f_min_n
        self.lateral = lateral or LateralGains()
        self.posture = posture or PostureGains()
        self.tau = [0.0] * 8
        self.wrench = (0.0, 0.0, 0.0)  # last commanded body wrench (F_x, F_z, M) [N, N, N*m]
        self.f = [0.0, 0.0, 0.0, 0.0]  # last allocated (f_fx, f_fz, f_rx, f_rz) [N]
        self.last: AllocationResult | None = None
        self.contact = (False, False)  # the contact set the last QP was given (front, rear)
        self.yaw_ref = 0.0
        self._jt = [0.0] * 16  # the allocation's per-leg 2x2 torque maps, flattened
        self._lo = [0.0] * 8  # motor torque bounds [N*m], allocation order
        self._hi = [0.0] * 8
        self._tm: list[tuple[float, float, float, float]] = [(0.0, 0.0, 0.0, 0.0)] * 4  # per obs leg
        self._qm_of_r: dict[float, float] = {}  # mean motor angle [rad] of a held extension [m]

    def reset(self, obs: Observation) -> None:
        self.allocator.reset()
        self.yaw_ref = obs.yaw
        self.last = None
        self.f = [0.0, 0.0, 0.0, 0.0]

    # -- the one entry point ------------------------------------------------------------
    def execute(self, cmd: Command, o: Observation, legs: Any = None) -> list[float]:
        """Turn one tick's :class:`Command` into the 8 motor torques (``self.tau``).

        The stance wrench goes through the QP to the pairs in stance; every other leg follows
        its leg command, or holds :data:`DEFAULT_SWING` if it has none; the cage-hold style
        fore-aft forces are added at their toes last. What was asked is kept for the recorder:
        ``wrench`` (commanded), ``f`` (allocated), ``contact`` (the QP's pairs), ``last``."""
        st = cmd.stance
        if st is not None:
            self._stance(o, st.wrench, st.front, st.rear, st.mu, st.f_min, st.yaw_pairs, legs, st.lifted)
            front, rear = st.front, st.rear
        else:
            self.wrench = (0.0, 0.0, 0.0)
            self.f = [0.0, 0.0, 0.0, 0.0]
            self.last = None
            self.contact = (False, False)
            front = rear = False
        lifted = st.lifted if st is not None else ()
        phi = o.phi
        for li in range(4):
            if ((front and C.LEG_IS_FRONT[li]) or (rear and not C.LEG_IS_FRONT[li])) and li not in lifted:
                continue
            lc = cmd.legs.get(li)
            if lc is None:
                self.hold_leg(o, li, DEFAULT_SWING[0], DEFAULT_SWING[1] - phi)
            elif isinstance(lc, Posture):
                self.hold_leg(o, li, lc.r, lc.theta_a - phi)
            elif isinstance(lc, LegPD):
                k = 2 * li
                self.tau[k], self.tau[k + 1] = leg_pd_torques(
                    o.q[k], o.q[k + 1], o.qd[k], o.qd[k + 1], C.LEG_SIDE[li], lc.r, lc.theta, lc.gains, lc.rd, lc.thd)
            elif isinstance(lc, ToeForce):
                t00, t01, t10, t11 = K.torque_matrix(o.q[2 * li], o.q[2 * li + 1], C.LEG_SIDE[li], phi)
                self.tau[2 * li] = t00 * lc.fx + t01 * lc.fz
                self.tau[2 * li + 1] = t10 * lc.fx + t11 * lc.fz
            else:  # Release
                self.tau[2 * li] = self.tau[2 * li + 1] = 0.0
        for li, fx in cmd.toe_fx.items():
            t00, t01, t10, t11 = self._tm[li]
            self.tau[2 * li] += t00 * fx
            self.tau[2 * li + 1] += t10 * fx
        return self.tau

    # -- stance through the QP --------------------------------------------------------
    def _stance(
        self,
        o: Observation,
        wrench: tuple[float, float, float],
        contact_front: bool,
        contact_rear: bool,
        mu: float | tuple[float, float] | None,
        f_min: float | tuple[float, float] | None,
        yaw_pairs: tuple[bool, bool],
        legs: Any,
        lifted: tuple[int, ...] = (),
    ) -> AllocationResult:
        """Fill ``self.tau`` of the stance legs so they produce ``wrench`` (F_x, F_z, M nose-up).

        ``legs`` (a robots.sagittal.SagittalState refreshed from ``o``) lends its per-leg r,
        dr/dq and the sin and cos of theta + phi so they are not computed twice."""
        phi = o.phi
        tp = o.toe_pos
        pf = (0.5 * (tp[0][0] + tp[2][0]) - o.x, 0.5 * (tp[0][2] + tp[2][2]) - o.z)
        pr = (0.5 * (tp[1][0] + tp[3][0]) - o.x, 0.5 * (tp[1][2] + tp[3][2]) - o.z)
        # A stepping leg's pair acts at its partner's toe (one lifted leg per pair at most).
        single = _NO_SINGLE  # per pair (front, rear): the partner carrying it alone
        if lifted:
            single = [None, None]
        for li in lifted:
            pi = 0 if C.LEG_IS_FRONT[li] else 1
            partner = next(lj for lj in range(4) if lj != li and C.LEG_IS_FRONT[lj] == C.LEG_IS_FRONT[li])
            single[pi] = partner
            pp = (tp[partner][0] - o.x, tp[partner][2] - o.z)
            if pi == 0:
                pf = pp
            else:
                pr = pp
        q, qd = o.q, o.qd
        tm, jt, lo, hi = self._tm, self._jt, self._lo, self._hi
        bounds = M.torque_bounds
        w_flat, t_max = M.FLAT_TORQUE_SPEED_RADPS, M.MAX_TORQUE_NM
        for k, li, side, ka, kb in _STANCE_LEGS:
            if legs is not None:
                # kinematics.torque_matrix_polar, written out (the same arithmetic), with the sin
                # and cos of the world angle theta + phi the sagittal state already took.
                r, dr = legs.r[li], legs.dr[li]
                st, ct = legs.sin_a[li], legs.cos_a[li]
                ax, az = 0.5 * dr * st, -0.5 * dr * ct
                bx, bz = 0.5 * side * r * ct, 0.5 * side * r * st
                t = tm[li] = (-(ax + bx), -(az + bz), -(ax - bx), -(az - bz))
            else:
                t = tm[li] = K.torque_matrix(q[ka], q[kb], side, phi)
            # Flat, in the allocation's order: leg k's 2x2 row-major at 4k, bounds at 2k. Below
            # the flat-top speed the bounds are the torque cap (motor.torque_bounds' first case).
            jt[4 * k], jt[4 * k + 1], jt[4 * k + 2], jt[4 * k + 3] = t
            w = qd[ka]
            if -w_flat < w < w_flat:
                lo[2 * k], hi[2 * k] = -t_max, t_max
            else:
                lo[2 * k], hi[2 * k] = bounds(w)
            w = qd[kb]
            if -w_flat < w < w_flat:
                lo[2 * k + 1], hi[2 * k + 1] = -t_max, t_max
            else:
                lo[2 * k + 1], hi[2 * k + 1] = bounds(w)
        prob = AllocationProblem(
            wrench=wrench, p_front=pf, p_rear=pr, contact=(contact_front, contact_rear),
            jt=self._jt, tau_lo=self._lo, tau_hi=self._hi,
            mu=self.mu if mu is None else mu, f_min=self.f_min_n if f_min is None else f_min,
        )
        res = self.allocator.solve(prob)
        self.last = res
        self.wrench = wrench
        self.contact = (contact_front, contact_rear)
        f0, f1, f2, f3 = res.forces
        self.f = [f0, f1, f2, f3]
        # Lateral correction: shift force between the left and right leg of each pair.
        lat = self.lateral
        n_pairs = int(contact_front) + int(contact_rear)
        if n_pairs:
            m_roll = -lat.kp_roll * o.roll - lat.kd_roll * o.roll_rate
            yaw_err = math.remainder(o.yaw - self.yaw_ref, math.tau)
            m_yaw = -lat.kp_yaw * yaw_err - lat.kd_yaw * o.yaw_rate
            dz = m_roll / (2.0 * C.HIP_Y_M * n_pairs)
            n_yaw = int(contact_front and yaw_pairs[0]) + int(contact_rear and yaw_pairs[1])
            dx = -m_yaw / (2.0 * C.HIP_Y_M * n_yaw) if n_yaw else 0.0
        else:
            dz = dx = 0.0
        # A pair on one toe (side s, load F) rolls the body as a shift s F / 2 would; the other
        # pair shifts against it, as far as its own load allows.
        dz_pair = [dz, dz]
        for pi in (0, 1) if lifted else ():
            lj = single[pi]
            if lj is None:
                continue
            other = 1 - pi
            f_other = f1 if other == 0 else f3
            extra = -C.LEG_SIDE[lj] * 0.5 * (f1 if pi == 0 else f3)
            cap = max(0.0, 0.5 * f_other)
            dz_pair[other] = max(-cap, min(cap, dz_pair[other] + extra))
        for li in range(4):
            front = C.LEG_IS_FRONT[li]
            if (front and not contact_front) or (not front and not contact_rear) or li in lifted:
                continue
            side = C.LEG_SIDE[li]
            pi = 0 if front else 1
            if single[pi] == li:  # the partner of a stepping leg: the pair's whole force
                fx, fz = (f0, f1) if front else (f2, f3)
            else:
                fx = 0.5 * (f0 if front else f2) + (side * dx if yaw_pairs[pi] else 0.0)
                fz = 0.5 * (f1 if front else f3) + side * dz_pair[pi]
            t00, t01, t10, t11 = tm[li]  # the QP's own map: tau = T f (= -J_w^T f)
            self.tau[2 * li] = t00 * fx + t01 * fz
            self.tau[2 * li + 1] = t10 * fx + t11 * fz
        return res

    def torque_map(self, li: int) -> tuple[float, float, float, float]:
        """The last stance tick's tau = T f map of observation leg ``li`` (row-major)."""
        return self._tm[li]

    # -- joint-space posture ----------------------------------------------------------
    def hold_leg(self, o: Observation, li: int, r: float, theta: float) -> None:
        """PD the leg ``li`` to extension r [m] and body-frame angle theta [rad]."""
        # kinematics.motor_angles with its mean angle (an acos) looked up: held postures use a
        # few fixed extensions, every tick of a flight.
        qm = self._qm_of_r.get(r)
        if qm is None:
            qm = K.mean_angle(r)
            if len(self._qm_of_r) < 16:
                self._qm_of_r[r] = qm
        half = C.LEG_SIDE[li] * theta
        ql, qr = qm + half, qm - half
        g = self.posture
        k = 2 * li
        self.tau[k] = g.kp * (ql - o.q[k]) - g.kd * o.qd[k]
        self.tau[k + 1] = g.kp * (qr - o.q[k + 1]) - g.kd * o.qd[k + 1]
