"""Behavior ``dismount`` (paper Fig. 4, eqs. 8-14): let go of a caster-wheeled object held in
the mount's pre-grasp cage and leap back to the ground behind it, the front hip never above the
object's upper shelf / seat, without dragging the object.

    PRE (1,2) --pre_done--> DSS (1,2) --G_hip_height (12) / front_stroke_end / front_liftoff / dss_timeout--> SSG (1,0)
    SSG --G_apex (13) [R_SSG_DSG, eq. 14] / G_pitch_rate [eq. 14] / rear_liftoff [eq. 14] / ssg_timeout--> A (0,0)
    A --touchdown--> LAND (1,1) --still--> STAND;   A --flight_timeout--> END;   LAND --landing_timeout--> STAND

PRE (a departure) crouches to the push's start, stepping a misplaced rear toe; DSS pushes on four
legs, the front GRF vertical (eq. 8), until guard (12); SSG pushes on the rear pair (eq. 9) while
the front toes rise over the rim/lip and fold (region ``ssg_front``); A flies, the front legs led
back behind the object's face (region ``a_front``); LAND/STAND land pair by pair. Each mode,
parameter and departure with its reason and measured effect: docs/behaviors.md, "Dismount"; the
departures are recorded with every trial (controllers/behaviors/departures.py).

The controller plans with the object's *sensed* placement handed over by the mount
(:meth:`Dismount.take_over`); nothing is teleported: a dismount runs only after a mount, in a task.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np

from controllers.behaviors import departures
from controllers.behaviors.base import DeclaredBehavior, MismatchParams, param
from controllers.commands import FRONT_LEGS, REAR_LEGS, Posture
from controllers.criteria import (
    Criterion, DismountLandsUpright, DismountStillWithin, EndsBehindObject, FrontHipUnderLimit,
    NoObjectContactAfterRelease, ObjectStillOnRelease, OnlyToeTipsTouch, TrialView, exit_guards, mode_durations,
)
from controllers.guards import Apex, HeldStill, HipHeight, Liftoff, PitchRate, StrokeEnd, Timeout, Touchdown, hip_limit
from controllers.hybrid import Mode, Transition
from controllers.predictions import RearLandingEq14
from controllers.templates.clear_object import BackBehindFace, RiseThenFold, SwingShortThenExtend
from controllers.templates.crouch import CrouchBehindToes, RampedCrouch, RearStep
from controllers.templates.landing import PairwiseLanding, ToeDamping
from controllers.templates.slot_hopper import PinnedToePush
from controllers.templates.stance import HoldPosture, StanceGains
from controllers.templates.vertical_push import VerticalPush
from controllers.touchdowns import record_eq14
from robots.backend import Scene


@dataclasses.dataclass
class DismountParams(MismatchParams):
    """Targets, gains and settings of one dismount (SI units). The mismatch block is the task's:
    the mount before it builds the world with the same values (pedictl.execution.catalog)."""

    front_hip_limit_m: float | None = param(None, "targets", "guard (12)'s limit (None: L2 - 0.10 - hip_limit_margin_m) [m]")
    hip_limit_margin_m: float = param(0.02, "targets", "margin below L2 - 0.10 when the limit is derived [m]")
    mu: float = param(0.38, "gains", "the QP's friction bound at the toes on the ground "
                      "(randomized ground friction goes down to 0.4)", bounds=(0.0, 3.0), lo_open=True)
    # PRE (departure): the crouch the push starts from.
    pre_ramp_s: float = param(0.4, "settings")
    pre_hold_s: float = param(0.2, "settings")
    pre_drop_m: float = param(0.04, "settings", "body lowered this much [m]")
    pre_hip_ahead_m: float = param(0.0, "settings", "front hip this far ahead of the front toes (< 0: behind) [m]")
    pre_rear_ahead_max_m: float = param(0.10, "settings", "rear toes at most this far ahead of the rear hip [m]")
    pre_rear_toe_ahead_m: float = param(0.078, "settings", "rear step: each rear toe placed this far ahead of the "
                                        "rear hip at the crouch [m]")
    pre_step_tol_m: float = param(0.015, "settings", "a rear toe further than this from its place steps there [m]")
    pre_step_t0_s: float = param(0.05, "settings", "the first step starts this long into PRE [s]")
    pre_step_lift_s: float = param(0.06, "settings", "a stepping toe is held up this long, then put down [s]")
    pre_step_max_s: float = param(0.16, "settings", "a step ends at touchdown after the lift, or after this [s]")
    pre_step_up_m: float = param(0.035, "settings", "the stepping leg is this much shorter while up [m]")
    pre_kx: float = param(60.0, "gains", "[1/s^2]")
    pre_dx: float = param(15.0, "gains", "[1/s]")
    # DSS: the four-leg push, front GRF vertical (eq. 8).
    dss_ax_mps2: float = param(6.0, "targets", "body acceleration backward [m/s^2]")
    dss_az_mps2: float = param(3.0, "targets", "body acceleration upward [m/s^2]")
    dss_phi_max_rad: float = param(0.35, "targets", "pitch target ramps toward this [rad]")
    dss_phi_rate_radps: float = param(2.0, "targets", "at this rate [rad/s]")
    dss_kphi: float = param(400.0, "gains", "[1/s^2]")
    dss_dphi: float = param(40.0, "gains", "[1/s]")
    front_stroke_m: float = param(0.27, "settings", "DSS ends when a front leg is this long [m]")
    dss_timeout_s: float = param(0.35, "settings")
    # SSG: eqs. 9-10.
    ssg_ux_n: float = param(34.0, "targets", "eq. 9's u_x, backward [N]")
    ssg_mu: float = param(0.40, "targets", "eq. 9's conservative friction: u_z = u_x / mu")
    ssg_pitch_rate_radps: float = param(3.0, "settings", "leave SSG when phid <= -this [rad/s] (departure)")
    ssg_timeout_s: float = param(0.15, "settings")
    # Guard (12)'s a: after the guard the front hip was measured decelerating at 9.5-9.9 m/s^2 on the
    # low cart (SSG's rear push still lifts it), not eq. 11's ~g; at 10 it rose 1-14 mm over the limit
    # from the carts' high drawn shelves and on the stool with weaker motors
    # (docs/experiments/dismount-robustness.md, "Guard (12)").
    hip_decel_mps2: float = param(8.5, "gains", "guard (12)'s deceleration a (docs/behaviors.md, eq. 11) [m/s^2]")
    front_rise_m: float = param(0.03, "settings", "front toes rise this far above the rim/lip top first [m]")
    front_fold_r_m: float = param(0.13, "settings", "then fold back at this extension [m]")
    # A: flight postures.
    front_over_back_m: float = param(0.04, "settings", "A: front toes first led back over the rim/lip top (leg "
                                     "space) to this far behind the outer face [m]")
    front_back_r_m: float = param(0.22, "settings")
    front_back_angle_rad: float = param(-1.3, "settings", "front legs behind the hips (world) [rad]")
    front_land_r_m: float = param(0.20, "settings")
    front_land_angle_rad: float = param(0.0, "settings", "world [rad]")
    front_clear_m: float = param(0.04, "settings", "front leg reach kept this far behind the outer face [m]")
    front_lookahead_s: float = param(0.03, "settings")
    rear_land_r_m: float = param(0.20, "settings")
    rear_land_angle_rad: float = param(-0.30, "settings", "world [rad]")
    rear_swing_r_m: float = param(0.14, "settings", "rear legs this short while swinging to the landing angle [m]")
    flight_timeout_s: float = param(0.8, "settings")
    # LAND / STAND.
    land_hold_s: float = param(0.05, "settings", "an airborne leg of a landed pair holds its posture this long [s]")
    land_lost_s: float = param(0.02, "settings", "a landed pair with no toe touching this long holds its posture [s]")
    land_leg_lost_s: float = param(0.02, "settings", "a leg of a landed pair not touching this long holds its "
                                   "posture, its partner carrying the pair [s]")
    land_height_m: float = param(0.18, "targets")
    land_kz: float = param(150.0, "gains", "[1/s^2]")
    land_dz: float = param(25.0, "gains", "[1/s]")
    land_kd_x: float = param(20.0, "gains", "[1/s]")
    land_toe_damping_nspm: float = param(10.0, "gains", "each landed toe's fore-aft velocity damped after the QP "
                                         "(templates.landing.ToeDamping) [N*s/m]", bounds=(0.0, 100.0))
    still_mps: float = param(0.05, "settings")
    still_s: float = param(0.1, "settings")
    landing_timeout_s: float = param(2.5, "settings")


class Dismount(DeclaredBehavior):
    """Release a held object and leap back to the ground behind it (Fig. 4)."""

    name = "dismount"

    def __init__(self, params: DismountParams, spec: Any, driver: Any = None) -> None:
        self.spec = spec
        self.obj_x = 0.0  # the object's sensed x, handed over by the mount [m]
        super().__init__(params, driver)

    @property
    def front_hip_limit_m(self) -> float:
        """Guard (12)'s front hip limit [m] (the case's, or L2 - 0.10 - margin)."""
        p = self.p
        if p.front_hip_limit_m is not None:
            return p.front_hip_limit_m
        return hip_limit(self.spec.max_height_m, p.hip_limit_margin_m)

    def face_x(self) -> float:
        """World x of the rim/lip's near outer face, from the sensed placement [m]."""
        return self.obj_x + self.spec.near_outer_x_m

    def graph(self):
        p, top = self.p, self.spec.clear_height_m  # the rim/lip top [m]
        pre = RampedCrouch(CrouchBehindToes(p.pre_drop_m, p.pre_hip_ahead_m, p.pre_rear_ahead_max_m,
                                            p.pre_rear_toe_ahead_m), p.pre_ramp_s,
                           StanceGains(kz=200.0, dz=30.0, kx=p.pre_kx, dx=p.pre_dx, kphi=400.0, dphi=40.0), p.mu,
                           RearStep(p.pre_step_tol_m, p.pre_step_t0_s, p.pre_step_lift_s, p.pre_step_max_s,
                                    p.pre_step_up_m))
        push = VerticalPush(p.dss_ax_mps2, p.dss_az_mps2, p.dss_phi_max_rad, p.dss_phi_rate_radps,
                            p.dss_kphi, p.dss_dphi, p.mu)
        front_ssg = RiseThenFold(FRONT_LEGS, top + p.front_rise_m, Posture(p.front_fold_r_m, p.front_back_angle_rad),
                                 lead=(lambda: self.face_x() - p.front_over_back_m, top + p.front_rise_m + 0.02))
        front_a = BackBehindFace(FRONT_LEGS, self.face_x, p.front_over_back_m,
                                 top + p.front_rise_m + 0.02, Posture(p.front_back_r_m, p.front_back_angle_rad),
                                 Posture(p.front_land_r_m, p.front_land_angle_rad), p.front_clear_m,
                                 p.front_lookahead_s)
        rear_land = Posture(p.rear_land_r_m, p.rear_land_angle_rad)
        rear_a = SwingShortThenExtend(REAR_LEGS, rear_land, p.rear_swing_r_m)
        self.regions = (front_ssg.region, front_a.region)

        land = PairwiseLanding(Posture(p.front_land_r_m, p.front_land_angle_rad), rear_land, p.land_height_m,
                               StanceGains(kz=p.land_kz, dz=p.land_dz, dx=p.land_kd_x, kphi=400.0, dphi=40.0),
                               p.mu, p.land_hold_s, p.land_lost_s, p.land_leg_lost_s,
                               ToeDamping(p.land_toe_damping_nspm))  # reset on each mode's entry

        modes = [
            Mode("PRE", "(1,2)", [pre], description="departure: crouch to the push's start, front GRF vertical"),
            Mode("DSS", "(1,2)", [push], description="four-leg push, front GRF vertical (eq. 8)"),
            Mode("SSG", "(1,0)", [PinnedToePush(p.ssg_ux_n, p.ssg_mu), front_ssg],
                 description="rear stance, eqs. 9-10; front toes up over the rim/lip, then folded back"),
            Mode("A", "(0,0)", [front_a, rear_a],
                 description="flight: front legs behind the hips until clear of the object"),
            Mode("LAND", "(1,1)", [land], description="DSG: land behind the object and damp"),
            Mode("STAND", "(1,1)", [land], terminal=True, description="standing behind the object"),
            Mode("END", "(-)", [HoldPosture((0, 1, 2, 3), 0.18, 0.0)], terminal=True,
                 description="a timeout ended the behavior (judged by the criteria)"),
        ]
        eq14 = RearLandingEq14(lambda k: (p.rear_land_r_m, p.rear_land_angle_rad))
        edges = [
            Transition("PRE", "DSS", Timeout(p.pre_ramp_s + p.pre_hold_s, "pre_done")),
            Transition("DSS", "SSG", HipHeight(self.front_hip_limit_m, p.hip_decel_mps2)),
            Transition("DSS", "SSG", StrokeEnd(p.front_stroke_m, FRONT_LEGS).named("front_stroke_end")),
            Transition("DSS", "SSG", Liftoff(after_s=0.02, name="front_liftoff", legs=FRONT_LEGS, debounce=3)),
            Transition("DSS", "SSG", Timeout(p.dss_timeout_s, "dss_timeout")),
            Transition("SSG", "A", Apex(), eq14),
            Transition("SSG", "A", PitchRate(p.ssg_pitch_rate_radps).named("G_pitch_rate"), eq14),
            Transition("SSG", "A", Liftoff(name="rear_liftoff"), eq14),
            Transition("SSG", "A", Timeout(p.ssg_timeout_s, "ssg_timeout"), eq14),
            Transition("A", "LAND", Touchdown("any", name="touchdown")),
            Transition("A", "END", Timeout(p.flight_timeout_s, "flight_timeout")),
            Transition("LAND", "STAND", HeldStill(p.still_s, p.still_mps, name="still")),
            Transition("LAND", "STAND", Timeout(p.landing_timeout_s, "landing_timeout")),
        ]
        return modes, edges, "PRE"

    def criteria(self) -> Sequence[Criterion]:
        return [FrontHipUnderLimit(self.front_hip_limit_m, self.spec.max_height_m), ObjectStillOnRelease(),
                NoObjectContactAfterRelease(), OnlyToeTipsTouch(surfaces=("ground",)),
                EndsBehindObject(self.spec.near_outer_x_m), DismountLandsUpright(), DismountStillWithin()]

    def observe(self, v: TrialView) -> None:
        """Eq. 14's errors (actual - predicted rear toe landing x, both forms), the durations and
        the guards DSS and SSG left on."""
        record_eq14(v)
        mode_durations(v, ("PRE", "DSS", "SSG", "A", "LAND"))
        exit_guards(v, ("DSS", "SSG"))

    def take_over(self, prev: Any) -> None:
        """Start from the behavior before (a mount): its sensed object placement."""
        self.obj_x = float(getattr(prev, "obj_x", self.obj_x))

    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        raise NotImplementedError("a dismount starts from a mount's held grasp: run it in a task (mount -> dismount)")

    def params(self) -> dict[str, Any]:
        return {**super().params(), "object": self.spec.to_dict(), "front_hip_limit_m": self.front_hip_limit_m,
                "hip_decel_mps2_used": self.p.hip_decel_mps2, "L2": self.spec.max_height_m,
                "departures": departures.DISMOUNT}


__all__ = ["Dismount", "DismountParams"]
