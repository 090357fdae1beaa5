"""The pitch-decoupled double-stance leap DSG (paper section 3.2, eqs. 4-5), shared by every
behavior that starts with one (hop, mount): a crouched settle, the take-off servo, guard (5),
the reset map's flight times (eq. 7), and the judging of the take-off from ground truth.

    CROUCH (1,1) --settled--> DSG (1,1) --G_DSG_A (5)--> <flight mode>
                               └ stroke_end / early_liftoff --> <flight mode>
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import numpy as np

from controllers.anchor import LegDriver
from controllers.behaviors.base import Behavior
from controllers.hybrid import Mode, Transition
from controllers.templates.floating_torso import FTGains, basin_margin, ft_wrench
from controllers.records import PredictionRecord, TransitionRecord, Trajectory
from robots.backend import Observation
from robots.minitaur import constants as C
from robots.sagittal import SagittalState

G = C.GRAVITY_MPS2


@dataclasses.dataclass
class TakeoffParams:
    """Targets of the DSG take-off and the start state (SI units)."""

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
    # Per-trial start perturbation half-widths (uniform draws from the trial's seed).
    perturb_x_m: float = 0.005
    perturb_pitch_rad: float = 0.01
    perturb_yaw_rad: float = 0.01
    perturb_extension_m: float = 0.003


class DSGBehavior(Behavior):
    """Base of behaviors that begin with CROUCH -> DSG: state, take-off controllers, guards."""

    takeoff_mode = "DSG"

    def __init__(self, params: TakeoffParams, driver: LegDriver | None = None,
                 gains: FTGains | None = None) -> None:
        self.p = params
        self.driver = driver or LegDriver(mu=params.mu)
        self.gains = gains or FTGains()
        self.s = SagittalState()
        self.o: Observation | None = None
        self.t = 0.0
        self.z_crouch = 0.0

    # -- graph pieces --------------------------------------------------------------------
    def takeoff_modes(self) -> list[Mode]:
        return [
            Mode("CROUCH", "(1,1)", self._crouch, description="settle on the ground, crouched"),
            Mode("DSG", "(1,1)", self._dsg, description="double-stance leap, eq. 4"),
        ]

    def takeoff_edges(self, flight: str, predict=None) -> list[Transition]:
        return [
            Transition("CROUCH", "DSG", "settled", lambda b: b.system.time_in_mode(b) - b.p.settle_s),
            Transition("DSG", flight, "G_DSG_A", self._guard5, predict=predict),
            Transition("DSG", flight, "stroke_end", lambda b: max(b.s.r) - C.R_USABLE_MAX_M),
            Transition("DSG", flight, "early_liftoff",
                       lambda b: 1.0 if b._airborne() and b.system.time_in_mode(b) > 0.02 else -1.0),
        ]

    def _snapshot(self, b: Any) -> dict[str, float]:
        s = self.s
        return {"x": s.x, "z": s.z, "phi": s.phi, "xd": s.xd, "zd": s.zd, "phid": s.phid,
                "r_f": s.r_f, "r_r": s.r_r}

    # -- episode ------------------------------------------------------------------------
    def start_draws(self, rng: np.random.Generator) -> dict[str, float]:
        """The start perturbation of one trial (recorded with it)."""
        p = self.p
        return {
            "start_x_m": float(rng.uniform(-p.perturb_x_m, p.perturb_x_m)),
            "start_pitch_rad": float(rng.uniform(-p.perturb_pitch_rad, p.perturb_pitch_rad)),
            "start_yaw_rad": float(rng.uniform(-p.perturb_yaw_rad, p.perturb_yaw_rad)),
            "start_extension_m": p.crouch_extension_m + float(rng.uniform(-p.perturb_extension_m, p.perturb_extension_m)),
        }

    def reset(self, obs: Observation) -> None:
        self.o = obs
        self.t = obs.t_s
        self.s.update(obs)
        self.driver.reset(obs)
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
        c = self.o.toe_contact
        return c[0] or c[1] or c[2] or c[3]

    def _airborne(self) -> bool:
        return not self._any_contact()

    def _clear_of_ground(self, height_m: float = 0.02) -> bool:
        """Every toe at least ``height_m`` above the floor: a real lift-off, not the toes
        skimming the ground in the milliseconds after take-off."""
        tp = self.o.toe_pos
        return tp[0][2] > height_m and tp[1][2] > height_m and tp[2][2] > height_m and tp[3][2] > height_m

    def _pair_contact(self) -> tuple[bool, bool]:
        """(front, rear): either toe of the pair touches the ground or an object."""
        c = self.o.toe_contact
        return (c[0] or c[2]), (c[1] or c[3])

    # -- mode controllers --------------------------------------------------------------
    def _crouch(self, b: Any) -> None:
        s = self.s
        # Hold the crouch height with a stiff spring; level the body.
        fz = C.MASS_KG * (G + 200.0 * (self.z_crouch - s.z) - 30.0 * s.zd)
        fx = C.MASS_KG * (-20.0 * s.xd)
        m = C.PITCH_INERTIA_KGM2 * (900.0 * (0.0 - s.phi) - 60.0 * s.phid)
        # The mode's contact set, not the sensors': all four toes are in stance in (1,1).
        self.driver.stance(self.o, (fx, max(fz, 0.0), m), True, True, legs=self.s)

    def _dsg(self, b: Any) -> None:
        s, p = self.s, self.p
        w = ft_wrench(s.phi, s.phid, s.xd, p.phi_target_rad, p.xd_target_mps, p.zdd_target_mps2, self.gains)
        self.driver.stance(self.o, w, True, True, legs=self.s)

    def release_until_liftoff(self, max_s: float = 0.03) -> bool:
        """After the guard the toes stay on the ground for a few ms: command no torque then,
        so that moving the legs to their flight posture does not brake the body (True while
        releasing, at most ``max_s`` [s] after the guard)."""
        if self.system.time_in_mode(self) >= max_s:
            return False
        self.driver.tau[:] = [0.0] * 8
        self.driver.f = [0.0, 0.0, 0.0, 0.0]
        self.driver.last = None
        self.driver.contact = (False, False)
        return True

    def _guard5(self, b: Any) -> float:
        s, p = self.s, self.p
        return basin_margin(s.phi, s.xd, s.zd, p.phi_target_rad, p.xd_target_mps, p.zd_target_mps,
                            p.eps_phi_rad, p.eps_x_mps, p.eps_z_mps)

    def params(self) -> dict[str, Any]:
        return {"behavior": self.name, "takeoff_mode": self.takeoff_mode, **dataclasses.asdict(self.p),
                "ft_gains": dataclasses.asdict(self.gains)}


def touchdown_times(zd0: float, zr0: float, zf0: float, r_r: float, th_ar: float, r_f: float,
                    th_af: float, l1: float) -> tuple[float, float]:
    """Eq. 7: flight times [s] until the rear toe reaches the ground and the front toe
    reaches height L1 [m], legs held at (r, world angle), pitch constant."""
    def t(z0: float, r: float, th: float, h: float) -> float:
        disc = zd0 * zd0 + 2.0 * G * (z0 - r * math.cos(th) - h)
        return (zd0 + math.sqrt(max(disc, 0.0))) / G
    return t(zr0, r_r, th_ar, 0.0), t(zf0, r_f, th_af, l1)


def link_names_in(mask: int, engine_info: dict[str, Any]) -> list[str]:
    """Names of the robot links whose bits are set in a contact bitmask."""
    names = {int(k): v for k, v in engine_info.get("contact_link_bits", {}).items()}
    return [names.get(k, f"link {k}") for k in range(32) if mask >> k & 1]


def first(mask: np.ndarray, start: int = 0) -> int | None:
    """Index of the first True at or after ``start`` (None if there is none)."""
    idx = np.flatnonzero(mask[start:])
    return int(idx[0]) + start if idx.size else None


def tick_of(t: np.ndarray, t_s: float) -> int:
    """Index of the tick at time t_s [s]."""
    return min(int(np.searchsorted(t, t_s - 1e-9)), len(t) - 1)


def judge_takeoff(p: TakeoffParams, traj: Trajectory, transitions: Sequence[TransitionRecord],
                  reasons: list[str], metrics: dict[str, float]) -> int | None:
    """Criterion "guard (5) reached before lift-off", from ground truth: the physics' state at
    the guard tick is inside the basin and a toe still touches something there. Fills the
    take-off metrics and returns the lift-off tick (None if the robot never left)."""
    t = traj.get("t")
    contact = np.stack([traj.get(f"toe_ground.{a}") for a in C.LEG_ABBREV]
                       + [traj.get(f"toe_object.{a}") for a in C.LEG_ABBREV]).astype(bool).any(axis=0)
    phi, xd, zd = traj.get("phi"), traj.get("xd"), traj.get("zd")
    g5 = next((tr for tr in transitions if tr.guard == "G_DSG_A"), None)
    dsg_exit = next((tr for tr in transitions if tr.src == "DSG"), None)
    dsg_entry = next((tr for tr in transitions if tr.dst == "DSG"), None)
    i_dsg = tick_of(t, dsg_entry.t_s) if dsg_entry else None
    i_lift = first(~contact, i_dsg) if i_dsg is not None else None
    if dsg_exit is not None:
        i_g = tick_of(t, dsg_exit.t_s)
        metrics.update(takeoff_err_phi_rad=float(p.phi_target_rad - phi[i_g]),
                       takeoff_err_xd_mps=float(p.xd_target_mps - xd[i_g]),
                       takeoff_err_zd_mps=float(p.zd_target_mps - zd[i_g]))
        if i_dsg is not None:
            metrics["stance_s"] = float(t[i_g] - t[i_dsg])
    if g5 is None:
        why = f"DSG ended on {dsg_exit.guard}" if dsg_exit else "DSG never ended"
        reasons.append(f"guard (5) not reached before lift-off ({why})")
    else:
        i_g = tick_of(t, g5.t_s)
        inside = (abs(p.phi_target_rad - phi[i_g]) < p.eps_phi_rad and abs(p.xd_target_mps - xd[i_g]) < p.eps_x_mps
                  and abs(p.zd_target_mps - zd[i_g]) < p.eps_z_mps)
        if not inside:
            reasons.append("guard (5) fired but the true state at that tick was outside the basin")
        if not contact[i_g] or (i_lift is not None and i_lift < i_g):
            reasons.append("lift-off happened before guard (5)")
    if i_lift is None:
        reasons.append("the robot never left the ground")
    else:
        metrics["liftoff_t_s"] = float(t[i_lift])
        metrics["zd_at_liftoff_mps"] = float(zd[i_lift])
    return i_lift


def clear_of_ground_tick(traj: Trajectory, i_lift: int | None, height_m: float = 0.02) -> int | None:
    """First tick at or after lift-off with every toe at least ``height_m`` above the floor:
    touchdowns are looked for from there (the toes may skim the ground just after lift-off)."""
    if i_lift is None:
        return None
    z = np.stack([traj.get(f"toe_z.{a}") for a in C.LEG_ABBREV]).min(axis=0)
    return first(z > height_m, i_lift)


def fill_touchdown_predictions(predictions: Sequence[PredictionRecord], traj: Trajectory,
                               i_rear: int | None, i_front: int | None, i_td: int | None,
                               metrics: dict[str, float]) -> None:
    """Fill the reset map's predictions with what the physics did (hip x at the first
    touchdown tick of each pair, and the touchdown time) and record their errors."""
    t, x, phi = traj.get("t"), traj.get("x"), traj.get("phi")
    d = C.HIP_X_M
    for pr in predictions:
        if pr.quantity == "touchdown_x_rear_hip" and i_rear is not None:
            pr.actual = float(x[i_rear] - d * math.cos(phi[i_rear]))
        elif pr.quantity == "touchdown_x_front_hip" and i_front is not None:
            pr.actual = float(x[i_front] + d * math.cos(phi[i_front]))
        elif pr.quantity == "touchdown_t" and i_td is not None:
            pr.actual = float(t[i_td])
    first_is_rear = i_rear is not None and (i_front is None or i_rear <= i_front)
    key = "touchdown_x_rear_hip" if first_is_rear else "touchdown_x_front_hip"
    for pr in predictions:
        if pr.quantity == key and pr.actual is not None:
            metrics["touchdown_pred_err_m"] = float(pr.actual - pr.predicted)
        if pr.quantity == "touchdown_x_rear_hip" and pr.actual is not None:
            metrics["touchdown_rear_pred_err_m"] = float(pr.actual - pr.predicted)
        if pr.quantity == "touchdown_x_front_hip" and pr.actual is not None:
            metrics["touchdown_front_pred_err_m"] = float(pr.actual - pr.predicted)
        if pr.quantity == "touchdown_t" and pr.actual is not None:
            metrics["touchdown_t_pred_err_s"] = float(pr.actual - pr.predicted)


def predict_touchdown(b: DSGBehavior, r_f: float, th_af: float, r_r: float, th_ar: float,
                      l1: float) -> list[PredictionRecord]:
    """R_DSG,DSS (eqs. 6-7) at the guard crossing: hip x at touchdown of each pair, and the
    touchdown time, for legs held at (r, world angle) and a front landing surface at L1."""
    s = b.s
    xr0, zr0 = s.hip(False)
    xf0, zf0 = s.hip(True)
    t_r, t_f = touchdown_times(s.zd, zr0, zf0, r_r, th_ar, r_f, th_af, l1)
    return [
        PredictionRecord("R_DSG_DSS", b.t, "touchdown_x_rear_hip", "m", xr0 + s.xd * t_r, None),
        PredictionRecord("R_DSG_DSS", b.t, "touchdown_x_front_hip", "m", xf0 + s.xd * t_f, None),
        PredictionRecord("R_DSG_DSS", b.t, "touchdown_t", "s", b.t + min(t_r, t_f), None),
    ]
