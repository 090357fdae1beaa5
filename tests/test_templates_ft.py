"""Layer 1: the floating-torso template (eq. 1 with eq. 4's signs) and guard (5)'s margin."""

from __future__ import annotations

import pytest

from controllers.guards import basin_margin
from controllers.templates.floating_torso import FTGains, ft_pitch_dynamics, ft_wrench
from robots.minitaur.constants import GRAVITY_MPS2, MASS_KG


def test_at_the_target_only_gravity_and_the_constant_acceleration_remain() -> None:
    fx, fz, m = ft_wrench(0.2, 0.0, 0.65, 0.2, 0.65, 13.0, FTGains())
    assert fx == 0.0 and m == 0.0
    assert fz == pytest.approx(MASS_KG * (GRAVITY_MPS2 + 13.0))


def test_pitch_and_velocity_errors_shrink_in_closed_loop() -> None:
    g = FTGains()
    phi, phid, xd, dt = 0.0, 0.0, 0.0, 1e-4
    for _ in range(int(0.1 / dt)):  # 100 ms, about a DSG stance
        phidd = ft_pitch_dynamics(phi, phid, 0.2, g.kp_phi, g.kd_phi)
        fx, _, _ = ft_wrench(phi, phid, xd, 0.2, 0.65, 13.0, g)
        phid += phidd * dt
        phi += phid * dt
        xd += fx / MASS_KG * dt
    assert abs(0.2 - phi) < 0.01 and abs(phid) < 0.5
    assert abs(0.65 - xd) < 0.02  # e^{-60 * 0.1}: ~0.2 % left


def test_basin_margin_is_positive_only_inside_every_band() -> None:
    args = (0.2, 0.65, 1.5, 0.05, 0.1, 0.1)
    assert basin_margin(0.2, 0.65, 1.5, *args) == pytest.approx(0.05)
    assert basin_margin(0.2, 0.65, 1.41, *args) > 0
    assert basin_margin(0.2, 0.65, 1.39, *args) < 0
    assert basin_margin(0.26, 0.65, 1.5, *args) < 0
    assert basin_margin(0.2, 0.5, 1.5, *args) < 0
