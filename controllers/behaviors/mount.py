"""Behavior ``mount`` (paper Fig. 3, eqs. 4-7): leap the front toes into a caster-wheeled
object and close a pre-grasp cage without pushing the object away.

    CROUCH --settled--> DSG --G_DSG_A (5) [R_DSG_DSS]--> LIFTOFF --cleared--> A (0,0) --rear_touchdown--> TD_REAR (1,0) --front_touchdown--> DSS (1,2) --grasp_held--> HELD
                         └ stroke_end / early_liftoff -->  (1,1)  --release_timeout--> A  --front_touchdown-> TD_FRONT (0,2) --rear_touchdown--> DSS
                                                                                           --both_touchdown------------------------------------> DSS
                                                          flight_timeout / landing_timeout / grasp_timeout --> HELD (judged a failure)

* DSG: the floating-torso take-off of eq. 4 (shared fragment, controllers/behaviors/takeoff.py).
* LIFTOFF: the toes stay down a few ms after the guard: the legs are released so that moving
  them to the flight posture does not brake the body.
* A: rear legs held at a fixed extension and world angle, leaning forward to brake on landing;
  each front toe follows the PGC template's approach: held high until past the rim or lip, then
  down onto the cage point, in step with the rear toes' height so both pairs land together.
* TD_REAR / TD_FRONT: each pair that has touched down is in stance (the stance P-D, damping only
  in x). Toes on the object push straight down (friction bound 0, no yaw shift): casters resist
  nothing horizontally, so only the rear toes on the ground brake the body.
* DSS: the squeeze, as a weight share: the COM is servoed to where the front pair carries
  ``squeeze_n``, the front pair's minimum normal force ramps to ``squeeze_min_n``; the cage hold
  (PGC) stops the object through the toes stuck to it. After 1 s still: HELD.

The controller plans with the object's geometry and its *sensed* placement (the paper's "sensed
parameters {L_i}"): where the object really stands, read once before the trial with a sensing
error (uniform, +-sense_error_m). With --randomize (placement) the placement varies by +-2 cm;
the controller never knows the friction or the mass. With --randomize objects it plans with the
drawn geometry (controllers/behaviors/randomization.py).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Sequence

import numpy as np

from controllers.behaviors.base import DeclaredBehavior, param
from controllers.behaviors.takeoff import (
    BASIN_KEYS, PlacementParams, TakeoffParams, behavior_object_scene, takeoff_fragment,
)
from controllers.commands import FRONT_LEGS, REAR_LEGS, pair_mid
from controllers.criteria import (
    Criterion, ObjectUndisturbed, OnlyToeTipsTouch, RollUpright, TakeoffInBasin, TrialView, first, object_shift,
)
from controllers.guards import Cleared, HeldStill, Timeout, Touchdown
from controllers.hybrid import Mode, Tick, Transition
from controllers.predictions import TouchdownEq67
from controllers.records import BASIN_STATE_KEYS, Trajectory, TransitionRecord
from controllers.templates.pregrasp_cage import (
    CageGeometry, CageHold, PGCApproach, PGCGains, leg_target_for_point, toe_in_cage,
)
from controllers.templates.stance import HoldPosture, ReleaseLegs, StanceGains, StancePD
from controllers.touchdowns import record_touchdown_predictions
from robots.backend import Scene
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2

#: Legacy parameter names that are success criteria now (``--set`` on them is refused).
CRITERION_KEYS = {"max_object_shift_m": "object_undisturbed", "max_object_turn_rad": "object_undisturbed",
                  "upright_roll_rad": "roll_upright", "grasp_hold_s": "grasp_held",
                  "still_object_speed_mps": "grasp_held", "grasp_contact_frac": "grasp_held"}


@dataclasses.dataclass
class MountParams(TakeoffParams, PlacementParams):
    """Targets and settings of one mount case (SI units)."""

    # The standoff L0 (front hip at the start to the object's centre) follows from the object:
    # its near rim/lip outer face is placed approach_gap_m ahead of the front hip, so that the
    # crouched front knees (~0.1 m ahead of the hips) clear it whatever the object's size.
    approach_gap_m: float = param(0.17, "settings")
    # Flight: rear posture; front toes over the rim/lip, then into the cage.
    rear_flight_extension_m: float = param(0.20, "settings", bounds=(C.R_MIN_M, C.R_USABLE_MAX_M))
    rear_flight_angle_rad: float = param(0.30, "settings", "world frame, toe forward: brakes on landing")
    front_tuck_extension_m: float = param(0.12, "settings", bounds=(C.R_MIN_M, C.R_USABLE_MAX_M))
    front_max_extension_m: float = param(0.27, "settings", bounds=(C.R_MIN_M, C.R_USABLE_MAX_M))
    over_clearance_m: float = param(0.03, "settings", "toe height above the rim/lip top while crossing it")
    over_margin_m: float = param(0.015, "settings", "how far past the rim's inner face before descending")
    # Cage point: this far inside the rim's inner face. The toe lands ~1.6 cm deeper than it aims
    # (it is still moving forward when it meets the floor). At 1.5 cm the front shins grazed the
    # stool's rim 2.8 cm above the tip on landing at +0.2 rad (2 of 5); 2.5 cm clears it and
    # still lands inside the 6 cm cage.
    cage_inset_m: float = param(0.025, "targets")
    # The rim face the cage point is set from: read at the outboard lower link's outer side, not on
    # the toe's line. On a round basin that face is farther in, and the outboard shin met the rim
    # first on small basins with tall rims (docs/experiments/mount-objects-rims.md).
    cage_link_offset_m: float = param(C.LOWER_LINK_OUTBOARD_M, "settings", "the rim face is read this far either "
                                      "side of the toe's line (0: on it, the former cage point) [m]", bounds=(0.0, 0.05))
    # A cage point nearer the front hip than the tucked leg (on a high basin floor, with the point
    # raised as high as the rear toes are) is aimed at lower, at its x: clamped along the ray to it,
    # the toe went past it and landed past the cage (docs/experiments/mount-objects-rims.md).
    cage_keep_x: bool = param(True, "settings", "a cage point within the tucked leg's reach is aimed at lower, "
                              "at its x (false: the leg clamped along the ray to it, the former approach)")
    # A cart not the case's own (an object file, a drawn cart) takes the flight its clear height
    # picks from the catalog's table (pedictl/execution/catalog.py, CART_FLIGHT_BY_CLEAR).
    flight_by_clear_height: bool = param(True, "settings", "a cart not the case's own takes the flight its clear "
                                         "height picks (false: the case's flight on every cart, the former)")
    cage_depth_below_m: float = param(0.01, "settings", "aim below the landing surface so the leg reaches it")
    approach_lead_m: float = param(0.05, "settings", "how far ahead of its hip the toe may be while rising")
    approach_outer_margin_m: float = param(0.02, "settings", "while rising, how far short of the rim's outer face")
    # The ballistic trajectory is chosen from the sensed object (the paper's "sensed L_i"): xd*
    # grows by the sensed placement's offset from nominal over the flight time 2 zd*/g, so that
    # the toes meet the rim and the cage where they would for the nominal placement.
    # The cage hold: toes on the object stick to it, so their world motion is the object's; a
    # small fore-aft P-D on it, per front toe, stops the object (0 disables it).
    hold_kp: float = param(300.0, "gains", "[N/m]")
    hold_kd: float = param(30.0, "gains", "[N*s/m]")
    hold_max_n: float = param(8.0, "gains")
    # Stance after touchdown.
    land_kz: float = param(100.0, "gains", "[1/s^2]")
    land_dz: float = param(16.0, "gains", "[1/s]")
    land_kd_x: float = param(8.0, "gains", "[1/s] rear-only braking")
    land_kp_phi: float = param(400.0, "gains")
    land_kd_phi: float = param(40.0, "gains")
    squeeze_n: float = param(30.0, "targets", "front pair's share of the weight in the grasp [N]")
    squeeze_min_n: float = param(15.0, "targets", "front pair's minimum normal force in the grasp [N]")
    squeeze_ramp_s: float = param(0.1, "settings")
    dss_kp_x: float = param(25.0, "gains", "[1/s^2] COM to where the front pair carries squeeze_n")
    dss_kd_x: float = param(10.0, "gains", "[1/s]")
    dss_settle_s: float = param(0.3, "settings", "the COM target follows the toes this long after the grasp closes")
    held_body_speed_mps: float = param(0.03, "settings", "body 'still' for the grasp_held guard")
    held_s: float = param(1.0, "settings", "how long still before grasp_held")
    held_filter_s: float = param(0.05, "settings", "grasp_held's low-pass of the observed body velocity (sensor "
                                 "noise; 0: raw) [s]", bounds=(0.0, 1.0))
    grasp_timeout_s: float = param(3.0, "settings", "DSS without a held grasp ends here (judged a failure)")
    flight_timeout_s: float = param(0.8, "settings")
    landing_timeout_s: float = param(1.0, "settings")
    # --randomize placement (PlacementParams): the movable object's mass scale too.
    rand_mass_frac: float = param(0.2, "randomization", bounds=(0.0, 0.9))


class _DSSTargets:
    """The squeeze's targets, chosen on entry to DSS: the height the body landed at, the pitch that
    makes both pairs equally long, and a COM x that follows the toes while the landing settles, then
    stays put (a target that kept following the front toes let body and object creep away)."""

    def __init__(self, p: MountParams) -> None:
        self.p = p
        self.z = self.phi = self.t0 = 0.0
        self.x: float | None = None

    def reset(self, k: Tick) -> None:
        tp = k.o.toe_pos
        zf, zr = pair_mid(tp, True, 2), pair_mid(tp, False, 2)
        xf, xr = pair_mid(tp, True), pair_mid(tp, False)
        self.phi = math.atan2(zf - zr, xf - xr)
        self.z = max(k.s.z, 0.5 * (zf + zr) + 0.16)
        self.t0 = k.t
        self.x = None

    def x_target(self, k: Tick) -> float:
        if k.t - self.t0 < self.p.dss_settle_s or self.x is None:
            tp = k.o.toe_pos
            xf, xr = pair_mid(tp, True), pair_mid(tp, False)
            share = min(max(self.p.squeeze_n / (C.MASS_KG * G), 0.3), 0.7)
            self.x = xr + share * (xf - xr)
        return self.x

    def f_min(self, k: Tick, f_floor: float) -> tuple[float, float]:
        p = self.p
        ramp = min(1.0, (k.t - self.t0) / p.squeeze_ramp_s) if p.squeeze_ramp_s > 0 else 1.0
        return f_floor + ramp * (p.squeeze_min_n - f_floor), f_floor


class Mount(DeclaredBehavior):
    """DSG take-off into a pre-grasp cage of a pedipulable object."""

    name = "mount"

    def __init__(self, params: MountParams, spec: Any, driver: Any = None, pgc: PGCGains | None = None,
                 setting_for: Callable[[Any], tuple[str, MountParams]] | None = None) -> None:
        """``setting_for(spec)``: (its name, the parameters) an object picks (the catalog's cart
        flight by clear height); with it a drawn object (``--randomize objects``) picks its own."""
        self.spec, self.setting_for = spec, setting_for
        self.pgc = pgc or PGCGains()
        self.cage = spec.cage_region()
        self.obj_x = 0.0  # the object's sensed position, which the controller plans with [m]
        self._obj_x_sensed = 0.0
        super().__init__(params, driver)

    # -- geometry the controller plans with (object frame -> world, sensed placement) ----
    @property
    def standoff_m(self) -> float:
        """L0: front hip (at the start) to the object's centre [m]."""
        return self.p.approach_gap_m - self.spec.near_outer_x_m

    def object_x_nominal(self) -> float:
        """World x of the object's centre for a robot starting at x = 0 [m]."""
        return self._x_nominal_for(self.spec)

    def _inner_face_x(self, y: float) -> float:
        """World x of the rim/lip's inner face at lateral offset y [m]."""
        return self.obj_x + self.cage.near_face_x(y)

    def _geometry(self) -> CageGeometry:
        p = self.p
        return CageGeometry(
            x_outer=self.obj_x + self.spec.near_outer_x_m, inner_face=self._inner_face_x,
            z_over=self.spec.clear_height_m + p.over_clearance_m, inset=p.cage_inset_m,
            over_margin=p.over_margin_m, lead=p.approach_lead_m, r_min=p.front_tuck_extension_m,
            r_max=p.front_max_extension_m, outer_margin=p.approach_outer_margin_m,
            link_offset=p.cage_link_offset_m, keep_x=p.cage_keep_x)

    def _z_cage(self, k: Tick) -> float:
        """The cage point's height: below the landing surface, raised by the rear toes' height
        above the floor (so both pairs land together: a pair landing alone pivots the body)."""
        tp = k.o.toe_pos
        rear_height = 0.0 if k.landed[1] else max(0.0, min(tp[1][2], tp[3][2]))
        return self.spec.landing_height_m - self.p.cage_depth_below_m + rear_height

    def logged_transition_state(self, v: TrialView, tr: TransitionRecord) -> dict[str, float]:
        """DSG's basin centre for a logged trial: xd* adapted to the logged object placement
        (its x at the start, when logged), as :meth:`xd_target` adapts it to the sensed one."""
        if tr.src != "DSG":
            return {}
        p = self.p
        xd = p.xd_target_mps
        if "obj_x" in v.traj.names():
            xd += (float(v.get("obj_x")[0]) - self.object_x_nominal()) / (2.0 * p.zd_target_mps / G)
        return dict(zip(BASIN_STATE_KEYS, (p.phi_target_rad, xd, p.zd_target_mps)))

    def xd_target(self) -> float:
        """The take-off's xd* for this trial [m/s]: the case's, plus the sensed placement's offset
        from nominal over the flight time 2 zd*/g."""
        p = self.p
        return p.xd_target_mps + (self.obj_x - self.object_x_nominal()) / (2.0 * p.zd_target_mps / G)

    def postures(self, k: Tick) -> tuple[float, float, float, float]:
        """Eqs. 6-7's postures at the crossing: the front leg aimed at the cage point from the
        guard's hip, the rear leg at its flight posture."""
        p, s = self.p, k.s
        hx, hz = s.hip(True)
        tx = self._geometry().cage_x(C.HIP_Y_M)
        r_f, th_f = leg_target_for_point(hx, hz, s.phi, tx, self.spec.landing_height_m,
                                         p.front_tuck_extension_m, p.front_max_extension_m)
        return r_f, th_f + s.phi, p.rear_flight_extension_m, p.rear_flight_angle_rad

    # -- the declaration ---------------------------------------------------------------------
    def graph(self):
        p = self.p
        modes, edges = takeoff_fragment(p, "LIFTOFF", _LazyPrediction(self), xd_target=self.xd_target)
        rear_hold = HoldPosture(REAR_LEGS, p.rear_flight_extension_m, p.rear_flight_angle_rad, unless_landed=True)
        approach = PGCApproach(_LazyGeometry(self), self._z_cage, self.pgc, FRONT_LEGS)
        flight_approach = PGCApproach(_LazyGeometry(self), self._z_cage, self.pgc, FRONT_LEGS,
                                      until_landed=False)
        land_gains = StanceGains(kz=p.land_kz, dz=p.land_dz, kx=0.0, dx=p.land_kd_x, kphi=p.land_kp_phi, dphi=p.land_kd_phi)
        dss_gains = dataclasses.replace(land_gains, kx=p.dss_kp_x, dx=p.dss_kd_x)
        # Toes on the object push straight down (friction bound 0) and carry no yaw shift.
        on_object = dict(mu=(0.0, p.mu), yaw_pairs=(False, True))
        landing = StancePD(land_gains, z=lambda k: max(k.s.z, 0.16), phi=lambda k: k.s.phi, pairs="landed", **on_object)
        dss = _DSSTargets(p)
        f_floor = self.driver.f_min_n
        squeeze = StancePD(dss_gains, z=lambda k: dss.z, phi=lambda k: dss.phi, x=dss.x_target,
                           f_min=lambda k: dss.f_min(k, f_floor), on_reset=dss.reset, **on_object)
        hold = CageHold(p.hold_kp, p.hold_kd, p.hold_max_n, FRONT_LEGS)
        modes += [
            Mode("LIFTOFF", "(1,1)", [ReleaseLegs()], description="legs released until the toes leave"),
            Mode("A", "(0,0)", [HoldPosture(REAR_LEGS, p.rear_flight_extension_m, p.rear_flight_angle_rad),
                                flight_approach], description="ballistic flight; front toes over the rim (PGC)"),
            Mode("TD_REAR", "(1,0)", [landing, approach, rear_hold], description="rear toes down first"),
            Mode("TD_FRONT", "(0,2)", [landing, approach, rear_hold], description="front toes on the object first"),
            Mode("DSS", "(1,2)", [squeeze, hold], description="squeeze the pre-grasp cage"),
            Mode("HELD", "(1,2)", [squeeze, hold], terminal=True, description="grasp held"),
        ]
        edges += [
            Transition("LIFTOFF", "A", Cleared(0.02)),
            Transition("LIFTOFF", "A", Timeout(0.03, "release_timeout")),
            Transition("A", "DSS", Touchdown("both", name="both_touchdown")),
            Transition("A", "TD_REAR", Touchdown("rear", name="rear_touchdown")),
            Transition("A", "TD_FRONT", Touchdown("front", name="front_touchdown")),
            Transition("A", "HELD", Timeout(p.flight_timeout_s, "flight_timeout")),
            Transition("TD_REAR", "DSS", Touchdown("front", armed_clear_m=None, name="front_touchdown")),
            Transition("TD_REAR", "HELD", Timeout(p.landing_timeout_s, "landing_timeout")),
            Transition("TD_FRONT", "DSS", Touchdown("rear", armed_clear_m=None, name="rear_touchdown")),
            Transition("TD_FRONT", "HELD", Timeout(p.landing_timeout_s, "landing_timeout")),
            Transition("DSS", "HELD", HeldStill(p.held_s, p.held_body_speed_mps, legs=FRONT_LEGS,
                                                name="grasp_held", filter_s=p.held_filter_s)),
            Transition("DSS", "HELD", Timeout(p.grasp_timeout_s, "grasp_timeout")),
        ]
        return modes, edges, "CROUCH"

    def criteria(self) -> Sequence[Criterion]:
        p = self.p
        return [GraspAtEnd(self.cage), ObjectUndisturbed(), OnlyToeTipsTouch(), RollUpright(), GraspHeld(),
                TakeoffInBasin("DSG", "G_DSG_A", p.basin_eps())]

    def observe(self, v: TrialView) -> None:
        leave = v.transition(src="DSG")
        if leave is not None and "basin_xd_mps" in leave.state:
            v.metrics["xd_target_used_mps"] = float(leave.state["basin_xd_mps"])
        record_touchdown_predictions(v, self.postures, self.spec.landing_height_m, front_surface="object")
        i_clear = v.clear_after(v.liftoff_after(0))
        if i_clear is not None:
            o, g = v.tips_object, v.tips_ground
            i_front = first(o[0] | o[2] | g[0] | g[2], i_clear)
            if i_front is not None:
                v.metrics["front_touchdown_x_obj_m"] = float(
                    0.5 * (v.get("toe_x.FL")[i_front] + v.get("toe_x.FR")[i_front]) - v.get("obj_x")[i_front])

    # -- episode ---------------------------------------------------------------------------------
    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        scene, draws, self._obj_x_sensed = behavior_object_scene(self, rng, self._x_nominal_for,
                                                                 self.setting_for is not None)
        return scene, draws

    def _x_nominal_for(self, spec: Any) -> float:
        """:meth:`object_x_nominal` for object ``spec`` [m]."""
        return C.HIP_X_M + (self.p.approach_gap_m - spec.near_outer_x_m)  # as standoff_m, to the bit

    def respec(self, spec: Any) -> None:
        """Rebuild for object ``spec`` (a drawn geometry): everything planned from the object as
        ``Mount(params, spec)`` plans it, as if a user's object file had given it, with the
        setting it picks (``setting_for``) if there is a table."""
        p = self.p if self.setting_for is None else self.setting_for(spec)[1]
        self.__init__(p, spec, self.driver if p == self.p else None, self.pgc, self.setting_for)  # type: ignore[misc]

    def reset(self, obs: Any) -> None:
        self.obj_x = self._obj_x_sensed
        super().reset(obs)

    def params(self) -> dict[str, Any]:
        return {**super().params(), "object": self.spec.to_dict(), "standoff_m": self.standoff_m,
                "L": self.spec.l_params(self.standoff_m), "object_x_nominal_m": self.object_x_nominal(),
                "takeoff_mode": "DSG", "basin_guard": "G_DSG_A", "basin_keys": BASIN_KEYS,
                **({} if self.setting_for is None else {"setting": self.setting_for(self.spec)[0]})}


class _LazyGeometry:
    """The cage geometry read when used: the sensed placement is known only at reset."""

    def __init__(self, b: Mount) -> None:
        self.b = b

    def __getattr__(self, name: str) -> Any:
        return getattr(self.b._geometry(), name)


class _LazyPrediction(TouchdownEq67):
    """Eqs. 6-7 with the object's landing surface and the mount's postures."""

    def __init__(self, b: Mount) -> None:
        super().__init__(b.postures, b.spec.landing_height_m)


def cage_flags(traj: Trajectory, region: Any) -> dict[str, np.ndarray]:
    """Per tick, for each front toe: its tip touches the object inside the cage region (from the
    recorded true toe positions and object pose)."""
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


class GraspAtEnd(Criterion):
    """(a) At the end both front toe tips touch the object inside its cage region and both rear
    toe tips touch the ground."""

    name = "grasp_at_end"

    def __init__(self, region: Any) -> None:
        self.region = region

    def check(self, v: TrialView) -> list[str]:
        cage = cage_flags(v.traj, self.region)
        out = []
        missing = [a for a in ("FL", "FR") if not cage[a][-1]]
        if missing:
            out.append(f"at the end the front toe(s) {', '.join(missing)} are not on the object inside its cage")
        rear_off = [a for j, a in ((1, "RL"), (3, "RR")) if not v.tips_ground[j][-1]]
        if rear_off:
            out.append(f"at the end the rear toe(s) {', '.join(rear_off)} are not on the ground")
        return out


class GraspHeld(Criterion):
    """(d) The grasp closed and was held: grasp_held fired; in the last 1 s both front toes
    touched the object on >= 90 % of the ticks and the object stayed slower than 0.02 m/s."""

    name = "grasp_held"
    HOLD_S = 1.0
    CONTACT_FRAC = 0.9
    OBJECT_SPEED_MPS = 0.02

    def check(self, v: TrialView) -> list[str]:
        held = v.transition(guard="grasp_held")
        if held is None:
            end = next((tr.guard for tr in v.transitions if tr.dst == "HELD"), "the time limit")
            return [f"the grasp was never closed and held (ended on {end})"]
        out = []
        grasp = v.transition(dst="DSS")
        i_grasp = v.tick_of(grasp.t_s) if grasp else v.n - 1
        last = v.t >= v.t[-1] - self.HOLD_S
        frac = min(float(v.tips_object[j][last].mean()) for j in FRONT_LEGS)
        speed = np.hypot(v.get("obj_xd"), v.get("obj_yd"))[last]
        v.metrics["grasp_contact_frac"] = frac
        v.metrics["object_speed_max_in_grasp_mps"] = float(speed.max())
        if v.t[-1] - v.t[i_grasp] < self.HOLD_S:
            out.append(f"the grasp lasted {v.t[-1] - v.t[i_grasp]:.2f} s, less than {self.HOLD_S:g} s")
        if frac < self.CONTACT_FRAC:
            out.append(f"in the last {self.HOLD_S:g} s a front toe touched the object only {frac * 100:.0f} % of the time")
        if speed.max() >= self.OBJECT_SPEED_MPS:
            out.append(f"the object was not still in the grasp (up to {speed.max():.3f} m/s)")
        return out


__all__ = ["CRITERION_KEYS", "GraspAtEnd", "GraspHeld", "Mount", "MountParams", "cage_flags", "object_shift"]
