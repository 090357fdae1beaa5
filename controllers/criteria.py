"""Success criteria: objects that check a trial's recorded ground truth and name what broke.

A :class:`Criterion` looks at a :class:`TrialView` (the recorded trajectory of ground-truth
channels, the transitions and predictions) and returns the reasons it failed, in words (an
empty list: it holds); it may add metrics. :func:`judge` runs every criterion of a behavior and
lists every one that broke. Criteria are fixed per behavior version: their thresholds are
class constants, not run-time parameters (``pedictl run --set`` on one is refused).

The contact criterion covers the whole trial: a toe-tip contact is one whose point lies within
2 cm of the lower leg's distal end (robots.backend.TOE_TIP_RADIUS_M); any other robot link
touching the ground or the object, a shank included, breaks it.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Callable, Sequence

import numpy as np

from controllers.records import BASIN_STATE_KEYS, Outcome, PredictionRecord, TransitionRecord, Trajectory
from robots.minitaur import constants as C
from robots.minitaur.motor import MAX_TORQUE_NM

G = C.GRAVITY_MPS2


@dataclasses.dataclass
class Judgement:
    """The verdict on one trial: outcome, every broken criterion in words, and metrics."""

    outcome: Outcome
    reasons: list[str]
    metrics: dict[str, float]

    @property
    def reason(self) -> str:
        return "; ".join(self.reasons)


def first(mask: np.ndarray, start: int = 0) -> int | None:
    """Index of the first True at or after ``start`` (None if there is none)."""
    idx = np.flatnonzero(mask[start:])
    return int(idx[0]) + start if idx.size else None


class TrialView:
    """One trial's record as the criteria read it, with the derived events they share."""

    def __init__(self, traj: Trajectory, transitions: Sequence[TransitionRecord],
                 predictions: Sequence[PredictionRecord], truncated: bool,
                 engine_info: dict[str, Any] | None = None) -> None:
        self.traj, self.transitions, self.predictions = traj, list(transitions), list(predictions)
        self.truncated = truncated
        self.engine_info = engine_info or {}
        self.metrics: dict[str, float] = {}
        self.t = traj.get("t")
        self.n = len(self.t)

    def get(self, name: str) -> np.ndarray:
        return self.traj.get(name)

    def tick_of(self, t_s: float) -> int:
        """Index of the tick at time t_s [s]."""
        return min(int(np.searchsorted(self.t, t_s - 1e-9)), self.n - 1)

    def transition(self, guard: str | None = None, src: str | None = None, dst: str | None = None
                   ) -> TransitionRecord | None:
        """The first transition matching every given field."""
        for tr in self.transitions:
            if (guard is None or tr.guard == guard) and (src is None or tr.src == src) and (dst is None or tr.dst == dst):
                return tr
        return None

    @functools.cached_property
    def tips_ground(self) -> np.ndarray:
        """(4, n) toe-tip-on-ground flags, legs FL, RL, FR, RR."""
        return np.stack([self.get(f"toe_ground.{a}") for a in C.LEG_ABBREV]).astype(bool)

    @functools.cached_property
    def tips_object(self) -> np.ndarray:
        return np.stack([self.get(f"toe_object.{a}") for a in C.LEG_ABBREV]).astype(bool)

    @functools.cached_property
    def anything_touches(self) -> np.ndarray:
        """Per tick: any robot link touches the ground or an object."""
        return (self.tips_ground.any(axis=0) | self.tips_object.any(axis=0)
                | (self.get("ground_contact_links") != 0) | (self.get("object_contact_links") != 0))

    def liftoff_after(self, start: int) -> int | None:
        """The first tick at or after ``start`` with nothing of the robot touching anything."""
        return first(~self.anything_touches, start)

    def clear_after(self, start: int | None, height_m: float = 0.02) -> int | None:
        """First tick at or after ``start`` with every toe ``height_m`` above the floor: touchdowns
        are looked for from there (the toes may skim the ground just after lift-off)."""
        if start is None:
            return None
        z = np.stack([self.get(f"toe_z.{a}") for a in C.LEG_ABBREV]).min(axis=0)
        return first(z > height_m, start)

    def link_names(self, mask: int) -> list[str]:
        names = {int(k): v for k, v in self.engine_info.get("contact_link_bits", {}).items()}
        return [names.get(k, f"link {k}") for k in range(32) if mask >> k & 1]


class Criterion:
    """Base: ``check(view)`` -> the reasons it broke (empty: it holds)."""

    name = "criterion"

    def check(self, v: TrialView) -> list[str]:
        raise NotImplementedError

    def thresholds(self) -> dict[str, float]:
        """The criterion's fixed numbers (recorded with the trial; not overridable)."""
        return {k: getattr(self, k) for k in dir(type(self)) if k.isupper() and not k.startswith("_")}


def judge(criteria: Sequence[Criterion], v: TrialView) -> Judgement:
    """Run every criterion; a truncated trial is TRUNCATED whatever they say."""
    reasons: list[str] = []
    for c in criteria:
        reasons.extend(c.check(v))
    if v.truncated:
        return Judgement(Outcome.TRUNCATED, ["time limit reached before the behavior ended"] + reasons, v.metrics)
    return Judgement(Outcome.SUCCESS if not reasons else Outcome.FAILURE, reasons, v.metrics)


# -- the take-off (eqs. 4-5) --------------------------------------------------------------------


class TakeoffInBasin(Criterion):
    """Guard (5) was reached while a toe still touched the ground, with the true COM velocity and
    pitch inside the basin there. Records the errors at the guard (COM and base) and at real
    lift-off (the first tick with nothing touching), whether lift-off was inside the basin, and
    the apex rise of the COM against zd_liftoff^2 / 2g and zd*^2 / 2g.

    The basin's centre (phi*, xd*, zd*) is read from the record: the state of the transition out
    of ``mode`` (``BASIN_STATE_KEYS``, written by the basin guard whichever guard fired), so the verdict
    can be recomputed from a stored trial alone."""

    name = "takeoff_in_basin"

    def __init__(self, mode: str, guard: str, eps: tuple[float, float, float]) -> None:
        self.mode, self.guard, self.eps = mode, guard, eps

    @staticmethod
    def _errors(v: TrialView, i: int, targets: tuple[float, ...], com: bool = True) -> tuple[float, float, float]:
        phi_t, xd_t, zd_t = targets
        xd = v.get("com_xd" if com else "xd")[i]
        zd = v.get("com_zd" if com else "zd")[i]
        return float(phi_t - v.get("phi")[i]), float(xd_t - xd), float(zd_t - zd)

    def _inside(self, e: tuple[float, float, float]) -> bool:
        return all(abs(a) < b for a, b in zip(e, self.eps))

    def check(self, v: TrialView) -> list[str]:
        m, reasons = v.metrics, []
        entry = v.transition(dst=self.mode)
        leave = v.transition(src=self.mode)
        g5 = v.transition(guard=self.guard)
        if leave is None:
            return [f"guard (5) not reached before lift-off ({self.mode} never ended)"]
        if not all(key in leave.state for key in BASIN_STATE_KEYS):
            return [f"the record of {self.mode}'s exit has no basin targets ({', '.join(BASIN_STATE_KEYS)})"]
        targets = tuple(float(leave.state[key]) for key in BASIN_STATE_KEYS)
        i_entry = v.tick_of(entry.t_s) if entry else 0
        i_lift = v.liftoff_after(i_entry)
        i_g = v.tick_of(leave.t_s)
        e = self._errors(v, i_g, targets)
        eb = self._errors(v, i_g, targets, com=False)
        m.update(takeoff_err_phi_rad=e[0], takeoff_err_xd_mps=e[1], takeoff_err_zd_mps=e[2],
                 takeoff_base_err_xd_mps=eb[1], takeoff_base_err_zd_mps=eb[2])
        m["stance_s"] = float(v.t[i_g] - v.t[i_entry])
        if g5 is None:
            reasons.append(f"guard (5) not reached before lift-off ({self.mode} ended on {leave.guard})")
        else:
            i_g = v.tick_of(g5.t_s)
            if not self._inside(self._errors(v, i_g, targets)):
                reasons.append("guard (5) fired but the true state at that tick was outside the basin")
            if not v.anything_touches[i_g] or (i_lift is not None and i_lift < i_g):
                reasons.append("lift-off happened before guard (5)")
        if i_lift is None:
            reasons.append("the robot never left the ground")
            return reasons
        e = self._errors(v, i_lift, targets)
        m.update(liftoff_t_s=float(v.t[i_lift]), liftoff_err_phi_rad=e[0], liftoff_err_xd_mps=e[1],
                 liftoff_err_zd_mps=e[2], liftoff_in_basin=float(self._inside(e)),
                 zd_at_liftoff_mps=float(v.get("com_zd")[i_lift]))
        # Apex of the COM in the flight that follows (until anything touches again).
        i_clear = v.clear_after(i_lift)
        i_td = first(v.anything_touches, i_clear) if i_clear is not None else None
        if i_td is not None and i_td > i_lift:
            zc = v.get("com_z")
            zd_lo = float(v.get("com_zd")[i_lift])
            rise = float(zc[i_lift:i_td].max() - zc[i_lift])
            m.update(apex_rise_m=rise, apex_rise_ballistic_m=zd_lo * zd_lo / (2 * G),
                     apex_rise_target_m=targets[2] ** 2 / (2 * G))
            m["apex_rise_frac_of_target"] = rise / m["apex_rise_target_m"]
        return reasons


# -- contacts, the whole trial ----------------------------------------------------------------------


class OnlyToeTipsTouch(Criterion):
    """Over the whole trial (or segment) no robot link but the toe tips touches the ground or an
    object, and at the end only toe tips touch anything."""

    name = "only_toe_tips_touch"

    def __init__(self, surfaces: Sequence[str] = ("ground", "object")) -> None:
        """``surfaces``: which of "ground" and "object" are checked (a dismount checks the
        ground here and the object with its own criteria)."""
        self.surfaces = tuple(surfaces)

    def check(self, v: TrialView) -> list[str]:
        reasons = []
        for surface, channel in (("ground", "ground_contact_links"), ("object", "object_contact_links")):
            if surface not in self.surfaces:
                continue
            mask = v.get(channel).astype(np.int64)
            bad = np.flatnonzero(mask)
            v.metrics[f"non_tip_{surface}_contact_ticks"] = float(bad.size)
            if bad.size:
                i = int(bad[0])
                union = int(np.bitwise_or.reduce(mask[bad]))
                links = v.link_names(union)
                reasons.append(f"{', '.join(links)} touched the {surface} ({bad.size} ticks, first at "
                               f"t = {v.t[i]:.3f} s)")
                if mask[-1]:
                    reasons.append(f"at the end {', '.join(v.link_names(int(mask[-1])))} still touches the {surface}")
        return reasons


# -- landing and standing ---------------------------------------------------------------------------


def touchdown_tick(v: TrialView, after_mode: str) -> int | None:
    """The first touchdown after the real flight that follows ``after_mode``'s exit."""
    leave = v.transition(src=after_mode)
    if leave is None:
        return None
    i_lift = v.liftoff_after(v.tick_of(leave.t_s))
    i_clear = v.clear_after(i_lift)
    return first(v.anything_touches, i_clear) if i_clear is not None else None


class _AfterTakeoff(Criterion):
    """A criterion on what follows the flight after ``takeoff_mode``; subclasses choose which
    touchdown it is judged from by overriding :meth:`touchdown`."""

    no_touchdown = "no flight with every toe clear of the ground, or no touchdown after it"

    #: A trial without that touchdown fails this criterion with ``no_touchdown`` (else it passes:
    #: another criterion of the behavior names the missing touchdown).
    names_missing_touchdown = True

    def __init__(self, takeoff_mode: str = "DSG") -> None:
        self.takeoff_mode = takeoff_mode

    def touchdown(self, v: TrialView) -> int | None:
        return touchdown_tick(v, self.takeoff_mode)

    def check(self, v: TrialView) -> list[str]:
        i_td = self.touchdown(v)
        if i_td is None:
            return [self.no_touchdown] if self.names_missing_touchdown else []
        return self.check_from(v, i_td)

    def check_from(self, v: TrialView, i_td: int) -> list[str]:
        """The reasons it failed, judged from the touchdown at tick ``i_td``."""
        raise NotImplementedError


class LandsUpright(_AfterTakeoff):
    """From touchdown to the end |phi| < 0.5 rad and |roll| < 0.3 rad."""

    name = "lands_upright"
    PITCH_RAD = 0.5
    ROLL_RAD = 0.3

    def check_from(self, v: TrialView, i_td: int) -> list[str]:
        v.metrics["touchdown_t_s"] = float(v.t[i_td])
        lift = v.transition(src=self.takeoff_mode)
        i_lift = v.liftoff_after(v.tick_of(lift.t_s)) if lift else None
        if i_lift is not None:
            v.metrics["flight_s"] = float(v.t[i_td] - v.t[i_lift])
        phi, roll = np.abs(v.get("phi")[i_td:]), np.abs(v.get("roll")[i_td:])
        if phi.max() >= self.PITCH_RAD or roll.max() >= self.ROLL_RAD:
            return [f"did not land upright (max |phi| {phi.max():.2f} rad, max |roll| {roll.max():.2f} rad)"]
        return []


class StillWithin(_AfterTakeoff):
    """The body is still (speed < 0.05 m/s, staying so to the end) within 2 s of touchdown."""

    name = "still_within"
    names_missing_touchdown = False  # LandsUpright names it
    SPEED_MPS = 0.05
    WITHIN_S = 2.0

    def check_from(self, v: TrialView, i_td: int) -> list[str]:
        speed = np.sqrt(v.get("xd") ** 2 + v.get("yd") ** 2 + v.get("zd") ** 2)
        moving = np.flatnonzero(speed[i_td:] >= self.SPEED_MPS)
        i_still = i_td + (int(moving[-1]) + 1 if moving.size else 0)
        if i_still >= v.n:
            return [f"still moving at the end (speed {speed[-1]:.3f} m/s)"]
        dt = float(v.t[i_still] - v.t[i_td])
        v.metrics["still_after_touchdown_s"] = dt
        v.metrics["landing_x_m"] = float(v.get("x")[-1])
        if dt > self.WITHIN_S:
            return [f"not still within {self.WITHIN_S:g} s of touchdown ({dt:.2f} s)"]
        return []


class RollUpright(Criterion):
    """|roll| < 0.3 rad over the whole trial."""

    name = "roll_upright"
    ROLL_RAD = 0.3

    def check(self, v: TrialView) -> list[str]:
        roll = np.abs(v.get("roll"))
        if roll.max() >= self.ROLL_RAD:
            return [f"the body rolled {roll.max():.2f} rad (limit {self.ROLL_RAD} rad)"]
        return []


# -- the object -------------------------------------------------------------------------------------


def object_shift(v: TrialView) -> tuple[np.ndarray, np.ndarray]:
    """Per tick: the object's horizontal displacement [m] and turn [rad] from its start."""
    ox, oy, oyaw = v.get("obj_x"), v.get("obj_y"), v.get("obj_yaw")
    shift = np.hypot(ox - ox[0], oy - oy[0])
    turn = np.abs(np.remainder(oyaw - oyaw[0] + math.pi, 2 * math.pi) - math.pi)
    return shift, turn


class ObjectUndisturbed(Criterion):
    """The object moved < 3 cm horizontally and turned < 5 deg over the whole trial."""

    name = "object_undisturbed"
    SHIFT_M = 0.03
    TURN_RAD = math.radians(5.0)

    def check(self, v: TrialView) -> list[str]:
        shift, turn = object_shift(v)
        v.metrics.update(object_shift_max_m=float(shift.max()), object_shift_final_m=float(shift[-1]),
                         object_turn_max_rad=float(turn.max()))
        out = []
        if shift.max() >= self.SHIFT_M:
            out.append(f"the object moved {shift.max() * 100:.1f} cm (limit {self.SHIFT_M * 100:.0f} cm)")
        if turn.max() >= self.TURN_RAD:
            out.append(f"the object turned {math.degrees(turn.max()):.1f} deg (limit {math.degrees(self.TURN_RAD):.0f} deg)")
        return out


# -- the leap onto a ledge (paper section 3.4) --------------------------------------------------


class ToesOnLedgeAtEnd(Criterion):
    """At the end all four toe tips touch the ledge's top: a tip contact with the object, the
    tip within [-1, +2] cm of the top's height and between the near and far edges (true toe
    positions, true object pose). ``height_m`` L1, ``length_m`` the box's length [m]."""

    name = "toes_on_ledge_at_end"
    BELOW_M = 0.01
    ABOVE_M = 0.02

    def __init__(self, height_m: float, length_m: float) -> None:
        self.height_m, self.length_m = height_m, length_m

    def check(self, v: TrialView) -> list[str]:
        ox = float(v.get("obj_x")[-1])
        bad = []
        for j, a in enumerate(C.LEG_ABBREV):
            z, x = float(v.get(f"toe_z.{a}")[-1]), float(v.get(f"toe_x.{a}")[-1]) - ox
            on_top = (self.height_m - self.BELOW_M <= z <= self.height_m + self.ABOVE_M
                      and abs(x) <= 0.5 * self.length_m)
            if not (v.tips_object[j][-1] and on_top):
                bad.append(f"{a} (z {z:.3f} m, x {x:+.3f} m from the centre)")
        if bad:
            return [f"at the end toe(s) not on the ledge's top: {', '.join(bad)}"]
        return []


class NoOverrun(Criterion):
    """Over the whole trial the body's front (front hip and front end of the base, 0.165 m ahead
    of the base origin) and every toe stay short of the ledge's far edge."""

    name = "no_overrun"
    BASE_HALF_LENGTH_M = 0.165

    def __init__(self, length_m: float) -> None:
        self.length_m = length_m

    def check(self, v: TrialView) -> list[str]:
        far = v.get("obj_x") + 0.5 * self.length_m
        nose = v.get("x") + self.BASE_HALF_LENGTH_M * np.abs(np.cos(v.get("phi")))
        toes = np.stack([v.get(f"toe_x.{a}") for a in C.LEG_ABBREV]).max(axis=0)
        ahead = np.maximum(nose, toes) - far
        v.metrics["far_edge_margin_m"] = float(-ahead.max())
        if ahead.max() >= 0.0:
            return [f"overran the ledge's far edge by {ahead.max() * 100:.1f} cm"]
        return []


class ModeSequence(Criterion):
    """The recorded modes contain ``required`` in order (other modes may come between: a landing
    mode, a declared pause). Records the sequence as metric ``mode_sequence_ok``."""

    name = "mode_sequence"

    def __init__(self, required: Sequence[str]) -> None:
        self.required = list(required)

    def thresholds(self) -> dict[str, Any]:
        return {"REQUIRED": " -> ".join(self.required)}

    def check(self, v: TrialView) -> list[str]:
        visited = [v.transitions[0].src] if v.transitions else []
        visited += [tr.dst for tr in v.transitions]
        it = iter(visited)
        missing = [m for m in self.required if m not in it]  # consumes: an in-order subsequence
        v.metrics["mode_sequence_ok"] = float(not missing)
        if missing:
            return [f"mode sequence {' -> '.join(self.required)} not recorded (visited "
                    f"{' -> '.join(visited)}; missing {', '.join(missing)})"]
        return []


def saturation_by_mode(v: TrialView, mode_names: Sequence[str], tol_nm: float = 0.01) -> dict[str, float]:
    """Per mode: the fraction of its ticks with any motor at its torque limit, from the recorded
    applied torques ``tau.*`` and the motor model's envelope at the recorded speed ``qd.*``
    (robots.minitaur.motor.torque_bounds) [-]; ``tol_nm`` [N*m] below the bound counts."""
    from robots.minitaur.motor import torque_bounds  # judge side only

    motors = [n.replace("motor_", "").replace("_joint", "") for n in C.MOTOR_NAMES]
    tau = np.stack([v.get(f"tau.{m}") for m in motors])
    qd = np.stack([v.get(f"qd.{m}") for m in motors]).astype(float)
    lo = np.empty_like(qd)
    hi = np.empty_like(qd)
    for idx in np.ndindex(qd.shape):
        lo[idx], hi[idx] = torque_bounds(float(qd[idx]))
    at_cap = ((tau >= hi - tol_nm) | (tau <= lo + tol_nm)).any(axis=0)
    mode = v.get("mode").astype(int)
    out = {}
    for i, name in enumerate(mode_names):
        sel = mode == i
        if sel.any():
            out[name] = float(at_cap[sel].mean())
    return out


def mode_durations(v: TrialView, modes: Sequence[str]) -> None:
    """Each mode's duration [s] into ``v.metrics`` as ``<mode>_s``: from its entry (the trial's
    start for the first mode, if never entered) to the entry of the next mode in ``modes``,
    where that was reached."""
    for a, b in zip(modes, modes[1:]):
        ta, tb = v.transition(dst=a), v.transition(dst=b)
        if tb is not None:
            t0 = ta.t_s if ta is not None else float(v.t[0])
            v.metrics[f"{a.lower()}_s"] = float(tb.t_s - t0)


def exit_guards(v: TrialView, modes: Sequence[str]) -> None:
    """The guard each mode of ``modes`` was first left on, into ``v.metrics`` as
    ``<mode>_exit_<guard>`` = 1."""
    for src in modes:
        tr = v.transition(src=src)
        if tr is not None:
            v.metrics[f"{src.lower()}_exit_{tr.guard}"] = 1.0


def ledge_touchdown_tick(v: TrialView, after_mode: str = "DSS") -> int | None:
    """The landing of the flight that follows ``after_mode``'s exit: the first tick anything of
    the robot touches after the COM's apex (toes leaving a ledge may brush it just after lift-off,
    and a ledge keeps them above the floor, so the floor-clearance test of :func:`touchdown_tick`
    does not tell flight from stance there)."""
    leave = v.transition(src=after_mode)
    if leave is None:
        return None
    i_lift = v.liftoff_after(v.tick_of(leave.t_s))
    if i_lift is None:
        return None
    i_apex = first(v.get("com_zd") < 0.0, i_lift)
    return first(v.anything_touches, i_apex) if i_apex is not None else None


class LedgeLandsUpright(LandsUpright):
    """:class:`LandsUpright` from the landing on the ledge (:func:`ledge_touchdown_tick`)."""

    no_touchdown = "no flight onto the ledge, or no touchdown after it"

    def touchdown(self, v: TrialView) -> int | None:
        return ledge_touchdown_tick(v, self.takeoff_mode)


class LedgeStillWithin(StillWithin):
    """:class:`StillWithin` from the landing on the ledge (:func:`ledge_touchdown_tick`)."""

    def touchdown(self, v: TrialView) -> int | None:
        return ledge_touchdown_tick(v, self.takeoff_mode)


# -- the dismount (paper section 3.3) ------------------------------------------------------------


def front_release_tick(v: TrialView, hold_s: float = 0.02) -> int | None:
    """The front toes' lift-off from the object: the first tick from which neither front toe tip
    touches the object for ``hold_s`` [s] (contacts chatter while a toe unloads)."""
    o = v.tips_object
    on = o[0] | o[2]
    n_hold = max(1, int(round(hold_s / max(float(v.t[1] - v.t[0]), 1e-6)))) if v.n > 1 else 1
    off = ~on
    run = 0
    for i in range(v.n):
        run = run + 1 if off[i] else 0
        if run >= n_hold:
            return i - n_hold + 1
    return None


def dismount_landing_tick(v: TrialView) -> int | None:
    """The landing after a dismount's flight: the first tick touching the ground after the first
    tick (after the front toes' release) with every toe 2 cm above the floor."""
    i_r = front_release_tick(v)
    i_clear = v.clear_after(i_r)
    if i_clear is None:
        return None
    on_ground = v.tips_ground.any(axis=0) | (v.get("ground_contact_links") != 0)
    return first(on_ground, i_clear)


def front_hip_height(v: TrialView) -> np.ndarray:
    """Per tick: the true front hip's height [m], z + d sin(phi)."""
    return v.get("z") + C.HIP_X_M * np.sin(v.get("phi"))


class FrontHipUnderLimit(Criterion):
    """The front hip never rises above the case's limit (L2 - 0.1 m - margin) and no robot link
    touches the object at or above its upper shelf's / seat's underside less ``SHELF_TOL_M``
    (the highest robot-object contact point, ``object_contact_z_max``). Records the peak, the
    limit and the margin (limit - peak)."""

    name = "front_hip_under_limit"
    SHELF_TOL_M = 0.01

    def __init__(self, limit_m: float, max_height_m: float) -> None:
        self.limit_m, self.max_height_m = limit_m, max_height_m

    def check(self, v: TrialView) -> list[str]:
        zf = front_hip_height(v)
        i = int(np.argmax(zf))
        peak = float(zf[i])
        v.metrics.update(front_hip_peak_m=peak, front_hip_limit_m=self.limit_m,
                         front_hip_margin_m=self.limit_m - peak)
        out = []
        if peak > self.limit_m:
            out.append(f"the front hip rose to {peak:.3f} m, above the limit {self.limit_m:.3f} m "
                       f"(t = {v.t[i]:.3f} s)")
        missing = v.engine_info.get("truth_missing", [])
        if ("object_contact_z_max" in v.traj.names() and "object_contact_z_max" not in missing
                and math.isfinite(self.max_height_m)):
            zc = v.get("object_contact_z_max").astype(float)
            high = np.flatnonzero(zc >= self.max_height_m - self.SHELF_TOL_M)
            if high.size:
                out.append(f"the robot touched the object's upper shelf/seat ({high.size} ticks, first at "
                           f"t = {v.t[int(high[0])]:.3f} s, at z {float(zc.max()):.3f} m)")
        return out


class ObjectStillOnRelease(ObjectUndisturbed):
    """:class:`ObjectUndisturbed` over the segment (< 3 cm, < 5 deg from the segment's start),
    recording the peak fore-aft force the toes put on the object while they release it (from the
    segment's start to the front toes' lift-off) [N]."""

    def check(self, v: TrialView) -> list[str]:
        out = super().check(v)
        names = v.traj.names()
        if all(f"toe_object_fx.{a}" in names for a in C.LEG_ABBREV) and \
                "tip_object_fx" not in v.engine_info.get("truth_missing", []):
            fx = sum(v.get(f"toe_object_fx.{a}").astype(float) for a in C.LEG_ABBREV)
            i_r = front_release_tick(v)
            end = v.n if i_r is None else max(i_r, 1)
            v.metrics["peak_object_force_x_N"] = float(np.abs(fx[:end]).max()) if end else 0.0
        return out


class NoObjectContactAfterRelease(Criterion):
    """From the front toes' lift-off (:func:`front_release_tick`) on, no robot link touches the
    object (toe tips included)."""

    name = "no_object_contact_after_release"

    def check(self, v: TrialView) -> list[str]:
        i_r = front_release_tick(v)
        if i_r is None:
            return ["the front toes never left the object"]
        v.metrics["release_t_s"] = float(v.t[i_r])
        touch = v.tips_object.any(axis=0) | (v.get("object_contact_links") != 0)
        bad = np.flatnonzero(touch[i_r:])
        if bad.size:
            i = i_r + int(bad[0])
            links = v.link_names(int(np.bitwise_or.reduce(v.get("object_contact_links").astype(np.int64)[i_r:])))
            tips = [a for j, a in enumerate(C.LEG_ABBREV) if v.tips_object[j][i_r:].any()]
            what = ", ".join([f"{a} toe tip" for a in tips] + links)
            return [f"after the front toes' lift-off the robot touched the object ({what}; {bad.size} ticks, "
                    f"first at t = {v.t[i]:.3f} s)"]
        return []


class EndsBehindObject(Criterion):
    """At the end all four toe tips touch the ground and the robot's front (toes, front hip and
    the base's nose, 0.165 m ahead of its centre) is behind the object's near outer face
    (``near_outer_x_m``, object frame) by more than ``MARGIN_M``. Records the clearance [m]."""

    name = "ends_behind_object"
    MARGIN_M = 0.0
    NOSE_M = 0.165

    def __init__(self, near_outer_x_m: float) -> None:
        self.near_outer_x_m = near_outer_x_m

    def check(self, v: TrialView) -> list[str]:
        out = []
        off = [a for j, a in enumerate(C.LEG_ABBREV) if not v.tips_ground[j][-1]]
        if off:
            out.append(f"at the end the toe(s) {', '.join(off)} are not on the ground")
        x, phi = float(v.get("x")[-1]), float(v.get("phi")[-1])
        front = max([float(v.get(f"toe_x.{a}")[-1]) for a in C.LEG_ABBREV]
                    + [x + max(C.HIP_X_M, self.NOSE_M) * math.cos(phi)])
        face = float(v.get("obj_x")[-1]) + self.near_outer_x_m
        v.metrics["end_clearance_m"] = face - front
        if front >= face - self.MARGIN_M:
            out.append(f"the robot does not end behind the object's near face ({(front - face) * 100:.1f} cm past it)")
        return out


class DismountLandsUpright(LandsUpright):
    """:class:`LandsUpright` from the dismount's landing (:func:`dismount_landing_tick`)."""

    no_touchdown = "no flight clear of the ground after the release, or no landing after it"

    def __init__(self) -> None:
        super().__init__("SSG")

    def touchdown(self, v: TrialView) -> int | None:
        return dismount_landing_tick(v)


class DismountStillWithin(StillWithin):
    """:class:`StillWithin` from the dismount's landing."""

    def __init__(self) -> None:
        super().__init__("SSG")

    def touchdown(self, v: TrialView) -> int | None:
        return dismount_landing_tick(v)


# -- pushing the held object (rearrangement) -------------------------------------------------------


def along_heading(v: TrialView) -> tuple[np.ndarray, np.ndarray, float]:
    """Per tick: the object's displacement from the segment's start along the robot's heading at
    that start (the body's true yaw) and across it [m]; and that heading [rad]."""
    h = float(v.get("yaw")[0])
    dx, dy = v.get("obj_x") - v.get("obj_x")[0], v.get("obj_y") - v.get("obj_y")[0]
    c, s = math.cos(h), math.sin(h)
    return c * dx + s * dy, -s * dx + c * dy, h


class ObjectPushedTo(Criterion):
    """The object ends ``goal_m`` [m] along the robot's heading from where it was at the start,
    within ``ALONG_TOL_M``; it never drifts more than ``LATERAL_M`` across the heading nor turns
    more than ``TURN_RAD``. Records the displacement, its error (actual - goal), the drift and
    the turn."""

    name = "object_pushed_to"
    ALONG_TOL_M = 0.05
    LATERAL_M = 0.05
    TURN_RAD = math.radians(10.0)

    def __init__(self, goal_m: float) -> None:
        self.goal_m = goal_m

    def check(self, v: TrialView) -> list[str]:
        along, across, _ = along_heading(v)
        _, turn = object_shift(v)
        err = float(along[-1] - self.goal_m)
        v.metrics.update(push_goal_m=self.goal_m, push_along_m=float(along[-1]), push_err_m=err,
                         push_abs_err_m=abs(err), push_lateral_max_m=float(np.abs(across).max()),
                         push_turn_max_deg=math.degrees(float(turn.max())))
        out = []
        if abs(err) > self.ALONG_TOL_M:
            out.append(f"the object moved {along[-1]:+.3f} m along the heading, {err * 100:+.1f} cm from the "
                       f"goal {self.goal_m:+.3f} m (tolerance {self.ALONG_TOL_M * 100:.0f} cm)")
        if np.abs(across).max() > self.LATERAL_M:
            out.append(f"the object drifted {np.abs(across).max() * 100:.1f} cm across the heading "
                       f"(limit {self.LATERAL_M * 100:.0f} cm)")
        if turn.max() > self.TURN_RAD:
            out.append(f"the object turned {math.degrees(turn.max()):.1f} deg (limit "
                       f"{math.degrees(self.TURN_RAD):.0f} deg)")
        return out


class ObjectOnWheels(Criterion):
    """The object stays on all its wheels: its height never departs more than ``HEIGHT_M`` from
    the segment's start (a lifted wheel tilts it and moves its centre up or down)."""

    name = "object_on_wheels"
    HEIGHT_M = 0.01

    def check(self, v: TrialView) -> list[str]:
        dz = np.abs(v.get("obj_z").astype(float) - float(v.get("obj_z")[0]))
        v.metrics["object_dz_max_m"] = float(dz.max())
        if dz.max() > self.HEIGHT_M:
            i = int(np.argmax(dz))
            return [f"the object tilted off its wheels (its height changed {dz.max() * 100:.1f} cm, "
                    f"t = {v.t[i]:.3f} s)"]
        return []


class ToesInCageThroughout(Criterion):
    """Every tick both front toes are inside the object's cage region (``inside(toe, pose)``,
    true toe positions and object pose) and each tip touches the object on at least
    ``CONTACT_FRAC`` of the ticks (contacts chatter while the toes slide with the object)."""

    name = "toes_in_cage_throughout"
    CONTACT_FRAC = 0.9

    def __init__(self, inside: Callable[[tuple[float, float, float], tuple[float, float, float, float]], bool]) -> None:
        self.inside = inside

    def check(self, v: TrialView) -> list[str]:
        pose = np.stack([v.get(k).astype(float) for k in ("obj_x", "obj_y", "obj_z", "obj_yaw")], axis=1)
        out = []
        for j, a in ((0, "FL"), (2, "FR")):
            toes = np.stack([v.get(f"toe_{c}.{a}").astype(float) for c in "xyz"], axis=1)
            out_ticks = [i for i in range(v.n) if not self.inside(tuple(toes[i]), tuple(pose[i]))]
            frac = float(v.tips_object[j].mean()) if v.n else 0.0
            v.metrics[f"cage_out_ticks.{a}"] = float(len(out_ticks))
            v.metrics[f"object_contact_frac.{a}"] = frac
            if out_ticks:
                out.append(f"the {a} toe left the object's cage ({len(out_ticks)} ticks, first at "
                           f"t = {v.t[out_ticks[0]]:.3f} s)")
            if frac < self.CONTACT_FRAC:
                out.append(f"the {a} toe tip touched the object only {frac * 100:.0f} % of the time")
        return out


class UprightThroughout(Criterion):
    """|pitch| < ``PITCH_RAD`` and |roll| < ``ROLL_RAD`` over the whole segment."""

    name = "upright_throughout"
    PITCH_RAD = 0.5
    ROLL_RAD = 0.3

    def check(self, v: TrialView) -> list[str]:
        phi, roll = np.abs(v.get("phi")), np.abs(v.get("roll"))
        v.metrics.update(pitch_max_rad=float(phi.max()), roll_max_rad=float(roll.max()))
        if phi.max() >= self.PITCH_RAD or roll.max() >= self.ROLL_RAD:
            return [f"the body was not upright (max |phi| {phi.max():.2f} rad, max |roll| {roll.max():.2f} rad)"]
        return []


def peak_torque_frac(traj: Any) -> float:
    """The largest |applied torque| of any motor over a record, as a fraction of the motor's cap [-]."""
    taus = np.stack([traj.get(n) for n in traj.names() if n.startswith("tau.")]).astype(float)
    return float(np.abs(taus).max() / MAX_TORQUE_NM)


def motor_work(v: TrialView) -> float:
    """The motors' mechanical work over the record, sum of |tau * qd| dt [J] (recorded applied
    torques and joint speeds; work the motors absorb counts too: it is paid for in current)."""
    motors = [n.replace("motor_", "").replace("_joint", "") for n in C.MOTOR_NAMES]
    if v.n < 2:
        return 0.0
    p = sum(np.abs(v.get(f"tau.{m}").astype(float) * v.get(f"qd.{m}").astype(float)) for m in motors)
    return float(np.sum(p[:-1] * np.diff(v.t)))
