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

Pieces: FT with a pitch ramp (DSG, DSS; templates.pitch_ramp), the flight legs over the edge and
recirculated (A1, TD1, A2; templates.ledge_flight), Carry (TD1), the equal-leg crouch (DSS0;
templates.ledge_crouch), StancePD and ToeDamping (LAND). Each mode, parameter and departure with its
reason and measured effect: docs/behaviors.md, "Leap"; the departures are recorded with every trial.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Sequence

import numpy as np

from controllers.behaviors import departures
from controllers.behaviors.base import DeclaredBehavior, param
from controllers.behaviors.leap_geometry import box_x_nominal, l0_m, ledge_metrics
from controllers.behaviors.randomization import least_ground_friction, least_object_friction
from controllers.behaviors.takeoff import PlacementParams, TakeoffParams, behavior_object_scene, crouch_mode
from controllers.commands import FRONT_LEGS, REAR_LEGS
from controllers.criteria import (
    Criterion, LedgeLandsUpright, LedgeStillWithin, ModeSequence, NoOverrun, OnlyToeTipsTouch, TakeoffInBasin,
    ToesOnLedgeAtEnd, TrialView, exit_guards, mode_durations, saturation_by_mode,
)
from controllers.guards import (
    All, Basin, Energy, HeldStill, Liftoff, PairsLanded, PairsTouching, PastX, StrokeEnd, Timeout, Touchdown,
)
from controllers.hybrid import Mode, Transition
from controllers.predictions import TouchdownEq17
from controllers.records import BASIN_STATE_KEYS, TransitionRecord
from controllers.templates.aim import AimToes
from controllers.templates.ledge_crouch import EqualLegCrouchParams
from controllers.templates.ledge_flight import (
    FrontOverEdgeParams, LedgeLandingPostureParams, RearRecirculateParams, SensedLedge,
)
from controllers.templates.landing import Carry, LedgeStandParams
from controllers.templates.pitch_ramp import PitchRampFT, PitchStableLeapParams
from controllers.templates.slot_hopper import RearPushParams
from controllers.templates.stance import HoldPosture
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
class LeapParams(TakeoffParams, PlacementParams, RearPushParams, FrontOverEdgeParams, RearRecirculateParams,
                 EqualLegCrouchParams, PitchStableLeapParams, LedgeLandingPostureParams, LedgeStandParams):
    """Targets, gains and settings of one leap case (SI units). The DSG fields of :class:`TakeoffParams`
    are the first leap's (``takeoff_mu``: DSG's and SSG's friction bound); each piece's parameters are
    declared with it: SSG (slot_hopper), A1, TD1, A2 (ledge_flight), DSS0 (ledge_crouch), DSS
    (pitch_ramp), LAND (landing). Why a case sets what it does: the catalog, docs/behaviors.md "Leap"."""

    standoff_m: float = param(0.60, "settings", "rear toe (at the start) to the ledge's face (paper 0.45) [m]")
    start_leg_angle_rad: float = param(0.5, "settings", "all legs toe-forward at the start (world) [rad]")
    # DSG (first leap) and its guards.
    front_stroke_m: float = param(0.27, "settings", "DSG ends when a front leg is this long [m]")
    dsg_pitch_ramp_start_s: float | None = param(None, "gains", "from this time into DSG phi* ramps (None: none) [s]")
    dsg_pitch_ramp_radps: float = param(5.0, "gains", "the ramp's rate [rad/s]")
    dsg_mu_front: float | None = param(None, "gains", "DSG's front toes' bound at most this (None: takeoff_mu's) [-]")
    energy_zdd_f_mps2: float = param(G, "targets", "eq. 15's lower bound of the front hip's vertical accel [m/s^2]")
    # TD1 and the flights' and the landing's timeouts.
    carry_share: float = param(0.5, "gains", "the first pair down carries this share of the weight")
    a1_timeout_s: float = param(0.5, "settings")
    td1_timeout_s: float = param(0.4, "settings")
    a2_timeout_s: float = param(0.8, "settings")
    a2_min_flight_s: float = param(0.06, "settings", "A2's touchdown counts after this long [s]")
    landing_timeout_s: float = param(2.5, "settings")


class Leap(DeclaredBehavior):
    """Two sequential leaps onto a fixed ledge (Fig. 5)."""

    name = "leap"

    def __init__(self, params: LeapParams, spec: Any, driver: Any = None,
                 setting_for: Callable[[Any], tuple[str, LeapParams]] | None = None) -> None:
        """``setting_for(spec)``: (its name, the parameters) a box picks (the catalog's table by the
        box's top); with it a drawn box (``--randomize objects``) picks its own setting per trial."""
        self.spec, self.setting_for = spec, setting_for
        self.ledge = SensedLedge(top_m=spec.landing_height_m)  # its edge sensed per trial (scene)
        super().__init__(params, driver)

    @property
    def length_m(self) -> float:
        return float(self.spec.p("box.length_m"))

    def object_x_nominal(self, spec: Any = None) -> float:
        """World x of the box's centre (``spec``'s, default its own) [m]: leap_geometry.box_x_nominal."""
        return box_x_nominal(self.p, self.spec if spec is None else spec)

    def friction_bounds(self) -> tuple[float, float]:
        """(ground, ledge): the QP's bound ``mu`` capped by the least friction the world may have."""
        return min(self.p.mu, least_ground_friction(self.p)), min(self.p.mu, least_object_friction(self.p, self.spec))

    def graph(self):
        p, ledge, l1 = self.p, self.ledge, self.ledge.top_m
        mu_g, mu_l = self.friction_bounds()
        on_ledge = (mu_l, mu_g)  # (front, rear): front toes on the top, rear on the floor
        mu_dsg = mu_g if p.takeoff_mu is None else min(mu_g, p.takeoff_mu)
        dsg_mu = mu_dsg if p.dsg_mu_front is None else (min(mu_dsg, p.dsg_mu_front), mu_dsg)
        dsg = PitchRampFT(p.phi_target_rad, p.xd_target_mps, p.zdd_target_mps2, p.ft_gains(), p.dsg_pitch_ramp_radps,
                          p.dsg_pitch_ramp_start_s, mu=dsg_mu, kz=p.takeoff_kz,
                          fx_cone=mu_dsg if p.takeoff_fx_cone else None)
        self.dss = p.pitch_stable_leap(p.ft_gains(), mu=on_ledge)
        self.energy = Energy(l1, l0_m(self.p, self.spec), p.ssg_ux_mps2, p.energy_zdd_f_mps2)  # guard (15)
        front, rear = p.over_the_edge(ledge, p.front_stroke_m), p.recirculate(ledge)
        rear_a2 = p.rear_tuck_until_past(ledge)
        self.regions = (front.region,)
        rear_a1 = AimToes(REAR_LEGS, rear, unless_landed=False)
        front_tuck = HoldPosture(FRONT_LEGS, p.front_tuck_r_m, p.front_tuck_angle_rad)
        ssg = [p.rear_push(mu_dsg), front_tuck] if p.ssg_push else [rear_a1, front_tuck]
        eq17 = TouchdownEq17(lambda k: p.landing_postures(), l1)
        front_a2 = HoldPosture(FRONT_LEGS, p.a2_front_r_m, p.a2_front_angle_rad)
        front_landed = HoldPosture(FRONT_LEGS, p.a2_front_r_m, p.a2_front_angle_rad, unless_landed=True)
        land = [*p.ledge_stand(l1, mu_l), front_landed, AimToes(REAR_LEGS, rear_a2)]
        modes = [
            crouch_mode(),
            Mode("DSG", "(1,1)", [dsg], description="energy injection, FT (eq. 4); guard (15) or the stroke's end"),
            Mode("SSG", "(1,0)", ssg, description="rear stance, pushing the front hip over the edge" if p.ssg_push
                 else "departure: rear stance without the push, the rear legs recirculating, until they leave"),
            Mode("A1", "(0,0)", [AimToes(FRONT_LEGS, front, on_reset=front.region.enter, unless_landed=False), rear_a1],
                 description="first flight: front toes over the edge, rear recirculated"),
            Mode("TD1", "(1,2)", [Carry(p.carry_share, on_ledge), AimToes(FRONT_LEGS, front), AimToes(REAR_LEGS, rear)],
                 description="departure (added): first pair down carries half the weight until the other lands"),
            Mode("DSS0", "(1,2)", [p.equal_leg_crouch(on_ledge)],
                 description="departure (added): 0.1 s crouch before DSS"),
            Mode("DSS", "(1,2)", [self.dss], description="pitch-stable double-stance leap, FT, phi* from onset pitch"),
            Mode("A2", "(0,0)", [front_a2, AimToes(REAR_LEGS, rear_a2, unless_landed=False)],
                 description="second flight onto the ledge"),
            Mode("LAND", "(2,2)", land, description="landing on the ledge"),
            Mode("STAND", "(2,2)", land, terminal=True, description="standing on the ledge"),
            Mode("END", "(-)", [HoldPosture((0, 1, 2, 3), 0.18, 0.0)], terminal=True,
                 description="a timeout ended the behavior (judged by the criteria)"),
        ]
        edges = [
            Transition("CROUCH", "DSG", Timeout(p.settle_s, "settled")),
            Transition("DSG", "SSG", self.energy),
            Transition("DSG", "SSG", StrokeEnd(p.front_stroke_m, FRONT_LEGS).named("front_stroke_end")),
            Transition("DSG", "A1", Liftoff(after_s=0.02, name="early_liftoff")),
            Transition("SSG", "A1", PastX(lambda k: ledge.edge_x)),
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
                                          aim_zd_mps=p.handover_aim_zd_mps).named("G_DSS_A2"), eq17),
            Transition("DSS", "A2", StrokeEnd(p.dss_stroke_m).named("dss_stroke_end"), eq17),
            Transition("DSS", "A2", Liftoff(after_s=0.02, name="dss_early_liftoff"), eq17),
            Transition("DSS", "END", Timeout(p.dss_timeout_s, "dss_timeout")),
            # The front toes leave the ledge last and may brush it again just after lift-off: a
            # touchdown counts only after a2_min_flight_s in A2 (the flight lasts ~0.25 s).
            Transition("A2", "LAND", All(Touchdown("any"), Timeout(p.a2_min_flight_s), name="touchdown")),
            Transition("A2", "END", Timeout(p.a2_timeout_s, "a2_timeout")),
            Transition("LAND", "STAND", HeldStill(0.1, 0.05, pairs=True, name="still")),
            Transition("LAND", "STAND", Timeout(p.landing_timeout_s, "landing_timeout")),
        ]
        return modes, edges, "CROUCH"

    def dss_targets(self) -> tuple[float, float, float]:
        """(phi*, xd*, zd*) of DSS [rad, m/s, m/s], phi* as it stands at the latest DSS tick (guard (5))."""
        return self.dss.phi_now, self.p.dss_xd_target_mps, self.p.dss_zd_target_mps

    def logged_transition_state(self, v: TrialView, tr: TransitionRecord) -> dict[str, float]:
        """DSS's basin centre for a logged trial: phi* from the logged pitch at DSS's onset, as the
        controller chooses it, moved at ``dss_pitch_rate_radps`` to the exit."""
        onset = v.transition(dst="DSS")
        if tr.src != "DSS" or onset is None:
            return {}
        phi = self.dss.phi_at(tr.t_s - onset.t_s, float(v.get("phi")[v.tick_of(onset.t_s)]))
        return dict(zip(BASIN_STATE_KEYS, (phi, self.p.dss_xd_target_mps, self.p.dss_zd_target_mps)))

    def criteria(self) -> Sequence[Criterion]:
        return [ToesOnLedgeAtEnd(self.ledge.top_m, self.length_m), NoOverrun(self.length_m),
                LedgeLandsUpright("DSS"), LedgeStillWithin("DSS"), ModeSequence(REQUIRED_SEQUENCE),
                TakeoffInBasin("DSS", "G_DSS_A2", self.p.basin_eps()), OnlyToeTipsTouch()]

    def observe(self, v: TrialView) -> None:
        m, l1 = v.metrics, self.ledge.top_m
        for mode, frac in saturation_by_mode(v, self.system.mode_names).items():
            m[f"saturation_frac.{mode}"] = frac
        if v.transition(dst="SSG") is not None:  # mode_durations would time a skipped SSG from the start
            mode_durations(v, ("SSG", "A1"))
        exit_guards(v, ("DSG", "SSG"))
        m["energy_required_jpkg"] = float(self.energy.required)
        record_eq17(v)
        m.update(ledge_metrics(v, self.spec.near_edge_x_m, l1))

    def respec(self, spec: Any) -> None:
        """Rebuild for box ``spec``, with the setting it picks (``setting_for``) if there is a table."""
        p = self.p if self.setting_for is None else self.setting_for(spec)[1]
        self.__init__(p, spec, self.driver if p == self.p else None, self.setting_for)  # type: ignore[misc]

    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        scene, draws, x_sensed = behavior_object_scene(self, rng, self.object_x_nominal, self.setting_for is not None,
                                                       movable=False, start_leg_angle_rad=self.p.start_leg_angle_rad)
        self.ledge.edge_x = x_sensed + self.spec.near_edge_x_m  # what the templates plan with
        return scene, draws

    def params(self) -> dict[str, Any]:
        return {**DeclaredBehavior.params(self), "object": self.spec.to_dict(),
                "L": {"L0": l0_m(self.p, self.spec), "L1": self.ledge.top_m, "L2": self.length_m},
                "object_x_nominal_m": self.object_x_nominal(), "takeoff_mode": "DSS", "basin_guard": "G_DSS_A2",
                "basin_keys": LEAP_BASIN_KEYS, "departures": departures.LEAP,
                **({} if self.setting_for is None else {"setting": self.setting_for(self.spec)[0]})}


__all__ = ["Leap", "LeapParams", "REQUIRED_SEQUENCE"]
