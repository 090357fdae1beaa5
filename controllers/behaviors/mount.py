"""Behavior ``mount`` (paper Fig. 3, eqs. 4-7): leap the front toes into a caster-wheeled
object and close a pre-grasp cage without pushing the object away.

    CROUCH --settled--> DSG --G_DSG_A (5)--> A (0,0) --rear_touchdown--> (1,0) --front_touchdown--> DSS (1,2) --grasp_held--> HELD
                                               |  --front_touchdown--> (0,2) --rear_touchdown---> DSS
                                               |  --both_touchdown---------------------------> DSS
                                               └ flight_timeout / landing_timeout --> HELD (judged a failure)

* DSG: the floating-torso take-off of eq. 4 aimed at (phi*, x_dot*, z_dot*), left on guard (5),
  where the reset map R_DSG,DSS (eqs. 6-7, L1 = the object's landing surface) predicts the
  touchdown of each pair.
* A: rear legs held at a fixed extension and world angle, leaning forward to brake on
  landing; each front toe is driven by the PGC template's leg-space P-D: held high until it
  is past the rim or lip, then down onto the cage point.
* (1,0) / (0,2) / (1,2): each pair that has touched down is in stance. Toes on the object
  push straight down (friction bound 0 in the QP, no yaw shift): casters resist nothing
  horizontally, so only the rear toes on the ground brake the body.
* DSS: the squeeze: the front pair's minimum normal force ramps up to ``squeeze_n``; the body
  holds the height and pitch it landed at; once the body has been still with both front
  toes on the object for 1 s the behavior ends in HELD (after 3 s without, it ends too).

The controller plans with the object's geometry and its *sensed* placement (the paper's
"sensed parameters {L_i}"): where the object really stands, read once before the trial with a
sensing error (uniform, +-sense_error_m). With --randomize the placement varies by +-2 cm;
the controller never knows the friction or the mass.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import numpy as np

from controllers.anchor import LegDriver
from controllers.behaviors.base import Judgement
from controllers.behaviors.dsg import (
    DSGBehavior, TakeoffParams, clear_of_ground_tick, fill_touchdown_predictions, first, judge_takeoff,
    link_names_in, predict_touchdown, tick_of,
)
from controllers.hybrid import HybridSystem, Mode, Transition
from controllers.templates.floating_torso import FTGains
from controllers.templates.pregrasp_cage import (
    PGCGains, approach_point, leg_pd_torques, leg_target_for_point, leg_target_rates, toe_in_cage,
)
from controllers.records import Outcome, PredictionRecord, TransitionRecord, Trajectory
from robots.backend import Observation, Scene, SceneObject
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2
FRONT = (0, 2)  # FL, FR in observation order
REAR = (1, 3)


@dataclasses.dataclass
class MountParams(TakeoffParams):
    """Targets and settings of one mount case (SI units)."""

    # The standoff L0 (front hip at the start to the object's centre) follows from the object:
    # its near rim/lip outer face is placed approach_gap_m ahead of the front hip, so that the
    # crouched front knees (~0.1 m ahead of the hips) clear it whatever the object's size.
    approach_gap_m: float = 0.17
    # Flight: rear posture; front toes over the rim/lip, then into the cage.
    rear_flight_extension_m: float = 0.20
    rear_flight_angle_rad: float = 0.30  # world frame, toe forward: brakes on landing
    front_tuck_extension_m: float = 0.12
    front_max_extension_m: float = 0.27
    over_clearance_m: float = 0.03  # toe height above the rim/lip top while crossing it
    over_margin_m: float = 0.015  # how far past the rim's inner face before descending
    # Cage point: this far inside the rim's inner face. The toe lands ~1.6 cm deeper than it
    # aims (measured on the stool: it is still moving forward when it meets the floor), so
    # aiming at 1.5 cm puts touchdown near the middle of a 6 cm cage.
    cage_inset_m: float = 0.015
    cage_depth_below_m: float = 0.01  # aim below the landing surface so the leg reaches it
    approach_lead_m: float = 0.05  # how far ahead of its hip the toe may be while rising
    sync_descent: float = 1.0  # 1: front toes descend in step with the rear toes; 0: at once
    pgc_rate_ff: bool = False  # track the target's rates: the toe arrives still in the world
    # The cage hold: toes on the object stick to it, so their world motion is the object's;
    # a small fore-aft P-D on it, per front toe, stops the object (0 disables it).
    hold_kp: float = 300.0  # [N/m]
    hold_kd: float = 30.0  # [N*s/m]
    hold_max_n: float = 8.0
    # Stance after touchdown.
    land_kz: float = 100.0  # [1/s^2]
    land_dz: float = 16.0  # [1/s]
    land_kd_x: float = 8.0  # [1/s] rear-only braking
    land_kp_phi: float = 400.0
    land_kd_phi: float = 40.0
    squeeze_n: float = 30.0  # front pair's share of the weight in the grasp [N]
    squeeze_min_n: float = 15.0  # front pair's minimum normal force in the grasp [N]
    squeeze_ramp_s: float = 0.1
    dss_kp_x: float = 25.0  # [1/s^2] COM to where the front pair carries squeeze_n
    dss_kd_x: float = 10.0  # [1/s]
    dss_settle_s: float = 0.3  # the COM target follows the toes this long after the grasp closes
    held_body_speed_mps: float = 0.03  # body "still" for the grasp_held guard
    grasp_timeout_s: float = 3.0  # DSS without a held grasp ends here (judged a failure)
    flight_timeout_s: float = 0.8
    landing_timeout_s: float = 1.0
    sense_error_m: float = 0.005  # +- error of the sensed object placement (drawn per trial)
    # --randomize: per-trial draws (uniform) of the world; the controller senses the
    # placement (with sense_error_m), never the friction or the mass.
    randomize: bool = False
    rand_object_dx_m: float = 0.02
    rand_friction_lo: float = 0.4
    rand_friction_hi: float = 0.8
    rand_mass_frac: float = 0.2
    # Success criteria (the numbers).
    max_object_shift_m: float = 0.03
    max_object_turn_rad: float = math.radians(5.0)
    upright_roll_rad: float = 0.3
    grasp_hold_s: float = 1.0
    still_object_speed_mps: float = 0.02
    grasp_contact_frac: float = 0.9


class Mount(DSGBehavior):
    """DSG take-off into a pre-grasp cage of a pedipulable object."""

    name = "mount"

    def __init__(self, params: MountParams, spec: Any, driver: LegDriver | None = None,
                 gains: FTGains | None = None, pgc: PGCGains | None = None) -> None:
        super().__init__(params, driver, gains)
        self.spec = spec
        self.pgc = pgc or PGCGains()
        self.cage = spec.cage_region()
        self._lifted = False
        self._landed_f = self._landed_r = False
        self._obj_x = 0.0  # the object's sensed position, which the controller plans with [m]
        self._obj_x_sensed = 0.0
        self._z_hold = self._phi_hold = 0.0
        self._t_dss = 0.0
        self._cage_flags = [0.0, 0.0]
        self.system = self._build()

    # -- graph ----------------------------------------------------------------------------
    def _build(self) -> HybridSystem["Mount"]:
        modes = self.takeoff_modes() + [
            Mode("A", "(0,0)", self._flight, on_enter=self._enter_flight, description="ballistic flight"),
            Mode("TD_REAR", "(1,0)", self._landing, description="rear toes down first"),
            Mode("TD_FRONT", "(0,2)", self._landing, description="front toes on the object first"),
            Mode("DSS", "(1,2)", self._dss, on_enter=self._enter_dss, description="squeeze the pre-grasp cage"),
            Mode("HELD", "(1,2)", self._dss, terminal=True, description="grasp held"),
        ]
        lifted = lambda b: b._lifted  # noqa: E731
        edges = self.takeoff_edges("A", predict=self._predict) + [
            Transition("A", "DSS", "both_touchdown", lambda b: 1.0 if lifted(b) and b._pair_contact() == (True, True) else -1.0),
            Transition("A", "TD_REAR", "rear_touchdown", lambda b: 1.0 if lifted(b) and b._pair_contact()[1] else -1.0),
            Transition("A", "TD_FRONT", "front_touchdown", lambda b: 1.0 if lifted(b) and b._pair_contact()[0] else -1.0),
            Transition("A", "HELD", "flight_timeout", lambda b: b.system.time_in_mode(b) - b.p.flight_timeout_s),
            Transition("TD_REAR", "DSS", "front_touchdown", lambda b: 1.0 if b._pair_contact()[0] else -1.0),
            Transition("TD_REAR", "HELD", "landing_timeout", lambda b: b.system.time_in_mode(b) - b.p.landing_timeout_s),
            Transition("TD_FRONT", "DSS", "rear_touchdown", lambda b: 1.0 if b._pair_contact()[1] else -1.0),
            Transition("TD_FRONT", "HELD", "landing_timeout", lambda b: b.system.time_in_mode(b) - b.p.landing_timeout_s),
            Transition("DSS", "HELD", "grasp_held", self._held_margin),
            Transition("DSS", "HELD", "grasp_timeout", lambda b: b.system.time_in_mode(b) - b.p.grasp_timeout_s),
        ]
        return HybridSystem(modes, edges, "CROUCH", snapshot=self._snapshot, clock=lambda b: b.t)

    # -- episode ----------------------------------------------------------------------
    @property
    def standoff_m(self) -> float:
        """L0: front hip (at the start) to the object's centre [m]."""
        return self.p.approach_gap_m - self.spec.near_outer_x_m

    def object_x_nominal(self) -> float:
        """World x of the object's centre for a robot starting at x = 0 [m]."""
        return C.HIP_X_M + self.standoff_m

    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        p = self.p
        draws = self.start_draws(rng)
        obj = SceneObject(self.spec, self.object_x_nominal())
        ground_mu = p.ground_friction
        if p.randomize:
            dx = float(rng.uniform(-p.rand_object_dx_m, p.rand_object_dx_m))
            ground_mu = float(rng.uniform(p.rand_friction_lo, p.rand_friction_hi))
            obj_mu = float(rng.uniform(p.rand_friction_lo, p.rand_friction_hi))
            mass = float(rng.uniform(1.0 - p.rand_mass_frac, 1.0 + p.rand_mass_frac))
            obj = SceneObject(self.spec, obj.x_m + dx, mass_scale=mass, lateral_friction=obj_mu)
            draws.update(object_dx_m=dx, ground_friction=ground_mu, object_friction=obj_mu, object_mass_scale=mass)
        err = float(rng.uniform(-p.sense_error_m, p.sense_error_m))
        draws["object_sense_error_m"] = err
        self._obj_x_sensed = obj.x_m + err
        return Scene(ground_friction=ground_mu, objects=[obj], **draws_start(draws)), draws

    def reset(self, obs: Observation) -> None:
        super().reset(obs)
        self._obj_x = self._obj_x_sensed
        self._lifted = False
        self._landed_f = self._landed_r = False
        self._cage_flags = [0.0, 0.0]

    # -- geometry the controller plans with (object frame -> world, sensed placement) ----
    def _inner_face_x(self, y: float) -> float:
        """World x of the rim/lip's inner face at lateral offset y [m]."""
        return self._obj_x + self.cage.near_face_x(y)

    # -- mode controllers --------------------------------------------------------------
    def _enter_flight(self, b: "Mount") -> None:
        self._lifted = False
        self._landed_f = self._landed_r = False

    def _front_approach(self) -> None:
        """PGC approach: each front toe over the rim, then down onto the cage point."""
        o, s, p = self.o, self.s, self.p
        hx, hz = s.hip(True)
        hxd, hzd = s.hip_velocity(True)
        z_over = self.spec.clear_height_m + p.over_clearance_m
        # Descend in step with the rear toes (as high above the landing surface as they are
        # above the floor) so both pairs land together: a pair landing alone pivots the body.
        tp = o.toe_pos
        rear_height = 0.0 if self._landed_r else max(0.0, min(tp[1][2], tp[3][2]))
        z_cage = self.spec.landing_height_m - p.cage_depth_below_m + p.sync_descent * rear_height
        for li in FRONT:
            toe = o.toe_pos[li]
            x_in = self._inner_face_x(toe[1])
            x_out = self._obj_x + self.spec.near_outer_x_m
            tx, tz = approach_point(toe[0], toe[2], hx, x_out, x_in + p.over_margin_m, z_over,
                                    x_in + p.cage_inset_m, z_cage, p.approach_lead_m)
            r_t, th_t = leg_target_for_point(hx, hz, s.phi, tx, tz, p.front_tuck_extension_m, p.front_max_extension_m)
            rd_t, thd_t = leg_target_rates(hx, hz, hxd, hzd, s.phid, tx, tz) if p.pgc_rate_ff else (0.0, 0.0)
            k = 2 * li
            self.driver.tau[k], self.driver.tau[k + 1] = leg_pd_torques(
                o.q[k], o.q[k + 1], o.qd[k], o.qd[k + 1], C.LEG_SIDE[li], r_t, th_t, self.pgc, rd_t, thd_t)

    def _flight(self, b: "Mount") -> None:
        p = self.p
        if self._airborne() and self._clear_of_ground():
            self._lifted = True
        o = self.o
        if not self._lifted and self.release_until_liftoff():
            return
        for li in REAR:
            self.driver.hold_leg(o, li, p.rear_flight_extension_m, p.rear_flight_angle_rad - o.phi)
        self._front_approach()
        self.driver.f = [0.0, 0.0, 0.0, 0.0]
        self.driver.last = None
        self.driver.contact = (False, False)

    def _stance_wrench(self, z_t: float, phi_t: float, x_t: float | None = None) -> tuple[float, float, float]:
        s, p = self.s, self.p
        fz = C.MASS_KG * (G + p.land_kz * (z_t - s.z) - p.land_dz * s.zd)
        if x_t is None:
            fx = C.MASS_KG * (-p.land_kd_x * s.xd)
        else:
            fx = C.MASS_KG * (p.dss_kp_x * (x_t - s.x) - p.dss_kd_x * s.xd)
        m = C.PITCH_INERTIA_KGM2 * (p.land_kp_phi * (phi_t - s.phi) - p.land_kd_phi * s.phid)
        return fx, max(fz, 0.0), m

    def _landing(self, b: "Mount") -> None:
        cf, cr = self._pair_contact()
        self._landed_f |= cf
        self._landed_r |= cr
        s, p = self.s, self.p
        w = self._stance_wrench(max(s.z, 0.16), s.phi)
        self.driver.stance(self.o, w, self._landed_f, self._landed_r, mu=(0.0, p.mu), yaw_pairs=(False, True),
                           swing_rear=(p.rear_flight_extension_m, p.rear_flight_angle_rad), swing_torques=False, legs=self.s)
        if not self._landed_f:
            self._front_approach()
        if not self._landed_r:
            for li in REAR:
                self.driver.hold_leg(self.o, li, p.rear_flight_extension_m, p.rear_flight_angle_rad - self.o.phi)

    def _held_margin(self, b: "Mount") -> float:
        """> 0 once the body has been still, with both front toes on the object, for
        grasp_hold_s (the robot's own view: body twist and toe contacts, not the object)."""
        o, p = self.o, self.p
        still = (math.sqrt(o.xd * o.xd + o.yd * o.yd + o.zd * o.zd) < p.held_body_speed_mps
                 and o.toe_contact[0] and o.toe_contact[2])
        if not still:
            self._still_since = None
            return -1.0
        if self._still_since is None:
            self._still_since = self.t
        return (self.t - self._still_since) - p.grasp_hold_s

    def _enter_dss(self, b: "Mount") -> None:
        o = self.o
        self._t_dss = self.t
        self._x_hold: float | None = None
        self._still_since: float | None = None
        self._hold_x0: list[float | None] = [None, None]
        self._hold_prev: list[float] = [0.0, 0.0]
        self._hold_t: float | None = None
        # Hold the height the body landed at and the pitch that makes the pairs equally long.
        zf = 0.5 * (o.toe_pos[0][2] + o.toe_pos[2][2])
        zr = 0.5 * (o.toe_pos[1][2] + o.toe_pos[3][2])
        xf = 0.5 * (o.toe_pos[0][0] + o.toe_pos[2][0])
        xr = 0.5 * (o.toe_pos[1][0] + o.toe_pos[3][0])
        self._phi_hold = math.atan2(zf - zr, xf - xr)
        self._z_hold = max(self.s.z, 0.5 * (zf + zr) + 0.16)

    def _cage_hold(self) -> None:
        """Add the cage hold's fore-aft force to each front toe on the object (after the QP,
        which gave them vertical force only)."""
        p, o = self.p, self.o
        if p.hold_kp <= 0.0 and p.hold_kd <= 0.0:
            return
        dt = self.t - self._hold_t if self._hold_t is not None else 0.0
        for j, li in enumerate(FRONT):
            x = o.toe_pos[li][0]
            if self._hold_x0[j] is None:
                self._hold_x0[j] = x
                self._hold_prev[j] = x
            v = (x - self._hold_prev[j]) / dt if dt > 0 else 0.0
            self._hold_prev[j] = x
            fx = -p.hold_kp * (x - self._hold_x0[j]) - p.hold_kd * v
            fx = max(-p.hold_max_n, min(p.hold_max_n, fx))
            # Force on the robot at the toe is -fx on the object: push the object back.
            fx = -fx
            t00, t01, t10, t11 = self.driver.torque_map(li)
            self.driver.tau[2 * li] += t00 * fx
            self.driver.tau[2 * li + 1] += t10 * fx
        self._hold_t = self.t

    def _dss(self, b: "Mount") -> None:
        p, o = self.p, self.o
        ramp = min(1.0, (self.t - self._t_dss) / p.squeeze_ramp_s) if p.squeeze_ramp_s > 0 else 1.0
        f_front = self.driver.f_min_n + ramp * (p.squeeze_min_n - self.driver.f_min_n)
        # The squeeze is a share of the weight: put the COM where the front pair carries
        # squeeze_n with no net horizontal force (only the rear toes can push horizontally).
        # It follows the toes while the landing settles, then stays put: a target that kept
        # following the front toes would let body and object creep away together.
        if self.t - self._t_dss < p.dss_settle_s or self._x_hold is None:
            xf = 0.5 * (o.toe_pos[0][0] + o.toe_pos[2][0])
            xr = 0.5 * (o.toe_pos[1][0] + o.toe_pos[3][0])
            share = min(max(p.squeeze_n / (C.MASS_KG * G), 0.3), 0.7)
            self._x_hold = xr + share * (xf - xr)
        w = self._stance_wrench(self._z_hold, self._phi_hold, self._x_hold)
        self.driver.stance(self.o, w, True, True, mu=(0.0, p.mu), f_min=(f_front, self.driver.f_min_n),
                           yaw_pairs=(False, True), legs=self.s)
        self._cage_hold()

    def _predict(self, b: "Mount") -> list[PredictionRecord]:
        p, s = self.p, self.s
        # The front leg's posture at touchdown: aimed at the cage point from the guard's hip.
        hx, hz = s.hip(True)
        tx = self._inner_face_x(C.HIP_Y_M) + p.cage_inset_m
        r_f, th_f = leg_target_for_point(hx, hz, s.phi, tx, self.spec.landing_height_m,
                                         p.front_tuck_extension_m, p.front_max_extension_m)
        return predict_touchdown(self, r_f, th_f + s.phi, p.rear_flight_extension_m, p.rear_flight_angle_rad,
                                 self.spec.landing_height_m)

    # -- judge ----------------------------------------------------------------------------
    def judge(self, traj: Trajectory, transitions: Sequence[TransitionRecord],
              predictions: Sequence[PredictionRecord], truncated: bool) -> Judgement:
        return judge_mount(self, traj, transitions, predictions, truncated)

    def params(self) -> dict[str, Any]:
        return {**super().params(), "object": self.spec.to_dict(),
                "standoff_m": self.standoff_m, "L": self.spec.l_params(self.standoff_m),
                "object_x_nominal_m": self.object_x_nominal()}


def cage_flags(traj: Trajectory, region: Any) -> dict[str, np.ndarray]:
    """Per tick, for each front toe: its tip touches the object inside the cage region (from
    the recorded true toe positions and object pose)."""
    ox, oy, oz, oyaw = (traj.get(k) for k in ("obj_x", "obj_y", "obj_z", "obj_yaw"))
    out = {}
    for a in ("FL", "FR"):
        on = traj.get(f"toe_object.{a}").astype(bool)
        tx, ty, tz = traj.get(f"toe_x.{a}"), traj.get(f"toe_y.{a}"), traj.get(f"toe_z.{a}")
        flag = np.zeros(len(on), dtype=bool)
        for i in np.flatnonzero(on):
            flag[i] = toe_in_cage((tx[i], ty[i], tz[i]), (ox[i], oy[i], oz[i], oyaw[i]), region)
        out[a] = flag
    return out


def draws_start(draws: dict[str, float]) -> dict[str, float]:
    """The start-state part of a trial's draws, as Scene keywords."""
    return {k: draws[k] for k in ("start_x_m", "start_pitch_rad", "start_yaw_rad", "start_extension_m")}


def judge_mount(b: Mount, traj: Trajectory, transitions: Sequence[TransitionRecord],
                predictions: Sequence[PredictionRecord], truncated: bool) -> Judgement:
    """Success criteria of the mount, from ground-truth channels (the issue's (a)-(e)):

    (a) at the end both front toes touch the object inside its cage region and both rear
        toes touch the ground;
    (b) the object moved < 3 cm horizontally and turned < 5 deg over the whole trial;
    (c) before the grasp (entry into DSS) no robot link but the front toes touched the object;
    (d) the body is upright (|roll| < 0.3 rad) throughout and the grasp held for the last 1 s
        with the object still;
    (e) guard (5) was reached before lift-off.
    """
    p = b.p
    t = traj.get("t")
    n = len(t)
    reasons: list[str] = []
    metrics: dict[str, float] = {}
    i_lift = judge_takeoff(p, traj, transitions, reasons, metrics)  # (e)
    ground = {a: traj.get(f"toe_ground.{a}").astype(bool) for a in C.LEG_ABBREV}
    on_obj = {a: traj.get(f"toe_object.{a}").astype(bool) for a in C.LEG_ABBREV}
    ox, oy, oyaw = traj.get("obj_x"), traj.get("obj_y"), traj.get("obj_yaw")
    cage = cage_flags(traj, b.cage)
    shift = np.hypot(ox - ox[0], oy - oy[0])
    turn = np.abs(np.remainder(oyaw - oyaw[0] + math.pi, 2 * math.pi) - math.pi)
    metrics["object_shift_max_m"] = float(shift.max())
    metrics["object_shift_final_m"] = float(shift[-1])
    metrics["object_turn_max_rad"] = float(turn.max())
    # (a)
    missing = [a for a in ("FL", "FR") if not (on_obj[a][-1] and cage[a][-1])]
    if missing:
        reasons.append(f"at the end the front toe(s) {', '.join(missing)} are not on the object inside its cage")
    rear_off = [a for a in ("RL", "RR") if not ground[a][-1]]
    if rear_off:
        reasons.append(f"at the end the rear toe(s) {', '.join(rear_off)} are not on the ground")
    # (b)
    if shift.max() >= p.max_object_shift_m:
        reasons.append(f"the object moved {shift.max() * 100:.1f} cm (limit {p.max_object_shift_m * 100:.0f} cm)")
    if turn.max() >= p.max_object_turn_rad:
        reasons.append(f"the object turned {math.degrees(turn.max()):.1f} deg (limit {math.degrees(p.max_object_turn_rad):.0f} deg)")
    # (c)
    grasp = next((tr for tr in transitions if tr.dst == "DSS"), None)
    i_grasp = tick_of(t, grasp.t_s) if grasp else n
    names = {int(k): v for k, v in b.engine_info.get("contact_link_bits", {}).items()}
    front_toe_bits = 0
    for k, name in names.items():
        if name.startswith("lower_leg_front_"):
            front_toe_bits |= 1 << k
    mask = traj.get("object_contact_links").astype(np.int64)[:i_grasp]
    bad = np.bitwise_and(mask, ~np.int64(front_toe_bits))
    if np.any(bad):
        i_bad = int(np.flatnonzero(bad)[0])
        links = link_names_in(int(bad[i_bad]), b.engine_info)
        reasons.append(f"before the grasp {', '.join(links)} touched the object at t = {t[i_bad]:.3f} s")
    # (d)
    roll = traj.get("roll")
    if np.any(np.abs(roll) >= p.upright_roll_rad):
        reasons.append(f"the body rolled {np.abs(roll).max():.2f} rad (limit {p.upright_roll_rad} rad)")
    held = next((tr for tr in transitions if tr.guard == "grasp_held"), None)
    if held is None:
        end = next((tr.guard for tr in transitions if tr.dst == "HELD"), "the time limit")
        reasons.append(f"the grasp was never closed and held (ended on {end})")
    else:
        last = t >= t[-1] - p.grasp_hold_s
        contact_frac = min(float(on_obj[a][last].mean()) for a in ("FL", "FR"))
        metrics["grasp_contact_frac"] = contact_frac
        obj_speed = np.hypot(traj.get("obj_xd"), traj.get("obj_yd"))[last]
        metrics["object_speed_max_in_grasp_mps"] = float(obj_speed.max())
        if t[-1] - t[i_grasp] < p.grasp_hold_s:
            reasons.append(f"the grasp lasted {t[-1] - t[i_grasp]:.2f} s, less than {p.grasp_hold_s:g} s")
        if contact_frac < p.grasp_contact_frac:
            reasons.append(f"in the last {p.grasp_hold_s:g} s a front toe touched the object only "
                           f"{contact_frac * 100:.0f} % of the time")
        if obj_speed.max() >= p.still_object_speed_mps:
            reasons.append(f"the object was not still in the grasp (up to {obj_speed.max():.3f} m/s)")
    # Touchdown predictions vs the physics.
    i_clear = clear_of_ground_tick(traj, i_lift)
    if i_clear is not None:
        front_td = first(on_obj["FL"] | on_obj["FR"] | ground["FL"] | ground["FR"], i_clear)
        rear_td = first(ground["RL"] | ground["RR"], i_clear)
        tds = [i for i in (front_td, rear_td) if i is not None]
        fill_touchdown_predictions(predictions, traj, rear_td, front_td, min(tds) if tds else None, metrics)
        if front_td is not None:
            metrics["front_touchdown_x_obj_m"] = float(0.5 * (traj.get("toe_x.FL")[front_td] + traj.get("toe_x.FR")[front_td]) - ox[front_td])
    metrics["other_ground_contact_ticks"] = float((traj.get("ground_contact_links") != 0).sum())
    if truncated:
        reasons.insert(0, "time limit reached before the behavior ended")
        return Judgement(Outcome.TRUNCATED, reasons, metrics)
    return Judgement(Outcome.SUCCESS if not reasons else Outcome.FAILURE, reasons, metrics)
