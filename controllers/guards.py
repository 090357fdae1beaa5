"""The guards library: named, signed margins of the tick's state (G of section 3.1).

A guard's :meth:`Guard.margin` is a real number, > 0 inside the guard set; the edge fires when
it has been > 0 for ``debounce`` consecutive ticks. Whatever a guard remembers (debounce count,
arming, the time a condition started holding) lives in the guard and is cleared by
:meth:`Guard.reset` when its mode is entered. Guards read only the controller's view (the
observation and the sagittal state in :class:`controllers.hybrid.Tick`), never ground truth.

The paper's guards: :class:`Basin` (eq. 5), :class:`HipHeight` (eq. 12), :class:`Apex`
(eq. 13), :class:`Energy` (eq. 15), :class:`PastX` (eq. 16); and the plumbing every graph
needs: :class:`Timeout`, :class:`Touchdown`, :class:`Liftoff`, :class:`HeldStill`,
:class:`StrokeEnd`.
"""

from __future__ import annotations

import math
from typing import Callable

from controllers.hybrid import Tick
from controllers.records import BASIN_STATE_KEYS
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2


def basin_margin(
    phi: float, xd: float, zd: float, phi_t: float, xd_t: float, zd_t: float,
    eps_phi: float, eps_x: float, eps_z: float,
) -> float:
    """Signed margin of guard (5): > 0 inside the task-target basin (every error within eps)."""
    return min(eps_phi - abs(phi_t - phi), eps_x - abs(xd_t - xd), eps_z - abs(zd_t - zd))


class Guard:
    """Base: a name, a margin, optional debounce (ticks the margin must stay > 0)."""

    name = "guard"

    def __init__(self, debounce: int = 1) -> None:
        if debounce < 1:
            raise ValueError("debounce must be at least one tick")
        self.debounce = debounce
        self._count = 0

    def margin(self, k: Tick) -> float:
        raise NotImplementedError

    def reset(self, k: Tick) -> None:
        """Clear the guard's memory on entry to its mode."""
        self._count = 0

    def fires(self, k: Tick) -> bool:
        if self.debounce == 1:  # the common case, on the 1 kHz path
            return self.margin(k) > 0.0
        if self.margin(k) > 0.0:
            self._count += 1
        else:
            self._count = 0
        return self._count >= self.debounce

    def record(self, k: Tick) -> dict[str, float]:
        """What this guard decides with that the record cannot rebuild (targets chosen per
        trial or per tick), as named scalars; recorded with every transition out of its mode,
        whichever guard fired, so that a criterion judges from the record alone."""
        return {}

    def named(self, name: str) -> "Guard":
        """The same guard under another edge name (e.g. "G_DSG_A" for eq. 5 out of DSG)."""
        self.name = name
        return self


class Basin(Guard):
    """Eq. 5: |phi* - phi| < eps_phi, |xd* - xd| < eps_x, |zd* - zd| < eps_z, on the COM velocity
    (the templates' state) and the body pitch.

    ``aim_zd_mps``: besides being in the basin, zd must have reached zd* + aim. Eq. 5 fires as soon
    as the state enters the basin, i.e. at its edge (zd* - eps_z on a rising zd); the toes then stay
    down a few ms with the legs released and zd falls with gravity, so lift-off lands outside the
    basin. Firing at the target's centre (aim 0) hands the body over inside it. ``targets`` returns
    (phi*, xd*, zd*) [rad, m/s, m/s] at the tick (fixed targets, or ones chosen on mode entry)."""

    name = "G_basin"

    def __init__(self, targets: Callable[[Tick], tuple[float, float, float]], eps_phi: float, eps_x: float,
                 eps_z: float, aim_zd_mps: float | None = None, debounce: int = 1) -> None:
        super().__init__(debounce)
        self.targets = targets
        self.eps = (eps_phi, eps_x, eps_z)
        self.aim_zd_mps = aim_zd_mps

    def margin(self, k: Tick) -> float:
        s = k.s
        phi_t, xd_t, zd_t = self.targets(k)
        xd, zd = s.com_xd, s.com_zd
        m = basin_margin(s.phi, xd, zd, phi_t, xd_t, zd_t, *self.eps)
        if self.aim_zd_mps is not None:
            m = min(m, zd - (zd_t + self.aim_zd_mps))
        return m

    def record(self, k: Tick) -> dict[str, float]:
        """The basin's centre at the crossing: (phi*, xd*, zd*) as ``BASIN_STATE_KEYS``."""
        return dict(zip(BASIN_STATE_KEYS, (float(v) for v in self.targets(k))))


class Timeout(Guard):
    """Fires ``seconds`` after entering the mode."""

    name = "timeout"

    def __init__(self, seconds: float, name: str = "timeout") -> None:
        super().__init__()
        self.seconds = seconds
        self.name = name

    def margin(self, k: Tick) -> float:
        return k.t_mode - self.seconds


def _cleared(k: Tick, height_m: float) -> bool:
    """No toe touches anything and every toe is ``height_m`` above the floor."""
    tp, c = k.o.toe_pos, k.o.toe_contact
    return (not (c[0] or c[1] or c[2] or c[3]) and tp[0][2] > height_m and tp[1][2] > height_m
            and tp[2][2] > height_m and tp[3][2] > height_m)


class Cleared(Guard):
    """A real lift-off: nothing touches and every toe is ``height_m`` up (not skimming the floor)."""

    name = "cleared"

    def __init__(self, height_m: float = 0.02) -> None:
        super().__init__()
        self.height_m = height_m

    def margin(self, k: Tick) -> float:
        return 1.0 if _cleared(k, self.height_m) else -1.0


def _pair_contact(k: Tick) -> tuple[bool, bool]:
    c = k.o.toe_contact
    return (c[0] or c[2]), (c[1] or c[3])


class Touchdown(Guard):
    """A pair touches down: ``which`` is "front", "rear", "both" (both pairs this tick) or "any".

    ``armed_clear_m``: the guard is armed only once every toe has been this high above the floor
    (a real flight, not the toes skimming the ground after lift-off); None: armed at once."""

    name = "touchdown"

    def __init__(self, which: str, armed_clear_m: float | None = 0.02, name: str | None = None) -> None:
        super().__init__()
        if which not in ("front", "rear", "both", "any"):
            raise ValueError(f"touchdown of {which!r}: use front, rear, both or any")
        self.which = which
        self.armed_clear_m = armed_clear_m
        self.name = name or f"{which}_touchdown"
        self._armed = armed_clear_m is None

    def reset(self, k: Tick) -> None:
        super().reset(k)
        self._armed = self.armed_clear_m is None

    def margin(self, k: Tick) -> float:
        if not self._armed:
            self._armed = _cleared(k, self.armed_clear_m)
            return -1.0
        f, r = _pair_contact(k)
        hit = {"front": f, "rear": r, "both": f and r, "any": f or r}[self.which]
        return 1.0 if hit else -1.0

    @property
    def armed(self) -> bool:
        return self._armed


class Liftoff(Guard):
    """No toe of ``legs`` (default: all four) touches anything, at least ``after_s`` after
    entering the mode, for ``debounce`` ticks in a row (e.g. the front toes leaving an object)."""

    name = "liftoff"

    def __init__(self, after_s: float = 0.0, name: str = "liftoff", legs: tuple[int, ...] = (0, 1, 2, 3),
                 debounce: int = 1) -> None:
        super().__init__(debounce)
        self.after_s = after_s
        self.name = name
        self.legs = legs

    def margin(self, k: Tick) -> float:
        c = k.o.toe_contact
        if any(c[li] for li in self.legs) or k.t_mode < self.after_s:
            return -1.0
        return 1.0


class ToesBeyond(Guard):
    """Every toe of ``legs`` is past ``bound(k)`` [m] along world ``axis`` (0: x, 2: z):
    ``direction`` +1, the least coordinate above it; -1, the greatest below it. E.g. the front
    toes risen above a rim, or led back behind an object's face."""

    name = "toes_beyond"

    def __init__(self, legs: tuple[int, ...], axis: int, bound: Callable[[Tick], float], direction: int = 1,
                 name: str = "toes_beyond") -> None:
        super().__init__()
        if direction not in (1, -1):
            raise ValueError("direction is +1 or -1")
        self.legs, self.axis, self.bound, self.direction, self.name = legs, axis, bound, direction, name

    def margin(self, k: Tick) -> float:
        tp = k.o.toe_pos
        if self.direction > 0:
            return min(tp[li][self.axis] for li in self.legs) - self.bound(k)
        return self.bound(k) - max(tp[li][self.axis] for li in self.legs)


class HeldStill(Guard):
    """The body has been still (speed < ``speed_mps``) with the given legs in contact for
    ``seconds``; the margin is the time held beyond that [s].

    ``filter_s`` > 0: the observed body velocity is low-passed first (first order, that time
    constant [s]), so that sensor noise on the estimate does not keep a still body "moving"
    (1 cm/s of noise on each component exceeds 3 cm/s within a second); 0 reads it raw."""

    name = "held_still"

    def __init__(self, seconds: float, speed_mps: float, legs: tuple[int, ...] = (0, 1, 2, 3),
                 pairs: bool = False, name: str = "held_still", filter_s: float = 0.0) -> None:
        super().__init__()
        self.seconds, self.speed_mps, self.legs, self.pairs = seconds, speed_mps, legs, pairs
        self.name, self.filter_s = name, filter_s
        self._since: float | None = None
        self._v: tuple[float, float, float] | None = None  # the filtered velocity [m/s]
        self._t = 0.0

    def reset(self, k: Tick) -> None:
        super().reset(k)
        self._since = None
        self._v = None

    def _speed(self, k: Tick) -> float:
        o = k.o
        if self.filter_s <= 0.0:
            return math.sqrt(o.xd * o.xd + o.yd * o.yd + o.zd * o.zd)
        if self._v is None:
            self._v = (o.xd, o.yd, o.zd)
        else:
            a = (k.t - self._t) / (self.filter_s + (k.t - self._t))
            vx, vy, vz = self._v
            self._v = (vx + a * (o.xd - vx), vy + a * (o.yd - vy), vz + a * (o.zd - vz))
        self._t = k.t
        vx, vy, vz = self._v
        return math.sqrt(vx * vx + vy * vy + vz * vz)

    def margin(self, k: Tick) -> float:
        o = k.o
        c = o.toe_contact
        if self.pairs:  # either toe of each pair is enough
            touching = (c[0] or c[2]) and (c[1] or c[3])
        else:
            touching = all(c[li] for li in self.legs)
        if self._speed(k) < self.speed_mps and touching:
            if self._since is None:
                self._since = k.t
            return (k.t - self._since) - self.seconds
        self._since = None
        return -1.0


class StrokeEnd(Guard):
    """A leg has reached the end of its usable stroke (r > r_max): the push cannot go on."""

    name = "stroke_end"

    def __init__(self, r_max_m: float = C.R_USABLE_MAX_M, legs: tuple[int, ...] = (0, 1, 2, 3)) -> None:
        super().__init__()
        self.r_max_m, self.legs = r_max_m, legs

    def margin(self, k: Tick) -> float:
        r = k.s.r
        return max(r[li] for li in self.legs) - self.r_max_m


class Apex(Guard):
    """Eq. 13: the front hip has reached its apex, zd_f <= 0 [m/s] (margin -zd_f)."""

    name = "G_apex"

    def margin(self, k: Tick) -> float:
        return -k.s.hip_velocity(True)[1]


class PastX(Guard):
    """Eq. 16: the front hip is past x = x_edge [m] (the ledge's edge), margin x_FH - x_edge."""

    name = "G_past_x"

    def __init__(self, x_edge: Callable[[Tick], float] | float) -> None:
        super().__init__()
        self.x_edge = x_edge if callable(x_edge) else (lambda k, v=float(x_edge): v)

    def margin(self, k: Tick) -> float:
        return k.s.hip(True)[0] - self.x_edge(k)


def hip_height_bound(z_f: float, limit_m: float, decel_mps2: float) -> float:
    """Eq. 12's bound on the front hip's rise rate [m/s]: zd_f <= sqrt(2 (limit - z_f) a).

    Eq. 12 as printed (sqrt(2 (L2 - z_f) zdd^2)) is not a velocity; its meaning, and the form
    here, is: rising at zd_f against a deceleration a = -zdd_f > 0 (eq. 11 in the next mode), the
    hip peaks at z_f + zd_f^2 / (2a), which stays below the limit iff zd_f <= sqrt(2 a (limit - z_f))."""
    return math.sqrt(2.0 * decel_mps2 * max(limit_m - z_f, 0.0))


#: What the upper shanks rise above the hip (paper section 4.2) [m].
SHANK_ABOVE_HIP_M = 0.10


def hip_limit(max_height_m: float, margin_m: float) -> float:
    """Guard (12)'s front hip limit [m] for an object of top height L2 = ``max_height_m`` [m]:
    L2 less what the upper shanks rise above the hip (0.1 m, section 4.2) less ``margin_m`` [m]."""
    return max_height_m - SHANK_ABOVE_HIP_M - margin_m


class HipHeight(Guard):
    """Eq. 12: leave when the front hip rises as fast as the height limit allows, margin
    zd_f - sqrt(2 a (limit - z_f)) [m/s] (``decel_mps2`` a: the front hip's deceleration in the
    next mode, from eq. 11)."""

    name = "G_hip_height"

    def __init__(self, limit_m: float, decel_mps2: float) -> None:
        super().__init__()
        if decel_mps2 <= 0.0:
            raise ValueError("the front hip's deceleration must be > 0")
        self.limit_m, self.decel_mps2 = limit_m, decel_mps2

    def margin(self, k: Tick) -> float:
        s = k.s
        z_f = s.hip(True)[1]
        return s.hip_velocity(True)[1] - hip_height_bound(z_f, self.limit_m, self.decel_mps2)


def energy_required(l1_m: float, l0_m: float, u_x_mps2: float, zdd_f_min_mps2: float) -> float:
    """Eq. 15's right-hand side [J/kg]: zdd_f L1 + (L0 / u_x) zdd_f^2, with zdd_f the lower
    bound of the front hip's vertical acceleration [m/s^2] and u_x the constant horizontal
    acceleration of the next mode [m/s^2] (energy per unit mass, as U_s is)."""
    return zdd_f_min_mps2 * l1_m + (l0_m / u_x_mps2) * zdd_f_min_mps2 ** 2


class Energy(Guard):
    """Eq. 15: U_s >= zdd_f L1 + (L0/u_x) zdd_f^2, U_s the energy per unit mass [J/kg] gained
    since entering the mode: 1/2 |v_COM|^2 + g (z_COM - z_COM at entry)."""

    name = "G_energy"

    def __init__(self, l1_m: float, l0_m: float, u_x_mps2: float, zdd_f_min_mps2: float) -> None:
        super().__init__()
        self.required = energy_required(l1_m, l0_m, u_x_mps2, zdd_f_min_mps2)
        self._z0 = 0.0

    def reset(self, k: Tick) -> None:
        super().reset(k)
        self._z0 = k.s.com_z

    def margin(self, k: Tick) -> float:
        s = k.s
        u = 0.5 * (s.com_xd ** 2 + s.com_zd ** 2) + G * (s.com_z - self._z0)
        return u - self.required


class PitchRate(Guard):
    """The body pitches nose-down faster than ``rate_radps`` (margin -phid - rate) [rad/s]."""

    name = "pitch_rate"

    def __init__(self, rate_radps: float) -> None:
        super().__init__()
        self.rate_radps = rate_radps

    def margin(self, k: Tick) -> float:
        return -k.s.phid - self.rate_radps


class All(Guard):
    """Every inner guard in its set (margin: the smallest)."""

    def __init__(self, *inner: Guard, name: str) -> None:
        super().__init__()
        self.inner = inner
        self.name = name

    def reset(self, k: Tick) -> None:
        super().reset(k)
        for g in self.inner:
            g.reset(k)

    def margin(self, k: Tick) -> float:
        return min(g.margin(k) for g in self.inner)


class NeverLeft(Guard):
    """The flight mode has lasted ``seconds`` without the robot ever clearing the ground (the
    given touchdown guard never armed)."""

    def __init__(self, touchdown: Touchdown, seconds: float, name: str = "no_liftoff") -> None:
        super().__init__()
        self.touchdown, self.seconds, self.name = touchdown, seconds, name

    def margin(self, k: Tick) -> float:
        return -1.0 if self.touchdown.armed else k.t_mode - self.seconds


class PairsLanded(Guard):
    """Both pairs have touched down since the mode began (``Tick.landed``): a landing that
    started with one pair is complete once the other is down too."""

    name = "pairs_landed"

    def __init__(self, name: str = "pairs_landed") -> None:
        super().__init__()
        self.name = name

    def margin(self, k: Tick) -> float:
        return 1.0 if (k.landed[0] and k.landed[1]) else -1.0


class PairsTouching(Guard):
    """Both pairs sense contact this tick (either toe of each pair): e.g. a double-stance push
    starts only with the front toes really on the ledge, not bounced off it."""

    name = "pairs_touching"

    def __init__(self, name: str = "pairs_touching", debounce: int = 1, all_toes: bool = False) -> None:
        super().__init__(debounce)
        self.name, self.all_toes = name, all_toes

    def margin(self, k: Tick) -> float:
        c = k.o.toe_contact
        if self.all_toes:  # every toe, not either of each pair
            return 1.0 if (c[0] and c[1] and c[2] and c[3]) else -1.0
        return 1.0 if ((c[0] or c[2]) and (c[1] or c[3])) else -1.0


class Elapsed(Guard):
    """``seconds(k)`` [s] have passed since the guard was reset (its mode's or its sub-mode's
    entry): a timeout whose length is chosen on entry (e.g. a stroke's duration plus a settle),
    or one that times a :class:`controllers.hybrid.Region`'s sub-mode rather than the mode."""

    name = "elapsed"

    def __init__(self, seconds: Callable[[Tick], float] | float, name: str = "elapsed") -> None:
        super().__init__()
        self.seconds = seconds if callable(seconds) else (lambda k, v=float(seconds): v)
        self.name = name
        self._t0 = 0.0

    def reset(self, k: Tick) -> None:
        super().reset(k)
        self._t0 = k.t

    def margin(self, k: Tick) -> float:
        return (k.t - self._t0) - self.seconds(k)


class LegTouchdown(Guard):
    """Leg ``leg``'s toe senses contact, at least ``after_s`` [s] after the guard's reset (a
    stepping toe put down; its partner is on the ground all along, so a pair's touchdown does
    not tell)."""

    name = "leg_touchdown"

    def __init__(self, leg: int, after_s: float = 0.0, name: str = "leg_touchdown") -> None:
        super().__init__()
        self.leg, self.after_s, self.name = leg, after_s, name
        self._t0 = 0.0

    def reset(self, k: Tick) -> None:
        super().reset(k)
        self._t0 = k.t

    def margin(self, k: Tick) -> float:
        if k.t - self._t0 < self.after_s:
            return -1.0
        return 1.0 if k.o.toe_contact[self.leg] else -1.0


class InPhase(Guard):
    """A :class:`controllers.hybrid.Region` (leg sub-modes composed with the body's mode) is in
    sub-mode ``phase``: e.g. a step's swing leg is down again, so the body's mode may end."""

    name = "in_phase"

    def __init__(self, region, phase: str, name: str = "in_phase") -> None:
        super().__init__()
        if phase not in region.phases:
            raise ValueError(f"region {region.name!r} has no phase {phase!r}")
        self.region, self.phase, self.name = region, phase, name

    def margin(self, k: Tick) -> float:
        return 1.0 if self.region.current == self.phase else -1.0


class Tilted(Guard):
    """The body has tipped: |roll| > ``roll_rad`` or |pitch| > ``pitch_rad`` [rad] (e.g. a push
    that lost its footing ends rather than stepping on)."""

    name = "tilted"

    def __init__(self, roll_rad: float, pitch_rad: float, name: str = "tilted") -> None:
        super().__init__()
        self.roll_rad, self.pitch_rad, self.name = roll_rad, pitch_rad, name

    def margin(self, k: Tick) -> float:
        return max(abs(k.o.roll) - self.roll_rad, abs(k.s.phi) - self.pitch_rad)
