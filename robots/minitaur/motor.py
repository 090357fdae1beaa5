"""Minitaur's DC motor model: PWM in [-1, 1] -> shaft torque, with back-EMF and saturation.

The same physics as pybullet_envs' ``MotorModel`` in torque mode: net voltage
V = pwm * 16 V - k_t * omega (clipped at 50 V), current I = V / R, torque from the measured
current-torque table (0..60 A -> 0..3.5 N*m, flat beyond). Controllers ask for a torque; the
driver turns it into the PWM that would produce it and the model returns what the motor
actually gives, so saturation and back-EMF are never bypassed.
"""

from __future__ import annotations

import bisect
from typing import Sequence

from robots.minitaur.constants import (
    MOTOR_CURRENT_TABLE_A as _I,
    MOTOR_RESISTANCE_OHM as _R,
    MOTOR_TORQUE_CONSTANT_NM_PER_A as _KT,
    MOTOR_TORQUE_TABLE_NM as _T,
    MOTOR_VOLTAGE_CLIP_V as _VCLIP,
    MOTOR_VOLTAGE_V as _V,
)


# The current table is evenly spaced (every 10 A), so the torque lookup indexes directly.
_DI = _I[1] - _I[0]
_SLOPE = tuple((_T[k + 1] - _T[k]) / _DI for k in range(len(_T) - 1))
_I_MAX = _I[-1]
_T_MAX = _T[-1]
# Below this speed full duty cycle drives >= 60 A either way, so the torque is the cap.
_W_FULL = (_V - _I_MAX * _R) / _KT
#: The torque cap [N*m], and the shaft speed [rad/s] below which both directions reach it
#: (torque_bounds is then (-MAX_TORQUE_NM, MAX_TORQUE_NM)).
MAX_TORQUE_NM = _T_MAX
FLAT_TORQUE_SPEED_RADPS = _W_FULL


def _torque_of_current(i_abs: float) -> float:
    """Torque [N*m] for current magnitude i_abs [A]: the table, linear between points, flat
    beyond 60 A (np.interp's clamping)."""
    if i_abs >= _I_MAX:
        return _T_MAX
    k = int(i_abs / _DI)
    return _T[k] + _SLOPE[k] * (i_abs - _I[k])


def _current_of_torque(t_abs: float) -> float:
    """Inverse of :func:`_torque_of_current` on [0, 3.5] N*m (clamped at 60 A)."""
    if t_abs >= _T_MAX:
        return _I_MAX
    k = bisect.bisect_right(_T, t_abs) - 1
    return _I[k] + (t_abs - _T[k]) / _SLOPE[k]


def torque_from_pwm(pwm: float, omega: float) -> float:
    """Shaft torque [N*m] for duty cycle pwm (clipped to [-1, 1]) at shaft speed omega [rad/s]."""
    pwm = -1.0 if pwm < -1.0 else (1.0 if pwm > 1.0 else pwm)
    v = pwm * _V - _KT * omega
    v = -_VCLIP if v < -_VCLIP else (_VCLIP if v > _VCLIP else v)
    i = v / _R
    t = _torque_of_current(i if i >= 0.0 else -i)
    return t if i >= 0.0 else -t


def pwm_for_torque(tau: float, omega: float) -> float:
    """Duty cycle [-1, 1] that asks the motor for torque tau [N*m] at speed omega [rad/s]."""
    i = _current_of_torque(tau if tau >= 0.0 else -tau)
    if tau < 0.0:
        i = -i
    pwm = (i * _R + _KT * omega) / _V
    return -1.0 if pwm < -1.0 else (1.0 if pwm > 1.0 else pwm)


def torque_bounds(omega: float) -> tuple[float, float]:
    """(lowest, highest) torque [N*m] the motor can give at speed omega [rad/s] (pwm -1, +1).

    The same as ``torque_from_pwm(-+1, omega)``, written out: it runs 8 times a tick."""
    if -_W_FULL < omega < _W_FULL:  # both directions still draw >= 60 A: the flat top
        return -_T_MAX, _T_MAX
    emf = _KT * omega
    v_hi = _V - emf
    v_lo = -_V - emf
    v_hi = _VCLIP if v_hi > _VCLIP else (-_VCLIP if v_hi < -_VCLIP else v_hi)
    v_lo = _VCLIP if v_lo > _VCLIP else (-_VCLIP if v_lo < -_VCLIP else v_lo)
    i_hi, i_lo = v_hi / _R, v_lo / _R
    hi = _torque_of_current(i_hi) if i_hi >= 0.0 else -_torque_of_current(-i_hi)
    lo = _torque_of_current(i_lo) if i_lo >= 0.0 else -_torque_of_current(-i_lo)
    return lo, hi


def drive(tau_cmd: Sequence[float], omega: Sequence[float], pwm_out: list[float], tau_out: list[float]) -> None:
    """For each motor k: the duty cycle that asks for ``tau_cmd[k]`` [N*m] at shaft speed
    ``omega[k]`` [rad/s] (:func:`pwm_for_torque`) into ``pwm_out[k]``, and the torque the motor
    then gives (:func:`torque_from_pwm`) into ``tau_out[k]``.

    The same arithmetic as those two functions, in the same order, written out in one loop:
    it runs for 8 motors every control tick, where 16 calls cost ~2 us."""
    bisect_right = bisect.bisect_right
    T, I, slope = _T, _I, _SLOPE
    for k in range(len(tau_cmd)):
        tau, w = tau_cmd[k], omega[k]
        # pwm_for_torque
        t_abs = tau if tau >= 0.0 else -tau
        if t_abs >= _T_MAX:
            i = _I_MAX
        else:
            j = bisect_right(T, t_abs) - 1
            i = I[j] + (t_abs - T[j]) / slope[j]
        if tau < 0.0:
            i = -i
        pwm = (i * _R + _KT * w) / _V
        pwm = -1.0 if pwm < -1.0 else (1.0 if pwm > 1.0 else pwm)
        pwm_out[k] = pwm
        # torque_from_pwm
        pwm = -1.0 if pwm < -1.0 else (1.0 if pwm > 1.0 else pwm)
        v = pwm * _V - _KT * w
        v = -_VCLIP if v < -_VCLIP else (_VCLIP if v > _VCLIP else v)
        i = v / _R
        i_abs = i if i >= 0.0 else -i
        if i_abs >= _I_MAX:
            t = _T_MAX
        else:
            j = int(i_abs / _DI)
            t = T[j] + slope[j] * (i_abs - I[j])
        tau_out[k] = t if i >= 0.0 else -t
