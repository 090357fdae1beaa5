"""Layer 1: the motor model is pybullet_envs' Minitaur motor model, saturation included."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from robots.minitaur import motor as M


def _reference_model():
    spec = importlib.util.find_spec("pybullet_envs")
    path = Path(spec.submodule_search_locations[0]) / "minitaur" / "envs" / "motor.py"
    mspec = importlib.util.spec_from_file_location("_pbenv_motor", path)
    mod = importlib.util.module_from_spec(mspec)
    mspec.loader.exec_module(mod)
    return mod.MotorModel(torque_control_enabled=True)


pytestmark = pytest.mark.filterwarnings("ignore")


def test_matches_pybullet_envs_model() -> None:
    ref = _reference_model()
    rng = np.random.default_rng(0)
    for _ in range(2000):
        pwm, w = rng.uniform(-1.3, 1.3), rng.uniform(-250, 250)
        expected = ref.convert_to_torque(np.full(8, pwm), np.zeros(8), np.zeros(8), np.full(8, w))[0][0]
        assert M.torque_from_pwm(pwm, w) == pytest.approx(expected, abs=1e-12)


def test_bounds_are_the_model_at_full_duty_cycle() -> None:
    for w in np.linspace(-400, 400, 801):
        assert M.torque_bounds(w) == (M.torque_from_pwm(-1.0, w), M.torque_from_pwm(1.0, w))


def test_saturates_at_3_5_nm_and_back_emf_cuts_torque() -> None:
    assert M.torque_from_pwm(1.0, 0.0) == pytest.approx(3.5)
    assert M.torque_from_pwm(-1.0, 0.0) == pytest.approx(-3.5)
    lo, hi = M.torque_bounds(100.0)
    assert hi < 3.5 and lo == pytest.approx(-3.5)
    assert M.torque_bounds(167.8)[1] == pytest.approx(0.0, abs=0.02)  # ~no-load speed


def test_pwm_for_torque_inverts_the_model_inside_the_envelope() -> None:
    rng = np.random.default_rng(1)
    for _ in range(1000):
        w = rng.uniform(-60, 60)
        lo, hi = M.torque_bounds(w)
        tau = rng.uniform(lo, hi)
        assert M.torque_from_pwm(M.pwm_for_torque(tau, w), w) == pytest.approx(tau, abs=1e-9)
    # Outside the envelope the motor gives its limit, never more.
    assert M.torque_from_pwm(M.pwm_for_torque(9.0, 0.0), 0.0) == pytest.approx(3.5)


def test_drive_is_pwm_for_torque_then_torque_from_pwm_exactly() -> None:
    """The per-tick loop gives bit for bit what the two functions give, saturation included."""
    import numpy as np

    from robots.minitaur import motor as M

    rng = np.random.default_rng(7)
    for _ in range(2000):
        tau = [float(v) for v in rng.normal(0.0, 2.5, 8)] + [0.0, 3.5, -3.5, 9.0]
        omega = [float(v) for v in rng.normal(0.0, 60.0, 8)] + [0.0, 170.0, -170.0, 5.0]
        pwm, out = [0.0] * 12, [0.0] * 12
        M.drive(tau, omega, pwm, out)
        for k in range(12):
            p = M.pwm_for_torque(tau[k], omega[k])
            assert pwm[k] == p
            assert out[k] == M.torque_from_pwm(p, omega[k])
