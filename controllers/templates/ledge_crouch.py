"""A crouch on two levels: the front toes on a ledge, the rear toes on the floor (the leap's DSS0,
a departure from the paper's Fig. 5 that gives the second leap its stroke).

:class:`EqualLegCrouch` chooses its targets on entry: the pitch at which both pairs' legs are
equally long and the height at which they are ``equal_r_m`` long (:func:`equal_leg_pose`), or the
entry pitch held at a fixed height; both pairs then stand under :class:`StanceVelPD`'s law.
Its parameters (``dss0_*``, the leap's name for the mode) are declared here in
:class:`EqualLegCrouchParams`.
"""

from __future__ import annotations

import dataclasses
import math

from controllers.commands import pair_mid
from controllers.hybrid import Tick
from controllers.params import param
from controllers.templates.aim import clamp
from controllers.templates.stance import StanceVelPD
from robots.minitaur import constants as C


def equal_leg_pose(toe_pos, r_m: float) -> tuple[float, float]:
    """(pitch [rad], body height [m]) at which both pairs, their toes at ``toe_pos``, are equally
    long, ``r_m`` each: the hips level with the toes' midpoints, r_m above them (the pitch's
    sine limited to +-0.9)."""
    zf, zr = pair_mid(toe_pos, True, 2), pair_mid(toe_pos, False, 2)
    return math.asin(clamp((zf - zr) / (2.0 * C.HIP_X_M), -0.9, 0.9)), 0.5 * (zf + zr) + r_m


class EqualLegCrouch(StanceVelPD):
    """Both pairs in stance toward targets chosen on entry: with ``equal_r_m`` the
    :func:`equal_leg_pose`, else the entry pitch at height ``z_m``; the pitch target at most
    ``phi_max_rad``; the COM's fore-aft velocity toward ``xd_mps`` [m, rad, m/s]. ``mu``: the
    QP's friction bound, one or (front, rear)."""

    name = "equal_leg_crouch"

    def __init__(self, z_m: float, xd_mps: float, phi_max_rad: float, equal_r_m: float | None = None,
                 mu: float | tuple[float, float] | None = None) -> None:
        super().__init__(z=lambda k: self.z_t, xd=lambda k: xd_mps, phi=lambda k: self.phi_t, mu=mu,
                         on_reset=self._choose)
        self.z_m, self.phi_max_rad, self.equal_r_m = z_m, phi_max_rad, equal_r_m
        self.z_t = self.phi_t = 0.0

    def _choose(self, k: Tick) -> None:
        self.phi_t, self.z_t = k.s.phi, self.z_m
        if self.equal_r_m is not None:
            self.phi_t, self.z_t = equal_leg_pose(k.o.toe_pos, self.equal_r_m)
        self.phi_t = min(self.phi_t, self.phi_max_rad)


@dataclasses.dataclass
class EqualLegCrouchParams:
    """The crouch on two levels (:class:`EqualLegCrouch`, the leap's DSS0)."""

    dss0_z_m: float = param(0.22, "settings", "body height target of the DSS0 crouch [m]")
    dss0_xd_mps: float = param(0.3, "settings")
    dss0_equal_legs: bool = param(True, "settings", "DSS0 targets the pitch at which both pairs are equally long "
                                  "and the height at which they are dss0_r_m long (else: dss0_z_m, pitch held)")
    dss0_r_m: float = param(0.13, "settings", "both pairs' extension at the end of DSS0 [m]")
    dss0_phi_max_rad: float = param(1.0, "settings", "DSS0's pitch target at most this [rad]")
    dss0_s: float = param(0.1, "settings")
    dss0_touch_ticks: int = param(5, "settings", "DSS0 ends once both pairs have touched this many ticks in a row")
    dss0_timeout_s: float = param(0.3, "settings")
    dss0_mu: float | None = param(None, "gains", "DSS0's friction bound at most this (None: the case's) [-]")

    def equal_leg_crouch(self, mu: tuple[float, float]) -> EqualLegCrouch:
        """The crouch; the QP's friction bound (front, rear) ``mu``, each at most ``dss0_mu``."""
        if self.dss0_mu is not None:
            mu = (min(mu[0], self.dss0_mu), min(mu[1], self.dss0_mu))
        return EqualLegCrouch(self.dss0_z_m, self.dss0_xd_mps, self.dss0_phi_max_rad,
                              self.dss0_r_m if self.dss0_equal_legs else None, mu=mu)


__all__ = ["EqualLegCrouch", "EqualLegCrouchParams", "equal_leg_pose"]
