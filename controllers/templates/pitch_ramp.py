"""The floating-torso template (eq. 4) with its pitch target moving at a constant rate: the
leap's DSG (phi* ramping up from a fixed value some time into the mode, so that both pairs land
together after the first flight) and DSS (phi* from the pitch at its onset, ramping nose-down,
so that the body flies the second flight pitching down and lands flatter). The second leap's
parameters (``dss_*``, the leap's name for the mode) are declared here in
:class:`PitchStableLeapParams`.
"""

from __future__ import annotations

import dataclasses

from controllers.hybrid import Tick
from controllers.params import param
from controllers.templates.floating_torso import FloatingTorso, FTGains


class PitchRampFT(FloatingTorso):
    """FT toward (phi*, xd_mps, zdd_mps2) [rad, m/s, m/s^2]: phi* is ``phi_rad`` (with
    ``from_entry``: the pitch at the mode's entry plus ``phi_rad``) and from ``start_s`` into the
    mode moves at ``rate_radps`` (``start_s`` None: it stays). :attr:`phi_now` is the phi* of the
    latest tick (what guard (5) and the criteria judge the basin with). ``mu``, ``kz`` and
    ``fx_cone``: :class:`FloatingTorso`'s."""

    def __init__(self, phi_rad: float, xd_mps: float, zdd_mps2: float, gains: FTGains, rate_radps: float = 0.0,
                 start_s: float | None = 0.0, from_entry: bool = False, mu=None, kz: float = 0.0,
                 fx_cone: float | None = None) -> None:
        super().__init__(self._targets, gains, mu=mu, kz=kz, fx_cone=fx_cone)
        self.phi_rad, self.xd_mps, self.zdd_mps2 = phi_rad, xd_mps, zdd_mps2
        self.rate_radps, self.start_s, self.from_entry = rate_radps, start_s, from_entry
        self.phi_start = self.phi_now = phi_rad

    def reset(self, k: Tick) -> None:
        self.phi_start = self.phi_now = k.s.phi + self.phi_rad if self.from_entry else self.phi_rad

    def phi_at(self, t_mode_s: float, entry_phi_rad: float = 0.0) -> float:
        """phi* [rad] ``t_mode_s`` into the mode, entered at pitch ``entry_phi_rad`` (with ``from_entry``)."""
        phi = entry_phi_rad + self.phi_rad if self.from_entry else self.phi_rad
        if self.start_s is None:
            return phi
        return phi + self.rate_radps * max(0.0, t_mode_s - self.start_s)

    def _targets(self, k: Tick) -> tuple[float, float, float]:
        phi = self.phi_start
        if self.start_s is not None:
            phi += self.rate_radps * max(0.0, k.t_mode - self.start_s)
        self.phi_now = phi
        return phi, self.xd_mps, self.zdd_mps2


@dataclasses.dataclass
class PitchStableLeapParams:
    """The pitch-stable double-stance leap (the leap's DSS, eq. 17's hand-over): a
    :class:`PitchRampFT` from the onset pitch, and where it ends."""

    dss_phi_offset_rad: float = param(-0.2, "targets", "phi* = phi at DSS onset + this (paper -0.2) [rad]")
    dss_pitch_rate_radps: float = param(0.0, "targets", "phi* moves at this rate through DSS (< 0: nose-down) [rad/s]")
    dss_xd_target_mps: float = param(0.9, "targets")
    dss_zd_target_mps: float = param(1.8, "targets")
    dss_zdd_target_mps2: float = param(16.0, "targets")
    dss_stroke_m: float = param(0.28, "settings")
    dss_timeout_s: float = param(0.4, "settings")

    def pitch_stable_leap(self, gains: FTGains, mu=None) -> PitchRampFT:
        """DSS's FT: phi* from the onset pitch, ramping at ``dss_pitch_rate_radps``; ``mu`` one or (front, rear)."""
        return PitchRampFT(self.dss_phi_offset_rad, self.dss_xd_target_mps, self.dss_zdd_target_mps2, gains,
                           self.dss_pitch_rate_radps, from_entry=True, mu=mu)


__all__ = ["PitchRampFT", "PitchStableLeapParams"]
