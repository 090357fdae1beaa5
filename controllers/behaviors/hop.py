"""Behavior ``hop``: the DSG take-off (paper section 3.2, eqs. 4-5) from flat ground,
ballistic flight A, and landing to a stand.

    CROUCH (1,1) --settled--> DSG (1,1) --G_DSG_A (5)--> A (0,0) --touchdown--> LAND --still--> STAND
                               |  stroke_end / early_liftoff -> A     no_liftoff -> LAND   landing_timeout -> STAND

Leaving DSG on guard (5) records the reset map's predicted touchdown (eqs. 6-7, L1 = 0 on
flat ground) for the judge to compare with the physics.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from controllers.anchor import LegDriver
from controllers.behaviors.base import Judgement
from controllers.behaviors.dsg import (
    DSGBehavior, TakeoffParams, clear_of_ground_tick, fill_touchdown_predictions, first, judge_takeoff,
    link_names_in, predict_touchdown,
)
from controllers.hybrid import HybridSystem, Mode, Transition
from controllers.templates.floating_torso import FTGains
from controllers.records import Outcome, PredictionRecord, TransitionRecord, Trajectory
from robots.backend import Observation, Scene
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2


@dataclasses.dataclass
class HopParams(TakeoffParams):
    """Targets and settings of one hop case (SI units)."""

    flight_extension_m: float = 0.20
    flight_angle_front_rad: float = 0.05  # world frame, toe forward positive
    flight_angle_rear_rad: float = 0.05
    stand_height_m: float = 0.18
    land_kp_x: float = 25.0  # [1/s^2] COM over the support centre after touchdown
    land_kd_x: float = 10.0  # [1/s]
    # Success criteria (the numbers).
    upright_pitch_rad: float = 0.5
    upright_roll_rad: float = 0.3
    still_speed_mps: float = 0.05
    still_within_s: float = 2.0


class Hop(DSGBehavior):
    """DSG take-off to a target (phi*, x_dot*, z_dot*), flight, landing, stand."""

    name = "hop"

    def __init__(self, params: HopParams, driver: LegDriver | None = None, gains: FTGains | None = None) -> None:
        super().__init__(params, driver, gains)
        self._lifted = False
        self._landed_f = self._landed_r = False
        self._still_since: float | None = None
        self.system = self._build()

    def _build(self) -> HybridSystem["Hop"]:
        modes = self.takeoff_modes() + [
            Mode("A", "(0,0)", self._flight, on_enter=self._enter_flight, description="ballistic flight"),
            Mode("LAND", "(1,1)", self._land, description="absorb the landing and stand"),
            Mode("STAND", "(1,1)", self._land, terminal=True, description="standing still"),
        ]
        edges = self.takeoff_edges("A", predict=self._predict) + [
            Transition("A", "LAND", "touchdown", lambda b: 1.0 if b._lifted and b._any_contact() else -1.0),
            Transition("A", "LAND", "no_liftoff", lambda b: 1.0 if not b._lifted and b.system.time_in_mode(b) > 0.15 else -1.0),
            Transition("LAND", "STAND", "still", self._still_margin),
            Transition("LAND", "STAND", "landing_timeout", lambda b: b.system.time_in_mode(b) - b.p.still_within_s),
        ]
        return HybridSystem(modes, edges, "CROUCH", snapshot=self._snapshot, clock=lambda b: b.t)

    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        draws = self.start_draws(rng)
        return Scene(ground_friction=self.p.ground_friction, **draws), draws

    def reset(self, obs: Observation) -> None:
        super().reset(obs)
        self._lifted = False
        self._landed_f = self._landed_r = False
        self._still_since = None

    # -- mode controllers --------------------------------------------------------------
    def _enter_flight(self, b: "Hop") -> None:
        self._lifted = False
        self._landed_f = self._landed_r = False

    def _flight(self, b: "Hop") -> None:
        p = self.p
        if self._airborne() and self._clear_of_ground():
            self._lifted = True
        self.driver.hold_posture(self.o, p.flight_extension_m, p.flight_angle_front_rad,
                                 p.flight_extension_m, p.flight_angle_rear_rad)

    def _land(self, b: "Hop") -> None:
        s, p = self.s, self.p
        fz = C.MASS_KG * (G + 100.0 * (p.stand_height_m - s.z) - 16.0 * s.zd)
        # Brake and bring the COM back over the support: the toes stay where they landed,
        # so a body left coasting stretches the legs toward their singularity.
        tp = self.o.toe_pos
        x_support = 0.25 * (tp[0][0] + tp[1][0] + tp[2][0] + tp[3][0])
        fx = C.MASS_KG * (p.land_kp_x * (x_support - s.x) - p.land_kd_x * s.xd)
        m = C.PITCH_INERTIA_KGM2 * (400.0 * (0.0 - s.phi) - 40.0 * s.phid)
        # A pair that has touched down stays in stance (contacts chatter on landing).
        cf, cr = self._pair_contact()
        self._landed_f |= cf
        self._landed_r |= cr
        self.driver.stance(self.o, (fx, max(fz, 0.0), m), self._landed_f, self._landed_r,
                           swing_front=(p.flight_extension_m, p.flight_angle_front_rad),
                           swing_rear=(p.flight_extension_m, p.flight_angle_rear_rad), legs=self.s)

    def _still_margin(self, b: "Hop") -> float:
        o = self.o
        speed = math.sqrt(o.xd * o.xd + o.yd * o.yd + o.zd * o.zd)
        if speed < self.p.still_speed_mps and self._pair_contact() == (True, True):
            if self._still_since is None:
                self._still_since = self.t
            return (self.t - self._still_since) - 0.1
        self._still_since = None
        return -1.0

    def _predict(self, b: "Hop") -> list[PredictionRecord]:
        p = self.p
        return predict_touchdown(self, p.flight_extension_m, p.flight_angle_front_rad,
                                 p.flight_extension_m, p.flight_angle_rear_rad, 0.0)

    def judge(self, traj: Trajectory, transitions: Sequence[TransitionRecord],
              predictions: Sequence[PredictionRecord], truncated: bool) -> Judgement:
        return judge_leap_and_land(self.p, traj, transitions, predictions, truncated, self.engine_info)


def judge_leap_and_land(p: HopParams, traj: Trajectory, transitions: Sequence[TransitionRecord],
                        predictions: Sequence[PredictionRecord], truncated: bool,
                        engine_info: dict | None = None) -> Judgement:
    """Success criteria of the hop, from ground-truth channels:

    1. guard (5) reached before lift-off (the physics' state at the guard tick is inside the
       basin and a toe still touches the ground there);
    2. lands upright (|phi| < 0.5 rad and |roll| < 0.3 rad from touchdown to the end);
    3. stands still (speed < 0.05 m/s, staying so to the end) within 2 s of touchdown;
    4. nothing but toes touched the ground, on any tick.
    """
    t = traj.get("t")
    n = len(t)
    ground = np.stack([traj.get(f"toe_ground.{a}") for a in C.LEG_ABBREV]).astype(bool)
    any_ground = ground.any(axis=0)
    phi, roll = traj.get("phi"), traj.get("roll")
    xd, yd, zd = traj.get("xd"), traj.get("yd"), traj.get("zd")
    speed = np.sqrt(xd * xd + yd * yd + zd * zd)
    reasons: list[str] = []
    metrics: dict[str, float] = {}
    i_lift = judge_takeoff(p, traj, transitions, reasons, metrics)
    i_clear = clear_of_ground_tick(traj, i_lift)
    i_td = first(any_ground, i_clear) if i_clear is not None else None
    if i_lift is not None and i_td is None:
        reasons.append("no flight with every toe clear of the ground, or no touchdown after it")
    if i_td is not None:
        metrics["touchdown_t_s"] = float(t[i_td])
        metrics["flight_s"] = float(t[i_td] - t[i_lift])
        metrics["apex_z_m"] = float(traj.get("z")[i_lift:i_td].max()) if i_td > i_lift else float("nan")
        after = slice(i_td, n)
        if np.any(np.abs(phi[after]) >= p.upright_pitch_rad) or np.any(np.abs(roll[after]) >= p.upright_roll_rad):
            reasons.append(f"did not land upright (max |phi| {np.abs(phi[after]).max():.2f} rad, "
                           f"max |roll| {np.abs(roll[after]).max():.2f} rad)")
        moving = np.flatnonzero(speed[i_td:] >= p.still_speed_mps)
        i_still = i_td + (int(moving[-1]) + 1 if moving.size else 0)
        if i_still >= n:
            reasons.append(f"still moving at the end (speed {speed[-1]:.3f} m/s)")
        else:
            metrics["still_after_touchdown_s"] = float(t[i_still] - t[i_td])
            if t[i_still] - t[i_td] > p.still_within_s:
                reasons.append(f"not still within {p.still_within_s:g} s of touchdown "
                               f"({t[i_still] - t[i_td]:.2f} s)")
        metrics["landing_x_m"] = float(traj.get("x")[-1])
        fill_touchdown_predictions(predictions, traj, first(ground[1] | ground[3], i_clear),
                                   first(ground[0] | ground[2], i_clear), i_td, metrics)
    other = traj.get("ground_contact_links") != 0
    if np.any(other):
        i = int(np.flatnonzero(other)[0])
        links = link_names_in(int(traj.get("ground_contact_links")[i]), engine_info or {})
        reasons.append(f"{', '.join(links) or 'a robot link other than a toe'} touched the ground at t = {t[i]:.3f} s")
    if truncated:
        reasons.insert(0, "time limit reached before the behavior ended")
        return Judgement(Outcome.TRUNCATED, reasons, metrics)
    return Judgement(Outcome.SUCCESS if not reasons else Outcome.FAILURE, reasons, metrics)
