"""Behavior ``leap`` (paper section 3.4, Fig. 5, eqs. 15-17): onto a fixed ledge in two
sequential leaps — the front toes first, then a pitch-stable double-stance leap.

    CROUCH (1,1) --settled--> DSG (1,1) --G_energy (15)-----> SSG (1,0) --G_past_x (16)--> A1 (0,0)
                               ├ front_stroke_end -----------> SSG        ├ rear_liftoff --> A1
                               └ early_liftoff --------------> A1         └ ssg_timeout --> A1
    A1 --both_touchdown--> DSS0;  A1 --any_touchdown--> TD1 --pairs_landed--> DSS0
    DSS0 (1,2) --dss0_done--> DSS (1,2) --G_DSS_A2 (5) [R_DSS_DSL, eq. 17]--> A2 (0,0)
                                         ├ stroke_end / early_liftoff ---------> A2
    A2 --touchdown--> LAND (on the ledge) --still--> STAND
    timeouts (A1, TD1, DSS, A2) --> END (judged a failure by the criteria)

Modes: DSG injects energy with FT (eq. 4; guard (15) declared, the front stroke's end fires
first); SSG is the rear stance (RearPush, eq. 15's u_x, or none: the high box); A1 flies with
the front legs' region TUCK -> OVER -> DESCEND (continued through TD1) and the rear toes
recirculated; TD1 and DSS0 are added modes (a pair landing alone carries a share; a crouch gives
DSS its stroke); DSS is FT toward (xd*, zd*) with phi* from its onset pitch, guard (5) with eq.
17 recorded; A2 and LAND/STAND land on the top. Each mode, parameter and departure, with its
reason and measured effect: docs/behaviors.md, "Leap"; the departures are recorded with every
trial (controllers/behaviors/departures.py, shown by ``pedictl show``).

Every trial records the corner clearance (:mod:`controllers.behaviors.leap_geometry`): how far
the chassis, motors and legs pass from the box's near top edge [m].
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import numpy as np

from controllers.behaviors import departures
from controllers.behaviors.base import DeclaredBehavior, param
from controllers.behaviors.randomization import components, least_ground_friction
from controllers.behaviors.takeoff import CROUCH_GAINS, TakeoffParams, object_scene
from controllers.commands import FRONT_LEGS, REAR_LEGS, pair_mid
from controllers.criteria import (
    Criterion, LedgeLandsUpright, LedgeStillWithin, ModeSequence, NoOverrun, OnlyToeTipsTouch, TakeoffInBasin,
    ToesOnLedgeAtEnd, TrialView, ledge_touchdown_tick, saturation_by_mode,
)
from controllers.behaviors.leap_geometry import corner_clearance
from controllers.guards import (
    All, Basin, Energy, HeldStill, Liftoff, PairsLanded, PairsTouching, PastX, StrokeEnd, Timeout, ToesBeyond,
    Touchdown,
)
from controllers.hybrid import Mode, Region, Tick, Transition
from controllers.records import BASIN_STATE_KEYS, TransitionRecord
from controllers.predictions import TouchdownEq17
from controllers.templates.floating_torso import FloatingTorso
from controllers.templates.aim import AimToes, clamp, world_angle_to
from controllers.templates.landing import Carry, ToeDamping
from controllers.templates.slot_hopper import RearPush
from controllers.templates.stance import HoldPosture, StanceGains, StancePD, StanceVelPD
from controllers.touchdowns import record_eq17
from robots.backend import Scene
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2

#: The modes the paper's Fig. 5 names, in order, that a successful trial must have visited.
REQUIRED_SEQUENCE = ("DSG", "SSG", "A1", "DSS", "A2", "LAND")
#: Where plots find DSS's basin (targets and half-widths) in a trial's params.
LEAP_BASIN_KEYS = {"xd": ["targets.dss_xd_target_mps", "targets.eps_x_mps"],
                   "zd": ["targets.dss_zd_target_mps", "targets.eps_z_mps"]}


@dataclasses.dataclass
class LeapParams(TakeoffParams):
    """Targets, gains and settings of one leap case (SI units). The DSG fields of
    :class:`TakeoffParams` are the first leap's."""

    # Start: rear toe this far from the ledge's face (paper 0.45 m; see docs/behaviors.md, Leap: from 0.45 m
    # the crouched front knee, 7-12 cm ahead of the hip, strikes the face during DSG).
    standoff_m: float = param(0.60, "settings", "rear toe (at the start) to the ledge's face [m]")
    start_leg_angle_rad: float = param(0.5, "settings", "all legs toe-forward at the start (world) [rad]")
    # DSG (first leap) and its guards.
    front_stroke_m: float = param(0.27, "settings", "DSG ends when a front leg is this long [m]")
    dsg_pitch_ramp_start_s: float = param(-1.0, "gains", "from this time into DSG phi* ramps (< 0: off) [s]")
    dsg_pitch_ramp_radps: float = param(5.0, "gains", "the ramp's rate [rad/s]")
    ssg_ux_mps2: float = param(5.0, "targets", "eq. 15's u_x: SSG's horizontal acceleration [m/s^2]")
    energy_zdd_f_mps2: float = param(G, "targets", "eq. 15's lower bound of the front hip's vertical accel [m/s^2]")
    ssg_timeout_s: float = param(0.15, "settings")
    ssg_push: bool = param(True, "settings", "SSG pushes with the rear pair (eq. 15's u_x); off: the rear legs "
                           "already recirculate as in A1 and the rear toes roll off with the pitch-up")
    # A1: front toes over the edge, rear toes recirculated.
    front_tuck_r_m: float = param(0.12, "settings")
    front_tuck_angle_rad: float = param(-0.6, "settings", "world [rad]")
    front_over_m: float = param(0.04, "settings", "front toes this high above L1 crossing the edge [m]")
    front_rise_m: float = param(0.03, "settings", "tucked until the front toes are this far above L1 [m]")
    front_land_dx_m: float = param(0.18, "settings", "front toes land this far past the edge [m]")
    front_past_m: float = param(0.02, "settings", "descend once the toes are this far past the edge [m]")
    front_hover_m: float = param(-0.03, "settings", "aim this far above L1 while descending (until the rear is down if hover_until_rear) [m]")
    front_hover_until_rear: bool = param(False, "settings")
    rear_foothold_m: float = param(0.27, "settings", "rear toes aim this far behind the face [m]")
    rear_foothold_follow: float = param(0.0, "settings", "the rear foothold moves this fraction of how far the body "
                                        "is ahead of rear_foothold_body_m behind the sensed edge (0: fixed to the edge) [-]")
    rear_foothold_body_m: float = param(0.24, "settings", "the body's x behind the sensed edge at which the rear "
                                        "foothold is rear_foothold_m behind it [m]")
    rear_angle_min_rad: float = param(-0.3, "settings")
    rear_angle_max_rad: float = param(0.6, "settings")
    rear_tuck_r_m: float = param(0.12, "settings")
    rear_reach_r_m: float = param(0.22, "settings", "rear leg extension limit reaching for the foothold [m]")
    carry_share: float = param(0.5, "gains", "the first pair down carries this share of the weight")
    a1_timeout_s: float = param(0.5, "settings")
    td1_timeout_s: float = param(0.4, "settings")
    # DSS0 (departure): a short crouch before DSS.
    dss0_s: float = param(0.1, "settings")
    dss0_touch_ticks: int = param(5, "settings", "DSS0 ends once both pairs have touched this many ticks in a row")
    dss0_timeout_s: float = param(0.3, "settings")
    dss0_z_m: float = param(0.22, "settings", "body height target of the DSS0 crouch [m]")
    dss0_xd_mps: float = param(0.3, "settings")
    dss0_equal_legs: bool = param(True, "settings", "DSS0 targets the pitch at which both pairs are equally long "
                                  "and the height at which they are dss0_r_m long (else: dss0_z_m, pitch held)")
    dss0_r_m: float = param(0.13, "settings", "both pairs' extension at the end of DSS0 [m]")
    dss0_phi_max_rad: float = param(1.0, "settings", "DSS0's pitch target at most this [rad]")
    # Friction bounds per mode, below the case's QP bound where a mode's toes run at the cone (None:
    # the case's bound): with the bound 0.4, 6 of 11 randomized high-box failures had ground friction
    # 0.42-0.49 in DSS0; DSG asks for more forward force than friction allows (docs/behaviors.md, Leap).
    dss0_mu: float | None = param(None, "gains", "DSS0's friction bound at most this, both pairs (None: the case's) [-]")
    dsg_mu: float | None = param(None, "gains", "DSG's (and SSG's) friction bound at most this (None: the case's) [-]")
    dsg_mu_front: float | None = param(None, "gains", "DSG's friction bound for the front toes at most this "
                                       "(None: dsg_mu's) [-]")
    # DSS (second leap).
    dss_phi_offset_rad: float = param(-0.2, "targets", "phi* = phi at DSS onset + this (paper -0.2) [rad]")
    dss_pitch_rate_radps: float = param(0.0, "targets", "phi* moves at this rate through DSS (< 0: nose-down, "
                                        "so the body flies A2 pitching down and lands flatter) [rad/s]")
    dss_xd_target_mps: float = param(0.9, "targets")
    dss_zd_target_mps: float = param(1.8, "targets")
    dss_zdd_target_mps2: float = param(16.0, "targets")
    dss_stroke_m: float = param(0.28, "settings")
    dss_timeout_s: float = param(0.4, "settings")
    # A2 and the landing.
    a2_rear_tuck_r_m: float = param(0.10, "settings")
    a2_rear_tuck_angle_rad: float = param(0.0, "settings")
    a2_rear_past_m: float = param(0.03, "settings", "rear toes this far past the edge before reaching down [m]")
    a2_rear_land_r_m: float = param(0.20, "settings")
    a2_rear_land_angle_rad: float = param(0.1, "settings")
    a2_front_r_m: float = param(0.18, "settings")
    a2_front_angle_rad: float = param(0.0, "settings")
    a2_timeout_s: float = param(0.8, "settings")
    a2_min_flight_s: float = param(0.06, "settings", "A2's touchdown counts after this long [s]")
    land_height_m: float = param(0.18, "targets", "stand this high above the ledge's top [m]")
    land_kd_x: float = param(25.0, "gains", "[1/s]")
    land_f_min_n: float = param(2.0, "gains", "LAND: least normal force of each landed pair [N] (grip while the "
                                "pitch servo unloads a pair)")
    # Toe damping: a lightly loaded toe (the pitch servo unloads a pair) under force control slid
    # 20-30 cm along the top, off its far edge or ahead of the body (6 of 16 randomized high-box
    # failures; the low box's one). 5-40 N*s/m gave the same campaigns.
    land_toe_damping_nspm: float = param(10.0, "gains", "LAND: fore-aft damping of each landed toe's own "
                                         "velocity, added after the QP (0: off; templates.landing.ToeDamping) [N*s/m]")
    land_toe_fmax_n: float = param(20.0, "gains", "LAND: the toe damping's force at most this [N]")
    land_kphi: float = param(400.0, "gains", "LAND: pitch stiffness [N*m/rad]")
    land_dphi: float = param(40.0, "gains", "LAND: pitch damping [N*m*s/rad]")
    landing_timeout_s: float = param(2.5, "settings")
    sense_error_m: float = param(0.005, "randomization", "+- error of the sensed ledge placement", bounds=(0.0, 0.05))
    rand_object_dx_m: float = param(0.02, "randomization")
    rand_friction_lo: float = param(0.4, "randomization", bounds=(0.0, 3.0), lo_open=True)
    rand_friction_hi: float = param(0.8, "randomization", bounds=(0.0, 3.0), lo_open=True)


class _Plan:
    """What the controller plans with: the ledge's sensed face x and top, per trial; the DSG
    and DSS targets chosen on mode entry."""

    def __init__(self) -> None:
        self.edge_x = 0.0
        self.l1 = 0.0
        self.dsg_t0 = 0.0
        self.dss_phi = 0.0
        self.dss_phi_now = 0.0
        self.hold_phi = 0.0
        self.dss0_z = 0.0


class Leap(DeclaredBehavior):
    """Two sequential leaps onto a fixed ledge (Fig. 5)."""

    name = "leap"

    def __init__(self, params: LeapParams, spec: Any, driver: Any = None) -> None:
        self.spec = spec
        self.plan = _Plan()
        self.plan.l1 = spec.landing_height_m
        self._edge_sensed = 0.0
        super().__init__(params, driver)

    # -- geometry -------------------------------------------------------------------------------
    @property
    def length_m(self) -> float:
        return float(self.spec.p("box.length_m"))

    def rear_toe_start_x(self) -> float:
        """World x of the rear toes at the start (robot at x = 0) [m]."""
        p = self.p
        return -C.HIP_X_M + p.crouch_extension_m * math.sin(p.start_leg_angle_rad)

    def object_x_nominal(self) -> float:
        """World x of the box's centre: its face ``standoff_m`` ahead of the rear toes [m]."""
        return self._x_nominal_for(self.spec)

    def l0_m(self) -> float:
        """Eq. 15's L0: the distance the front hip must travel to be over the edge [m]."""
        return self.object_x_nominal() + self.spec.near_edge_x_m - C.HIP_X_M

    # -- the QP's friction bounds -------------------------------------------------------------
    def friction_bounds(self) -> tuple[float, float]:
        """(ground, ledge): the QP's friction bound for toes on the floor and on the box's top.

        ``mu`` capped by the least friction the case's world may have under its profile: with
        ``placement`` the draws' lower bound ``rand_friction_lo`` (the ledge's too, unless
        ``objects`` drew the box, whose friction the controller then knows as from a file), with
        ``lab`` its ground range's, else the nominal ``ground_friction`` and the object's
        ``surface.lateral_friction``. The controller never knows a trial's draw; a bound
        above the world's friction lets the QP ask for forces the toes cannot hold (at 0.6 on
        ground 0.42-0.51 the front toes slid back in DSG)."""
        p = self.p
        lo_ground = least_ground_friction(p)
        comps = components(p.randomize)
        lo_ledge = float(self.spec.p("surface.lateral_friction"))  # a drawn box's is known, as a file's
        if "placement" in comps and "objects" not in comps:
            lo_ledge = p.rand_friction_lo
        return min(p.mu, lo_ground), min(p.mu, lo_ledge)

    # -- targets chosen per tick ------------------------------------------------------------------
    def _dsg_targets(self, k: Tick) -> tuple[float, float, float]:
        p = self.p
        phi = p.phi_target_rad
        if p.dsg_pitch_ramp_start_s >= 0.0:
            phi += p.dsg_pitch_ramp_radps * max(0.0, k.t_mode - p.dsg_pitch_ramp_start_s)
        return phi, p.xd_target_mps, p.zdd_target_mps2

    def _front_a1(self, k: Tick):
        """The front toes in A1 and TD1 (region ``front``): tucked until above the top (TUCK),
        aimed over the edge until past it (OVER), then down onto the top (DESCEND)."""
        p, pl = self.p, self.plan
        tp = k.o.toe_pos
        phase = self.front.advance(k)
        tx = pl.edge_x + p.front_land_dx_m
        if phase == "TUCK":
            return ("posture", p.front_tuck_r_m, p.front_tuck_angle_rad)
        if phase == "OVER":
            return ("point", tx, pl.l1 + p.front_over_m, p.front_tuck_r_m, p.front_stroke_m)
        tz = pl.l1 + p.front_hover_m
        if not k.landed[1]:
            # In step with the rear toes (as high above the top as they are above the floor),
            # so both pairs land together: a pair landing alone pivots the body.
            rear_h = max(0.0, min(tp[1][2], tp[3][2]))
            tz += (0.02 - p.front_hover_m + rear_h) if p.front_hover_until_rear else rear_h
            tz = min(tz, pl.l1 + p.front_over_m)  # never above the crossing height
        return ("point", tx, tz, p.front_tuck_r_m, p.front_stroke_m)

    def _rear_a1(self, k: Tick):
        p, pl = self.p, self.plan
        hx, hz = k.s.hip(False)
        fx = pl.edge_x - p.rear_foothold_m
        if p.rear_foothold_follow != 0.0:
            fx += p.rear_foothold_follow * (k.s.x - (pl.edge_x - p.rear_foothold_body_m))
        ang = clamp(world_angle_to(hx, hz, fx, 0.0), p.rear_angle_min_rad, p.rear_angle_max_rad)
        r = p.rear_tuck_r_m
        if k.s.com_zd < 0.0:
            r = clamp(math.hypot(fx - hx, hz), p.rear_tuck_r_m, p.rear_reach_r_m)
        return ("posture", r, ang)

    def _rear_a2(self, k: Tick):
        p, pl = self.p, self.plan
        tp = k.o.toe_pos
        if min(tp[1][0], tp[3][0]) > pl.edge_x + p.a2_rear_past_m:
            return ("posture", p.a2_rear_land_r_m, p.a2_rear_land_angle_rad)
        return ("posture", p.a2_rear_tuck_r_m, p.a2_rear_tuck_angle_rad)

    def postures_a2(self, k: Tick) -> tuple[float, float, float, float]:
        """Eq. 17's leg postures in A2 (r_f, theta_af, r_r, theta_ar) [m, rad]: the rear leg at
        its landing posture (the one it meets the top with)."""
        p = self.p
        return p.a2_front_r_m, p.a2_front_angle_rad, p.a2_rear_land_r_m, p.a2_rear_land_angle_rad

    def _dss_ft_targets(self, k: Tick) -> tuple[float, float, float]:
        """DSS's FT targets this tick (phi* [rad], xd* [m/s], zdd* [m/s^2]): phi* from its onset
        value at ``dss_pitch_rate_radps``; the value is kept for guard (5) and the criteria."""
        p, pl = self.p, self.plan
        pl.dss_phi_now = pl.dss_phi + p.dss_pitch_rate_radps * k.t_mode
        return pl.dss_phi_now, p.dss_xd_target_mps, p.dss_zdd_target_mps2

    def logged_transition_state(self, v: TrialView, tr: TransitionRecord) -> dict[str, float]:
        """DSS's basin centre for a logged trial: phi* from the logged pitch at DSS's onset, as
        the controller chooses it, moved at ``dss_pitch_rate_radps`` to the exit."""
        if tr.src != "DSS":
            return {}
        onset = v.transition(dst="DSS")
        if onset is None:
            return {}
        phi0 = float(v.get("phi")[v.tick_of(onset.t_s)]) + self.p.dss_phi_offset_rad
        phi = phi0 + self.p.dss_pitch_rate_radps * (tr.t_s - onset.t_s)
        return dict(zip(BASIN_STATE_KEYS, (phi, self.p.dss_xd_target_mps, self.p.dss_zd_target_mps)))

    def dss_targets(self) -> tuple[float, float, float]:
        """(phi*, xd*, zd*) of DSS [rad, m/s, m/s]: phi* as chosen at its onset, moved at
        ``dss_pitch_rate_radps`` up to the latest DSS tick (recorded with DSS's exit by guard (5))."""
        return self.plan.dss_phi_now, self.p.dss_xd_target_mps, self.p.dss_zd_target_mps

    # -- the declaration ---------------------------------------------------------------------------
    def graph(self):
        p, pl = self.p, self.plan
        z0 = {"z": 0.0}

        def crouch_reset(k: Tick) -> None:
            z0["z"] = k.s.z

        def dsg_reset(k: Tick) -> None:
            pl.dsg_t0 = k.t

        self.front = Region("front", ("TUCK", "OVER", "DESCEND"), [
            ("TUCK", "OVER", ToesBeyond(FRONT_LEGS, 2, lambda k: pl.l1 + p.front_rise_m, name="front_toes_above_top")),
            ("OVER", "DESCEND", ToesBeyond(FRONT_LEGS, 0, lambda k: pl.edge_x + p.front_past_m,
                                           name="front_toes_past_edge"))])
        self.regions = (self.front,)
        a1_reset = self.front.enter

        def hold_reset(k: Tick) -> None:
            pl.hold_phi, pl.dss0_z = k.s.phi, p.dss0_z_m
            if p.dss0_equal_legs:
                # The crouch from which DSS has both pairs' stroke: both legs dss0_r_m long.
                tp = k.o.toe_pos
                zf, zr = pair_mid(tp, True, 2), pair_mid(tp, False, 2)
                pl.hold_phi = math.asin(clamp((zf - zr) / (2.0 * C.HIP_X_M), -0.9, 0.9))
                pl.dss0_z = 0.5 * (zf + zr) + p.dss0_r_m
            pl.hold_phi = min(pl.hold_phi, p.dss0_phi_max_rad)

        def dss_reset(k: Tick) -> None:
            pl.dss_phi = pl.dss_phi_now = k.s.phi + p.dss_phi_offset_rad

        mu_g, mu_l = self.friction_bounds()
        on_ledge = (mu_l, mu_g)  # (front, rear): front toes on the top, rear on the floor
        dss0_mu = on_ledge if p.dss0_mu is None else (min(mu_l, p.dss0_mu), min(mu_g, p.dss0_mu))
        mu_dsg = mu_g if p.dsg_mu is None else min(mu_g, p.dsg_mu)
        crouch = StancePD(CROUCH_GAINS, z=lambda k: z0["z"], phi=lambda k: 0.0, on_reset=crouch_reset)
        dsg_pair_mu = mu_dsg if p.dsg_mu_front is None else (min(mu_dsg, p.dsg_mu_front), mu_dsg)
        dsg = FloatingTorso(self._dsg_targets, p.ft_gains(), mu=dsg_pair_mu)
        ssg = RearPush(p.ssg_ux_mps2, mu_dsg)
        front_tuck = HoldPosture(FRONT_LEGS, p.front_tuck_r_m, p.front_tuck_angle_rad)
        front_a1 = AimToes(FRONT_LEGS, self._front_a1, on_reset=a1_reset, unless_landed=False)
        front_td = AimToes(FRONT_LEGS, self._front_a1)
        rear_a1 = AimToes(REAR_LEGS, self._rear_a1, unless_landed=False)
        rear_td = AimToes(REAR_LEGS, self._rear_a1)
        dss0 = StanceVelPD(z=lambda k: pl.dss0_z, xd=lambda k: p.dss0_xd_mps, phi=lambda k: pl.hold_phi,
                           mu=dss0_mu, on_reset=hold_reset)
        dss = FloatingTorso(self._dss_ft_targets, p.ft_gains(), mu=on_ledge)
        dss.reset = dss_reset  # phi* chosen at DSS onset
        front_a2 = HoldPosture(FRONT_LEGS, p.a2_front_r_m, p.a2_front_angle_rad)
        rear_a2 = AimToes(REAR_LEGS, self._rear_a2, unless_landed=False)
        land_gains = StanceGains(kz=100.0, dz=16.0, kx=0.0, dx=p.land_kd_x, kphi=p.land_kphi, dphi=p.land_dphi)
        land_pd = StancePD(land_gains, z=lambda k: pl.l1 + p.land_height_m, phi=lambda k: 0.0, pairs="landed",
                           mu=mu_l, f_min=p.land_f_min_n)
        land = [land_pd,
                HoldPosture(FRONT_LEGS, p.a2_front_r_m, p.a2_front_angle_rad, unless_landed=True),
                AimToes(REAR_LEGS, self._rear_a2)]
        if p.land_toe_damping_nspm > 0.0:
            land.append(ToeDamping(p.land_toe_damping_nspm, p.land_toe_fmax_n))
        energy = Energy(self.plan.l1, self.l0_m(), p.ssg_ux_mps2, p.energy_zdd_f_mps2)
        # The front toes leave the ledge last and may brush it again just after lift-off: a touchdown
        # counts only after a_min_flight_s in A2 (the flight lasts ~0.25 s).
        td_a2 = All(Touchdown("any"), Timeout(p.a2_min_flight_s), name="touchdown")
        modes = [
            Mode("CROUCH", "(1,1)", [crouch], description="settle on the ground, crouched"),
            Mode("DSG", "(1,1)", [dsg], description="energy injection, FT (eq. 4) on both pairs; leaves on guard (15) or, first "
                 "in practice (a departure), the front legs' stroke end"),
            Mode("SSG", "(1,0)", [ssg, front_tuck] if p.ssg_push else [AimToes(REAR_LEGS, self._rear_a1, unless_landed=False), front_tuck],
                 description="rear stance pushes the front hip over the edge" if p.ssg_push
                 else "departure: rear stance without the push, the rear legs already recirculating; "
                      "ends when the rear toes leave (guard (16) not reached)"),
            Mode("A1", "(0,0)", [front_a1, rear_a1], description="first flight: front toes over the edge, rear recirculated"),
            Mode("TD1", "(1,2)", [Carry(p.carry_share, on_ledge), front_td, rear_td],
                 description="departure (added): first pair down carries half the weight until the other lands"),
            Mode("DSS0", "(1,2)", [dss0], description="departure (added): 0.1 s crouch before DSS"),
            Mode("DSS", "(1,2)", [dss], description="pitch-stable double-stance leap, FT; phi* from the onset pitch "
                 "+ dss_phi_offset_rad, moving at dss_pitch_rate_radps (a departure where non-zero)"),
            Mode("A2", "(0,0)", [front_a2, rear_a2], description="second flight onto the ledge"),
            Mode("LAND", "(2,2)", land, description="landing on the ledge"),
            Mode("STAND", "(2,2)", land, terminal=True, description="standing on the ledge"),
            Mode("END", "(-)", [HoldPosture((0, 1, 2, 3), 0.18, 0.0)], terminal=True,
                 description="a timeout ended the behavior (judged by the criteria)"),
        ]
        edges = [
            Transition("CROUCH", "DSG", Timeout(p.settle_s, "settled")),
            Transition("DSG", "SSG", energy),
            Transition("DSG", "SSG", StrokeEnd(p.front_stroke_m, FRONT_LEGS).named("front_stroke_end")),
            Transition("DSG", "A1", Liftoff(after_s=0.02, name="early_liftoff")),
            Transition("SSG", "A1", PastX(lambda k: pl.edge_x)),
            Transition("SSG", "A1", Liftoff(name="rear_liftoff")),
            Transition("SSG", "A1", Timeout(p.ssg_timeout_s, "ssg_timeout")),
            Transition("A1", "DSS0", Touchdown("both", name="both_touchdown")),
            Transition("A1", "TD1", Touchdown("any", name="any_touchdown")),
            Transition("A1", "END", Timeout(p.a1_timeout_s, "a1_timeout")),
            Transition("TD1", "DSS0", PairsLanded()),
            Transition("TD1", "END", Timeout(p.td1_timeout_s, "td1_timeout")),
            # DSS starts after the crouch with both pairs touching (a bounced pair would be pushed
            # with as if it stood); dss0_timeout_s starts it anyway.
            Transition("DSS0", "DSS", All(Timeout(p.dss0_s), PairsTouching(debounce=p.dss0_touch_ticks, all_toes=True),
                                          name="dss0_done")),
            Transition("DSS0", "DSS", Timeout(p.dss0_timeout_s, "dss0_timeout")),
            Transition("DSS", "A2", Basin(lambda k: self.dss_targets(), *p.basin_eps(),
                                          aim_zd_mps=p.handover_aim_zd_mps).named("G_DSS_A2"),
                       TouchdownEq17(self.postures_a2, self.plan.l1)),
            Transition("DSS", "A2", StrokeEnd(p.dss_stroke_m).named("dss_stroke_end"),
                       TouchdownEq17(self.postures_a2, self.plan.l1)),
            Transition("DSS", "A2", Liftoff(after_s=0.02, name="dss_early_liftoff"),
                       TouchdownEq17(self.postures_a2, self.plan.l1)),
            Transition("DSS", "END", Timeout(p.dss_timeout_s, "dss_timeout")),
            Transition("A2", "LAND", td_a2),
            Transition("A2", "END", Timeout(p.a2_timeout_s, "a2_timeout")),
            Transition("LAND", "STAND", HeldStill(0.1, 0.05, pairs=True, name="still")),
            Transition("LAND", "STAND", Timeout(p.landing_timeout_s, "landing_timeout")),
        ]
        return modes, edges, "CROUCH"

    def criteria(self) -> Sequence[Criterion]:
        return [ToesOnLedgeAtEnd(self.plan.l1, self.length_m), NoOverrun(self.length_m),
                LedgeLandsUpright("DSS"), LedgeStillWithin("DSS"), ModeSequence(REQUIRED_SEQUENCE),
                TakeoffInBasin("DSS", "G_DSS_A2", self.p.basin_eps()), OnlyToeTipsTouch()]

    def observe(self, v: TrialView) -> None:
        m = v.metrics
        for mode, frac in saturation_by_mode(v, self.system.mode_names).items():
            m[f"saturation_frac.{mode}"] = frac
        leave_dsg = v.transition(src="DSG")
        if leave_dsg is not None:
            m["dsg_exit_energy_guard"] = float(leave_dsg.guard == "G_energy")
        ssg = [tr for tr in v.transitions if tr.src == "SSG"]
        if ssg:
            enter = v.transition(dst="SSG")
            m["ssg_s"] = float(ssg[0].t_s - enter.t_s)
            m["ssg_exit_past_x"] = float(ssg[0].guard == "G_past_x")
        m["energy_required_jpkg"] = float(Energy(self.plan.l1, self.l0_m(), self.p.ssg_ux_mps2,
                                                 self.p.energy_zdd_f_mps2).required)
        record_eq17(v)
        # Where the rear toes end, behind (< 0) or past the ledge's near edge [m].
        edge = v.get("obj_x") + self.spec.near_edge_x_m
        rear_toes = np.minimum(v.get("toe_x.RL"), v.get("toe_x.RR"))
        m["rear_toes_min_x_from_edge_end_m"] = float(rear_toes[-1] - edge[-1])
        # How far the robot passes from the box's corner (the near top edge), from DSG on; the
        # legs until the landing on the ledge (their toes then stand on the top by design).
        enter = v.transition(dst="DSG")
        if enter is not None:
            m.update(corner_clearance(v, edge, self.plan.l1, v.tick_of(enter.t_s), ledge_touchdown_tick(v, "DSS")))

    # -- episode -------------------------------------------------------------------------------
    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        scene, draws, x_sensed, spec = object_scene(self.p, self.spec, self._x_nominal_for, rng, movable=False,
                                                    start_leg_angle_rad=self.p.start_leg_angle_rad)
        if spec is not self.spec:
            self.respec(spec)
        self._edge_sensed = x_sensed + self.spec.near_edge_x_m
        return scene, draws

    def _x_nominal_for(self, spec: Any) -> float:
        """:meth:`object_x_nominal` for box ``spec`` [m]."""
        return self.rear_toe_start_x() + self.p.standoff_m - spec.near_edge_x_m

    def reset(self, obs: Any) -> None:
        self.plan.edge_x = self._edge_sensed
        DeclaredBehavior.reset(self, obs)

    def params(self) -> dict[str, Any]:
        return {**DeclaredBehavior.params(self), "object": self.spec.to_dict(),
                "L": {"L0": self.l0_m(), "L1": self.plan.l1, "L2": self.length_m},
                "object_x_nominal_m": self.object_x_nominal(), "takeoff_mode": "DSS", "basin_guard": "G_DSS_A2",
                "basin_keys": LEAP_BASIN_KEYS,
                "departures": departures.LEAP}


__all__ = ["Leap", "LeapParams", "REQUIRED_SEQUENCE"]
