"""Behavior ``hop``: the pitch-decoupled double-stance leap DSG (paper section 3.2, eqs. 4-5)
from flat ground, ballistic flight A, and landing to a stand.

    CROUCH (1,1) --settled--> DSG (1,1) --G_DSG_A (5)--> A (0,0) --touchdown--> LAND --still--> STAND
                               |  stroke_end / early_liftoff -> A     no_liftoff -> LAND   landing_timeout -> STAND

DSG servos the floating torso (eq. 4): fast pitch PD, P on x_dot, constant z_ddot*, so that
t_stance ~ z_dot*/z_ddot*. Leaving on guard (5) records the reset map's predicted touchdown
(eqs. 6-7, L1 = 0 on flat ground) for the judge to compare with the physics.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import numpy as np

from controllers.anchor import LegDriver
from controllers.behaviors.base import Behavior, Judgement
from controllers.hybrid import HybridSystem, Mode, Transition
from controllers.templates.floating_torso import FTGains, basin_margin, ft_wrench
from pedictl.records import Outcome, PredictionRecord, TransitionRecord, Trajectory
from robots.backend import Observation, Scene
from robots.minitaur import constants as C
from robots.sagittal import SagittalState

G = C.GRAVITY_MPS2


@dataclasses.dataclass
class HopParams:
    """Targets and settings of one hop case (SI units)."""

    xd_target_mps: float = 0.65
    zd_target_mps: float = 1.5
    phi_target_rad: float = 0.0
    zdd_target_mps2: float = 13.0
    eps_phi_rad: float = 0.05
    eps_x_mps: float = 0.1
    eps_z_mps: float = 0.1
    mu: float = 0.5  # the QP's friction bound
    ground_friction: float = 1.0  # the world's toe-ground friction
    crouch_extension_m: float = 0.117
    settle_s: float = 0.4
    flight_extension_m: float = 0.20
    flight_angle_front_rad: float = 0.05  # world frame, toe forward positive
    flight_angle_rear_rad: float = 0.05
    stand_height_m: float = 0.18
    land_kp_x: float = 25.0  # [1/s^2] COM over the support centre after touchdown
    land_kd_x: float = 10.0  # [1/s]
    # Per-trial start perturbation half-widths (uniform draws from the trial's seed).
    perturb_x_m: float = 0.005
    perturb_pitch_rad: float = 0.01
    perturb_yaw_rad: float = 0.01
    perturb_extension_m: float = 0.003
    # Success criteria (the numbers).
    upright_pitch_rad: float = 0.5
    upright_roll_rad: float = 0.3
    still_speed_mps: float = 0.05
    still_within_s: float = 2.0


class Hop(Behavior):
    """DSG take-off to a target (phi*, x_dot*, z_dot*), flight, landing, stand."""

    name = "hop"

    def __init__(self, params: HopParams, driver: LegDriver | None = None, gains: FTGains | None = None) -> None:
        self.p = params
        self.driver = driver or LegDriver(mu=params.mu)
        self.gains = gains or FTGains()
        self.s = SagittalState()
        self.o: Observation | None = None
        self.t = 0.0
        self._lifted = False
        self._still_since: float | None = None
        self.z_crouch = 0.0
        self.system = self._build()

    # -- graph ------------------------------------------------------------------------
    def _build(self) -> HybridSystem["Hop"]:
        modes = [
            Mode("CROUCH", "(1,1)", self._crouch, description="settle on the ground, crouched"),
            Mode("DSG", "(1,1)", self._dsg, description="double-stance leap, eq. 4"),
            Mode("A", "(0,0)", self._flight, on_enter=self._enter_flight, description="ballistic flight"),
            Mode("LAND", "(1,1)", self._land, description="absorb the landing and stand"),
            Mode("STAND", "(1,1)", self._land, terminal=True, description="standing still"),
        ]
        edges = [
            Transition("CROUCH", "DSG", "settled", lambda b: b.system.time_in_mode(b) - b.p.settle_s),
            Transition("DSG", "A", "G_DSG_A", self._guard5, predict=self._predict_touchdown),
            Transition("DSG", "A", "stroke_end", lambda b: max(b.s.r) - C.R_USABLE_MAX_M),
            Transition("DSG", "A", "early_liftoff", lambda b: 1.0 if b._airborne() and b.system.time_in_mode(b) > 0.02 else -1.0),
            Transition("A", "LAND", "touchdown", lambda b: 1.0 if b._lifted and b._any_contact() else -1.0),
            Transition("A", "LAND", "no_liftoff", lambda b: 1.0 if not b._lifted and b.system.time_in_mode(b) > 0.15 else -1.0),
            Transition("LAND", "STAND", "still", self._still_margin),
            Transition("LAND", "STAND", "landing_timeout", lambda b: b.system.time_in_mode(b) - b.p.still_within_s),
        ]
        return HybridSystem(modes, edges, "CROUCH", snapshot=self._snapshot, clock=lambda b: b.t)

    def _snapshot(self, b: "Hop") -> dict[str, float]:
        s = self.s
        return {"x": s.x, "z": s.z, "phi": s.phi, "xd": s.xd, "zd": s.zd, "phid": s.phid,
                "r_f": s.r_f, "r_r": s.r_r}

    # -- episode ------------------------------------------------------------------------
    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        p = self.p
        draws = {
            "start_x_m": float(rng.uniform(-p.perturb_x_m, p.perturb_x_m)),
            "start_pitch_rad": float(rng.uniform(-p.perturb_pitch_rad, p.perturb_pitch_rad)),
            "start_yaw_rad": float(rng.uniform(-p.perturb_yaw_rad, p.perturb_yaw_rad)),
            "start_extension_m": p.crouch_extension_m + float(rng.uniform(-p.perturb_extension_m, p.perturb_extension_m)),
        }
        return Scene(ground_friction=p.ground_friction, **draws), draws

    def reset(self, obs: Observation) -> None:
        self.o = obs
        self.t = obs.t_s
        self.s.update(obs)
        self.driver.reset(obs)
        self._lifted = False
        self._landed_f = self._landed_r = False
        self._still_since = None
        self.z_crouch = obs.z
        self.system.reset()

    def control(self, obs: Observation) -> Sequence[float]:
        self.o = obs
        self.t = obs.t_s
        self.s.update(obs)
        self.system.step(self)
        return self.driver.tau

    # -- helpers --------------------------------------------------------------------------
    def _any_contact(self) -> bool:
        g = self.o.toe_ground
        return g[0] or g[1] or g[2] or g[3]

    def _airborne(self) -> bool:
        return not self._any_contact()

    def _pair_contact(self) -> tuple[bool, bool]:
        g = self.o.toe_ground
        return (g[0] or g[2]), (g[1] or g[3])

    # -- mode controllers --------------------------------------------------------------
    def _crouch(self, b: "Hop") -> None:
        s = self.s
        # Hold the crouch height with a stiff spring; level the body.
        fz = C.MASS_KG * (G + 200.0 * (self.z_crouch - s.z) - 30.0 * s.zd)
        fx = C.MASS_KG * (-20.0 * s.xd)
        m = C.PITCH_INERTIA_KGM2 * (900.0 * (0.0 - s.phi) - 60.0 * s.phid)
        # The mode's contact set, not the sensors': all four toes are in stance in (1,1).
        self.driver.stance(self.o, (fx, max(fz, 0.0), m), True, True)

    def _dsg(self, b: "Hop") -> None:
        s, p = self.s, self.p
        w = ft_wrench(s.phi, s.phid, s.xd, p.phi_target_rad, p.xd_target_mps, p.zdd_target_mps2, self.gains)
        self.driver.stance(self.o, w, True, True)

    def _guard5(self, b: "Hop") -> float:
        s, p = self.s, self.p
        return basin_margin(s.phi, s.xd, s.zd, p.phi_target_rad, p.xd_target_mps, p.zd_target_mps,
                            p.eps_phi_rad, p.eps_x_mps, p.eps_z_mps)

    def _enter_flight(self, b: "Hop") -> None:
        self._lifted = False
        self._landed_f = self._landed_r = False

    def _flight(self, b: "Hop") -> None:
        p = self.p
        if self._airborne():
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
        cf, cr = self._landed_f, self._landed_r
        swing = (p.flight_extension_m, p.flight_angle_front_rad)
        self.driver.stance(self.o, (fx, max(fz, 0.0), m), cf, cr,
                           swing_front=swing, swing_rear=(p.flight_extension_m, p.flight_angle_rear_rad))

    def _still_margin(self, b: "Hop") -> float:
        o = self.o
        speed = math.sqrt(o.xd * o.xd + o.yd * o.yd + o.zd * o.zd)
        if speed < self.p.still_speed_mps and self._pair_contact() == (True, True):
            if self._still_since is None:
                self._still_since = self.t
            return (self.t - self._still_since) - 0.1
        self._still_since = None
        return -1.0

    # -- reset map R_DSG,DSS (eqs. 6-7) ---------------------------------------------------
    def _predict_touchdown(self, b: "Hop") -> list[PredictionRecord]:
        s, p = self.s, self.p
        xr0, zr0 = s.hip(False)
        xf0, zf0 = s.hip(True)
        t_r, t_f = touchdown_times(s.zd, zr0, zf0, p.flight_extension_m, p.flight_angle_rear_rad,
                                   p.flight_extension_m, p.flight_angle_front_rad, 0.0)
        return [
            PredictionRecord("R_DSG_DSS", self.t, "touchdown_x_rear_hip", "m", xr0 + s.xd * t_r, None),
            PredictionRecord("R_DSG_DSS", self.t, "touchdown_x_front_hip", "m", xf0 + s.xd * t_f, None),
            PredictionRecord("R_DSG_DSS", self.t, "touchdown_t", "s", self.t + min(t_r, t_f), None),
        ]

    # -- judge ----------------------------------------------------------------------------
    def judge(self, traj: Trajectory, transitions: Sequence[TransitionRecord],
              predictions: Sequence[PredictionRecord], truncated: bool) -> Judgement:
        return judge_leap_and_land(self.p, traj, transitions, predictions, truncated)

    def params(self) -> dict[str, Any]:
        return {"behavior": self.name, **dataclasses.asdict(self.p),
                "ft_gains": dataclasses.asdict(self.gains)}


def touchdown_times(zd0: float, zr0: float, zf0: float, r_r: float, th_ar: float, r_f: float,
                    th_af: float, l1: float) -> tuple[float, float]:
    """Eq. 7: flight times [s] until the rear toe reaches the ground and the front toe
    reaches height L1 [m], legs held at (r, world angle), pitch constant."""
    def t(z0: float, r: float, th: float, h: float) -> float:
        disc = zd0 * zd0 + 2.0 * G * (z0 - r * math.cos(th) - h)
        return (zd0 + math.sqrt(max(disc, 0.0))) / G
    return t(zr0, r_r, th_ar, 0.0), t(zf0, r_f, th_af, l1)


def _first(mask: np.ndarray, start: int = 0) -> int | None:
    idx = np.flatnonzero(mask[start:])
    return int(idx[0]) + start if idx.size else None


def judge_leap_and_land(p: HopParams, traj: Trajectory, transitions: Sequence[TransitionRecord],
                        predictions: Sequence[PredictionRecord], truncated: bool) -> Judgement:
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
    x = traj.get("x")
    reasons: list[str] = []
    metrics: dict[str, float] = {}

    g5 = next((tr for tr in transitions if tr.guard == "G_DSG_A"), None)
    dsg_exit = next((tr for tr in transitions if tr.src == "DSG"), None)
    dsg_entry = next((tr for tr in transitions if tr.dst == "DSG"), None)
    i_dsg = int(np.searchsorted(t, dsg_entry.t_s - 1e-9)) if dsg_entry else None
    i_lift = _first(~any_ground, i_dsg) if i_dsg is not None else None
    if dsg_exit is not None:
        i_g = min(int(np.searchsorted(t, dsg_exit.t_s - 1e-9)), n - 1)
        e_phi = p.phi_target_rad - phi[i_g]
        e_x = p.xd_target_mps - xd[i_g]
        e_z = p.zd_target_mps - zd[i_g]
        metrics.update(takeoff_err_phi_rad=float(e_phi), takeoff_err_xd_mps=float(e_x),
                       takeoff_err_zd_mps=float(e_z))
        if i_dsg is not None:
            metrics["stance_s"] = float(t[i_g] - t[i_dsg])
    if g5 is None:
        why = f"DSG ended on {dsg_exit.guard}" if dsg_exit else "DSG never ended"
        reasons.append(f"guard (5) not reached before lift-off ({why})")
    else:
        i_g = min(int(np.searchsorted(t, g5.t_s - 1e-9)), n - 1)
        inside = (abs(p.phi_target_rad - phi[i_g]) < p.eps_phi_rad and abs(p.xd_target_mps - xd[i_g]) < p.eps_x_mps
                  and abs(p.zd_target_mps - zd[i_g]) < p.eps_z_mps)
        if not inside:
            reasons.append("guard (5) fired but the true state at that tick was outside the basin")
        if not any_ground[i_g] or (i_lift is not None and i_lift < i_g):
            reasons.append("lift-off happened before guard (5)")
    if i_lift is None:
        reasons.append("the robot never left the ground")
        i_td = None
    else:
        metrics["liftoff_t_s"] = float(t[i_lift])
        metrics["zd_at_liftoff_mps"] = float(zd[i_lift])
        i_td = _first(any_ground, i_lift)
    if i_lift is not None and i_td is None:
        reasons.append("no touchdown before the trial ended")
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
        metrics["landing_x_m"] = float(x[-1])
        # Reset-map predictions vs the physics (hip x at the first touchdown of each pair).
        hip_d = C.HIP_X_M
        i_rear = _first(ground[1] | ground[3], i_lift)
        i_front = _first(ground[0] | ground[2], i_lift)
        for pr in predictions:
            if pr.quantity == "touchdown_x_rear_hip" and i_rear is not None:
                pr.actual = float(x[i_rear] - hip_d * math.cos(phi[i_rear]))
            elif pr.quantity == "touchdown_x_front_hip" and i_front is not None:
                pr.actual = float(x[i_front] + hip_d * math.cos(phi[i_front]))
            elif pr.quantity == "touchdown_t":
                pr.actual = float(t[i_td])
        first_is_rear = i_rear is not None and (i_front is None or i_rear <= i_front)
        key = "touchdown_x_rear_hip" if first_is_rear else "touchdown_x_front_hip"
        for pr in predictions:
            if pr.quantity == key and pr.actual is not None:
                metrics["touchdown_pred_err_m"] = float(pr.actual - pr.predicted)
            if pr.quantity == "touchdown_t" and pr.actual is not None:
                metrics["touchdown_t_pred_err_s"] = float(pr.actual - pr.predicted)
    if np.any(traj.get("other_ground_contact") > 0):
        i_bad = int(np.flatnonzero(traj.get("other_ground_contact") > 0)[0])
        reasons.append(f"a robot link other than a toe touched the ground at t = {t[i_bad]:.3f} s")
    if truncated:
        outcome = Outcome.TRUNCATED
        reasons.insert(0, "time limit reached before the behavior ended")
    else:
        outcome = Outcome.SUCCESS if not reasons else Outcome.FAILURE
    return Judgement(outcome, reasons, metrics)
