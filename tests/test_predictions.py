"""Layer 1: the reset-map predictions (eqs. 6-7, 14, 17) on hand-made states."""

from __future__ import annotations

import math

import pytest

from controllers.hybrid import Tick
from controllers.predictions import (
    RearLandingEq14, TouchdownEq17, TouchdownEq67, fall_time, rear_landing_x, rear_landing_x_eq14, touchdown_times,
)
from robots.minitaur import constants as C
from robots.sagittal import SagittalState

G = C.GRAVITY_MPS2


def test_fall_time_is_the_ballistic_time_to_the_surface() -> None:
    # Toe 0.1 m above the floor, rising at 1 m/s: z(t) = 0.1 + t - g t^2 / 2 = 0.
    t = fall_time(1.0, 0.3, 0.2, 0.0, 0.0)
    assert 0.1 + t - 0.5 * G * t * t == pytest.approx(0.0, abs=1e-12)
    # A leaning leg reaches less far down: later touchdown.
    assert fall_time(1.0, 0.3, 0.2, 0.5) > t
    # Eq. 7's front term lands on L1.
    tr, tf = touchdown_times(1.0, 0.3, 0.3, 0.2, 0.0, 0.2, 0.0, 0.05)
    assert tr == pytest.approx(t) and tf < tr


def test_eq67_predicts_each_hip_and_the_first_touchdown() -> None:
    s = SagittalState(x=0.0, z=0.3, phi=0.0, com_xd=0.65, com_zd=1.5)
    k = Tick(s=s, t=1.0)
    recs = {r.quantity: r for r in TouchdownEq67(lambda k: (0.2, 0.0, 0.2, 0.0), 0.0).predict(k)}
    t_r = fall_time(1.5, 0.3, 0.2, 0.0)
    assert recs["touchdown_x_rear_hip"].predicted == pytest.approx(-C.HIP_X_M + 0.65 * t_r)
    assert recs["touchdown_t"].predicted == pytest.approx(1.0 + t_r)
    assert all(r.actual is None and r.name == "R_DSG_DSS" for r in recs.values())


def test_eq14_as_printed_ignores_the_rise_and_the_kept_form_does_not() -> None:
    printed = rear_landing_x_eq14(0.5, 0.25, 0.2, 0.0)
    assert printed == pytest.approx(0.5 * math.sqrt(2 / G * 0.05))
    kept = rear_landing_x(0.0, 0.5, 1.0, 0.25, 0.2, 0.0)
    assert kept == pytest.approx(0.5 * fall_time(1.0, 0.25, 0.2, 0.0))
    assert kept > printed  # rising at 1 m/s the flight is longer
    k = Tick(s=SagittalState(x=0.3, z=0.25, com_xd=-0.5, com_zd=1.0), t=0.0)
    recs = {r.quantity: r.predicted for r in RearLandingEq14(lambda k: (0.2, -0.3)).predict(k)}
    assert recs["rear_toe_landing_x"] < recs["rear_toe_landing_x_eq14"]  # moving backward for longer


def test_eq17_lands_on_the_ledge() -> None:
    k = Tick(s=SagittalState(x=0.0, z=0.45, phi=0.2, com_zd=1.8), t=2.0)
    recs = {r.quantity: r.predicted for r in TouchdownEq17(lambda k: (0.2, 0.0, 0.2, 0.0), 0.22).predict(k)}
    zf = 0.45 + C.HIP_X_M * math.sin(0.2)
    assert recs["touchdown_t_front"] == pytest.approx(2.0 + fall_time(1.8, zf, 0.2, 0.0, 0.22))
    assert recs["touchdown_t_front"] > recs["touchdown_t_rear"]  # the nose-up front hip falls farther
