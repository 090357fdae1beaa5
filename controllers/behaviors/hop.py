"""Behavior ``hop``: the DSG take-off (paper section 3.2, eqs. 4-5) from flat ground, ballistic
flight A, and landing to a stand.

    CROUCH (1,1) --settled--> DSG (1,1) --G_DSG_A (5) [R_DSG_DSS]--> A (0,0) --touchdown--> LAND (1,1) --still--> STAND
                               └ stroke_end / early_liftoff --------> A       └ no_liftoff -> LAND   └ landing_timeout -> STAND

Leaving DSG on guard (5) records the reset map's predicted touchdown (eqs. 6-7, L1 = 0 on flat
ground); the judge sets beside it what the physics did, from the guard and from lift-off.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np

from controllers.behaviors.base import DeclaredBehavior, param
from controllers.behaviors.randomization import components, draw_lab
from controllers.behaviors.takeoff import BASIN_KEYS, TakeoffParams, start_draws, takeoff_fragment
from controllers.commands import FRONT_LEGS, REAR_LEGS
from controllers.criteria import (
    Criterion, LandsUpright, OnlyToeTipsTouch, StillWithin, TakeoffInBasin, TrialView,
)
from controllers.guards import HeldStill, NeverLeft, Timeout, Touchdown
from controllers.hybrid import Mode, Transition
from controllers.predictions import TouchdownEq67
from controllers.records import Trajectory
from controllers.touchdowns import record_touchdown_predictions
from controllers.templates.stance import HoldPosture, StanceGains, StancePD
from robots.backend import Scene
from robots.minitaur import constants as C

#: Legacy parameter names that are success criteria now (``--set`` on them is refused).
CRITERION_KEYS = {"upright_pitch_rad": "lands_upright", "upright_roll_rad": "lands_upright",
                  "still_speed_mps": "still_within", "still_within_s": "still_within"}


@dataclasses.dataclass
class HopParams(TakeoffParams):
    """Targets and settings of one hop case (SI units)."""

    # The take-off's margin (docs/experiments/emulator-mismatch.md). The friction bound below the
    # least ground a trial may have (lab: 0.45): at 0.5 on ground of 0.45 the rear toes slid back
    # 6 cm and DSG ran out of stroke; at 0.4 and 0.35 1-4 of 5 still did. F_x asked within that
    # bound, so the QP does not buy forward force with extra F_z; z_ddot* closed on the vertical speed, so a
    # weaker motor draws on the margin the QP's torque cap leaves (DSG peaks at 0.88 of the cap
    # nominally) instead of running out of stroke.
    takeoff_mu: float | None = param(0.3, "gains", "DSG's friction bound (None: mu) [-]", bounds=(0.0, 3.0),
                                     lo_open=True)
    takeoff_kz: float = param(30.0, "gains", "DSG's vertical-speed feedback on eq. 4's z_ddot* [1/s] (0: none)",
                              bounds=(0.0, 200.0))
    takeoff_fx_cone: bool = param(True, "gains", "DSG asks for F_x within its friction bound times F_z")

    flight_extension_m: float = param(0.20, "settings", bounds=(C.R_MIN_M, C.R_USABLE_MAX_M))
    flight_angle_front_rad: float = param(0.05, "settings", "world frame, toe forward positive")
    flight_angle_rear_rad: float = param(0.05, "settings")
    stand_height_m: float = param(0.18, "targets", bounds=(C.R_MIN_M, C.R_USABLE_MAX_M))
    land_kp_x: float = param(25.0, "gains", "[1/s^2] COM over the support centre after touchdown")
    land_kd_x: float = param(10.0, "gains", "[1/s]")
    landing_timeout_s: float = param(2.0, "settings")


class Hop(DeclaredBehavior):
    """DSG take-off to a target (phi*, x_dot*, z_dot*), flight, landing, stand."""

    name = "hop"

    def __init__(self, params: HopParams, driver: Any = None) -> None:
        super().__init__(params, driver)

    def postures(self, k: Any = None) -> tuple[float, float, float, float]:
        """(r_f, theta_a,f, r_r, theta_a,r) held in flight [m, rad]."""
        p = self.p
        return p.flight_extension_m, p.flight_angle_front_rad, p.flight_extension_m, p.flight_angle_rear_rad

    def graph(self):
        p = self.p
        modes, edges = takeoff_fragment(p, "A", TouchdownEq67(self.postures, 0.0))
        r, thf, _, thr = self.postures()
        land_gains = StanceGains(kz=100.0, dz=16.0, kx=p.land_kp_x, dx=p.land_kd_x, kphi=400.0, dphi=40.0)
        # Brake and bring the COM back over the support: the toes stay where they landed, so a
        # body left coasting stretches the legs toward their singularity.
        land = [StancePD(land_gains, z=lambda k: p.stand_height_m, phi=lambda k: 0.0,
                         x=_mean_toe_x, pairs="landed"),
                HoldPosture(FRONT_LEGS, r, thf, unless_landed=True),
                HoldPosture(REAR_LEGS, r, thr, unless_landed=True)]
        td = Touchdown("any", name="touchdown")
        modes += [
            Mode("A", "(0,0)", [HoldPosture(FRONT_LEGS, r, thf), HoldPosture(REAR_LEGS, r, thr)],
                 description="ballistic flight, legs held"),
            Mode("LAND", "(1,1)", land, description="absorb the landing and stand (stance P-D)"),
            Mode("STAND", "(1,1)", land, terminal=True, description="standing still"),
        ]
        edges += [
            Transition("A", "LAND", td),
            Transition("A", "LAND", NeverLeft(td, 0.15)),
            Transition("LAND", "STAND", HeldStill(0.1, 0.05, pairs=True, name="still")),
            Transition("LAND", "STAND", Timeout(p.landing_timeout_s, "landing_timeout")),
        ]
        return modes, edges, "CROUCH"

    def criteria(self) -> Sequence[Criterion]:
        p = self.p
        return [TakeoffInBasin("DSG", "G_DSG_A", p.basin_eps()),
                LandsUpright(), StillWithin(), OnlyToeTipsTouch()]

    def observe(self, v: TrialView) -> None:
        record_touchdown_predictions(v, self.postures, 0.0, front_surface="ground")

    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        p = self.p
        draws = start_draws(p, rng)
        mismatch, ground_mu = p.mismatch(), p.ground_friction
        if "lab" in components(p.randomize):  # no object: the only profile of a hop
            mismatch, ground_mu, lab = draw_lab(mismatch, rng)
            scene = Scene(ground_friction=ground_mu, mismatch=mismatch, **draws)
            draws.update(lab)
            return scene, draws
        return Scene(ground_friction=ground_mu, mismatch=mismatch, **draws), draws

    def params(self) -> dict[str, Any]:
        return {**super().params(), "takeoff_mode": "DSG", "basin_guard": "G_DSG_A", "basin_keys": BASIN_KEYS}


__all__ = ["CRITERION_KEYS", "Hop", "HopParams", "Trajectory"]


def _mean_toe_x(k: Any) -> float:
    """The four toes' mean x [m] (the landing's x target), written out: a 1 kHz path."""
    tp = k.o.toe_pos
    return 0.25 * (tp[0][0] + tp[1][0] + tp[2][0] + tp[3][0])
