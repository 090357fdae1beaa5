"""The stance/landing P-D template and the leg-holding templates every graph uses.

:class:`StancePD` is the one P-D law on the body in stance (crouch, landing, standing, the
squeeze): F_z = m (g + k_z (z* - z) - d_z zd), F_x = m (k_x (x* - x) - d_x xd) (or pure damping
when there is no x target), M = I_yy (k_phi (phi* - phi) - d_phi phid), handed to the QP for
the pairs in stance. :class:`StanceVelPD` servoes the fore-aft *velocity* instead (the leap's DSS0 crouch);
:func:`pitch_moment` is the pitch law both share. :class:`HoldPosture` holds legs at (r, world
angle); :class:`ReleaseLegs` commands no torque.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Optional

from controllers.commands import RELEASE, Command, Posture, Stance
from controllers.hybrid import Tick
from robots.minitaur import constants as C

G = C.GRAVITY_MPS2
Target = Callable[[Tick], Optional[float]]


@dataclasses.dataclass(frozen=True)
class StanceGains:
    """Height [1/s^2, 1/s], fore-aft [1/s^2, 1/s] and pitch [1/s^2, 1/s] P-D gains."""

    kz: float = 100.0
    dz: float = 16.0
    kx: float = 0.0
    dx: float = 8.0
    kphi: float = 400.0
    dphi: float = 40.0


def stance_wrench(s, gains: StanceGains, z_t: float, phi_t: float, x_t: float | None,
                  mass_kg: float = C.MASS_KG, inertia_kgm2: float = C.PITCH_INERTIA_KGM2) -> tuple[float, float, float]:
    """The P-D wrench (F_x [N], F_z >= 0 [N], M [N*m]) on sagittal state ``s`` toward (x*, z*, phi*)."""
    fz = mass_kg * (G + gains.kz * (z_t - s.z) - gains.dz * s.zd)
    if x_t is None:
        fx = mass_kg * (-gains.dx * s.xd)
    else:
        fx = mass_kg * (gains.kx * (x_t - s.x) - gains.dx * s.xd)
    return fx, max(fz, 0.0), pitch_moment(s, gains.kphi, gains.dphi, phi_t, inertia_kgm2)


def pitch_moment(s, kphi: float, dphi: float, phi_t: float, inertia_kgm2: float = C.PITCH_INERTIA_KGM2) -> float:
    """The pitch P-D law every stance template uses: M = I_yy (k_phi (phi* - phi) - d_phi phid)
    [N*m], gains in [1/s^2] and [1/s], on sagittal state ``s``."""
    return inertia_kgm2 * (kphi * (phi_t - s.phi) - dphi * s.phid)


class StancePD:
    """Stance P-D toward targets chosen per tick (or on mode entry) for the pairs in stance.

    z, phi, x: callables of the tick returning the target (x may return None: damping only);
    pairs: "both" (the mode's contact label says both pairs stand), or "landed" (each pair once
    it has touched down since the mode began); mu, f_min, yaw_pairs: as controllers.commands.Stance."""

    name = "stance_pd"

    def __init__(self, gains: StanceGains, z: Target, phi: Target, x: Target = lambda k: None,
                 pairs: str = "both", mu=None, f_min: Callable[[Tick], object] | object = None,
                 yaw_pairs: tuple[bool, bool] = (True, True), on_reset: Callable[[Tick], None] | None = None) -> None:
        if pairs not in ("both", "landed"):
            raise ValueError("pairs is 'both' or 'landed'")
        self.gains, self.z, self.phi, self.x = gains, z, phi, x
        self.pairs, self.mu, self.f_min, self.yaw_pairs = pairs, mu, f_min, yaw_pairs
        self.on_reset = on_reset
        # Resolved once, not per tick: which pairs stand, and whether f_min is a target.
        self._both = pairs == "both"
        self._f_min_of = f_min if callable(f_min) else None

    def reset(self, k: Tick) -> None:
        if self.on_reset is not None:
            self.on_reset(k)

    def command(self, k: Tick) -> Command:
        w = stance_wrench(k.s, self.gains, self.z(k), self.phi(k), self.x(k))
        if self._both:
            front = rear = True
        else:
            front, rear = k.landed
        f_min = self.f_min if self._f_min_of is None else self._f_min_of(k)
        if not (front or rear):
            return Command()
        return Command(Stance(w, front, rear, self.mu, f_min, self.yaw_pairs))


class HoldPosture:
    """Hold ``legs`` at (r [m], world angle [rad]); with ``unless_landed`` a pair that has touched
    down since the mode began is left to the stance template."""

    name = "hold_posture"

    def __init__(self, legs: tuple[int, ...], r_m: float, theta_a_rad: float, unless_landed: bool = False) -> None:
        self.legs, self.posture, self.unless_landed = legs, Posture(r_m, theta_a_rad), unless_landed

    def command(self, k: Tick) -> Command:
        out = {}
        for li in self.legs:
            if self.unless_landed and k.landed[0 if C.LEG_IS_FRONT[li] else 1]:
                continue
            out[li] = self.posture
        return Command(legs=out)


class ReleaseLegs:
    """No torque on ``legs`` (after guard (5) the toes stay down a few ms: moving the legs to a
    flight posture then would brake the body)."""

    name = "release"

    def __init__(self, legs: tuple[int, ...] = (0, 1, 2, 3)) -> None:
        self.legs = legs

    def command(self, k: Tick) -> Command:
        return Command(legs={li: RELEASE for li in self.legs})


class StanceVelPD:
    """Both pairs in stance: F_z = m (g + k_z (z* - z) - d_z zd), F_x = m k_x (xd* - xd),
    M = I_yy (k_phi (phi* - phi) - d_phi phid); targets are callables of the tick (chosen on
    entry by ``on_reset``) [m, m/s, rad]."""

    name = "stance_vel_pd"

    def __init__(self, z: Callable[[Tick], float], xd: Callable[[Tick], float], phi: Callable[[Tick], float],
                 kz: float = 200.0, dz: float = 25.0, kx: float = 10.0, kphi: float = 900.0, dphi: float = 60.0,
                 mu: float | tuple[float, float] | None = None,
                 on_reset: Callable[[Tick], None] | None = None) -> None:
        self.z, self.xd, self.phi = z, xd, phi
        self.kz, self.dz, self.kx, self.kphi, self.dphi = kz, dz, kx, kphi, dphi
        self.mu, self.on_reset = mu, on_reset

    def reset(self, k: Tick) -> None:
        if self.on_reset is not None:
            self.on_reset(k)

    def command(self, k: Tick) -> Command:
        s = k.s
        fz = C.MASS_KG * (G + self.kz * (self.z(k) - s.z) - self.dz * s.zd)
        fx = C.MASS_KG * self.kx * (self.xd(k) - s.com_xd)
        m = pitch_moment(s, self.kphi, self.dphi, self.phi(k))
        return Command(stance=Stance((fx, max(fz, 0.0), m), True, True, self.mu))
