"""Layer 1: every guard of the library on hand-made states (no physics)."""

from __future__ import annotations

import math

import pytest

from controllers.guards import (
    Apex, Basin, Cleared, Energy, HeldStill, HipHeight, Liftoff, NeverLeft, PastX, PitchRate, StrokeEnd, Timeout,
    Touchdown, energy_required, hip_height_bound,
)
from controllers.hybrid import Tick
from robots.backend import Observation
from robots.minitaur import constants as C
from robots.sagittal import SagittalState

D = C.HIP_X_M


def tick(t: float = 0.0, t_mode: float = 0.0, contact=(False,) * 4, toe_z=(0.0,) * 4, **state) -> Tick:
    o = Observation(t_s=t)
    for li in range(4):
        o.toe_contact[li] = contact[li]
        o.toe_pos[li][2] = toe_z[li]
    s = SagittalState()
    for k, v in state.items():
        setattr(s, k, v)
        if hasattr(o, k):
            setattr(o, k, v)
    return Tick(o=o, s=s, t=t, t_mode=t_mode)


def test_basin_is_eq5_on_the_com_and_waits_for_the_aim() -> None:
    g = Basin(lambda k: (0.0, 0.65, 1.5), 0.05, 0.1, 0.1, aim_zd_mps=None)
    assert g.margin(tick(phi=0.0, com_xd=0.65, com_zd=1.45)) == pytest.approx(0.05)
    assert g.margin(tick(phi=0.06, com_xd=0.65, com_zd=1.5)) < 0  # pitch outside
    assert g.margin(tick(phi=0.0, com_xd=0.65, com_zd=1.5, xd=0.0, zd=0.0)) > 0  # reads the COM, not the base
    centre = Basin(lambda k: (0.0, 0.65, 1.5), 0.05, 0.1, 0.1, aim_zd_mps=0.0)
    assert centre.margin(tick(com_xd=0.65, com_zd=1.45)) < 0 < centre.margin(tick(com_xd=0.65, com_zd=1.51))


def test_debounce_counts_consecutive_ticks_and_resets_on_entry() -> None:
    g = Timeout(0.0)
    g.debounce = 3
    k = tick(t_mode=1.0)
    assert [g.fires(k) for _ in range(3)] == [False, False, True]
    g.reset(k)
    assert not g.fires(k)
    with pytest.raises(ValueError):
        Timeout.__mro__[1](debounce=0)


def test_timeout_liftoff_and_stroke_end() -> None:
    assert Timeout(0.4).margin(tick(t_mode=0.5)) == pytest.approx(0.1)
    assert Liftoff(after_s=0.02).margin(tick(t_mode=0.01)) < 0
    assert Liftoff(after_s=0.02).margin(tick(t_mode=0.03)) > 0
    assert Liftoff().margin(tick(contact=(False, True, False, False))) < 0
    k = tick()
    k.s.r[:] = [0.2, 0.2, 0.295, 0.2]
    assert StrokeEnd(0.29).margin(k) == pytest.approx(0.005)


def test_touchdown_arms_only_after_every_toe_cleared_the_ground() -> None:
    g = Touchdown("rear")
    skim = tick(contact=(False, True, False, False), toe_z=(0.01,) * 4)
    assert g.margin(skim) < 0 and not g.armed  # toes still skimming
    g.margin(tick(toe_z=(0.03,) * 4))  # a real flight
    assert g.armed
    assert g.margin(tick(contact=(True, False, True, False))) < 0  # front only
    assert g.margin(tick(contact=(False, False, False, True))) > 0
    both = Touchdown("both", armed_clear_m=None)
    assert both.margin(tick(contact=(True, False, False, False))) < 0
    assert both.margin(tick(contact=(False, True, True, False))) > 0
    g.reset(tick())
    assert not g.armed
    with pytest.raises(ValueError):
        Touchdown("middle")


def test_cleared_and_never_left() -> None:
    assert Cleared(0.02).margin(tick(toe_z=(0.03, 0.03, 0.03, 0.01))) < 0
    assert Cleared(0.02).margin(tick(toe_z=(0.03,) * 4)) > 0
    td = Touchdown("any")
    never = NeverLeft(td, 0.15)
    assert never.margin(tick(t_mode=0.16)) > 0
    td.margin(tick(toe_z=(0.05,) * 4))
    assert never.margin(tick(t_mode=0.16)) < 0


def test_held_still_needs_the_time_the_speed_and_the_contacts() -> None:
    g = HeldStill(1.0, 0.03, legs=(0, 2))
    front = (True, False, True, False)
    assert g.margin(tick(t=0.0, contact=front)) == pytest.approx(-1.0)
    assert g.margin(tick(t=1.2, contact=front)) == pytest.approx(0.2)
    assert g.margin(tick(t=1.3, contact=(True, False, False, False))) < 0  # a toe left: start again
    assert g.margin(tick(t=2.4, contact=front)) == pytest.approx(-1.0)
    assert g.margin(tick(t=2.5, contact=front, xd=0.05)) < 0  # moving


def test_held_still_with_a_filter_sees_through_velocity_noise_but_not_through_motion() -> None:
    """1 cm/s of noise on each component of a still body's observed velocity: raw, the speed
    crosses 3 cm/s within the second and the hold never completes; low-passed at 50 ms it does.
    A real 5 cm/s drift still reads as moving after the filter's settling."""
    import numpy as np

    rng = np.random.default_rng(3)
    front = (True, False, True, False)
    raw, filtered = HeldStill(1.0, 0.03, legs=(0, 2)), HeldStill(1.0, 0.03, legs=(0, 2), filter_s=0.05)
    best_raw = best_filtered = -1.0
    for i in range(1500):
        v = rng.normal(0.0, 0.01, 3)
        k = tick(t=i * 1e-3, contact=front, xd=float(v[0]), zd=float(v[2]))
        k.o.yd = float(v[1])
        best_raw, best_filtered = max(best_raw, raw.margin(k)), max(best_filtered, filtered.margin(k))
    assert best_raw < 0.0 < best_filtered
    moving = HeldStill(1.0, 0.03, legs=(0, 2), filter_s=0.05)
    margins = [moving.margin(tick(t=i * 1e-3, contact=front, xd=0.05)) for i in range(1500)]
    assert max(margins) < 0.0


def test_apex_eq13_on_the_front_hip() -> None:
    # The front hip's vertical velocity: zd + d cos(phi) phid.
    assert Apex().margin(tick(zd=0.5, phid=0.0)) == pytest.approx(-0.5)
    assert Apex().margin(tick(zd=0.5, phid=-3.0)) == pytest.approx(-(0.5 - D * 3.0))


def test_past_x_eq16() -> None:
    assert PastX(0.30).margin(tick(x=0.10)) == pytest.approx(0.10 + D - 0.30)
    assert PastX(lambda k: 0.5).margin(tick(x=0.10)) < 0


def test_hip_height_eq12_fires_when_the_rise_would_reach_the_limit() -> None:
    a, limit = 20.0, 0.35
    # Hip at 0.25 m: the bound is sqrt(2 a (limit - z_f)) = 2 m/s.
    assert hip_height_bound(0.25, limit, a) == pytest.approx(2.0)
    g = HipHeight(limit, a)
    assert g.margin(tick(z=0.25, zd=1.9)) < 0 < g.margin(tick(z=0.25, zd=2.1))
    # The apex it promises: z_f + zd^2 / 2a = the limit exactly at the bound.
    assert 0.25 + 2.0 ** 2 / (2 * a) == pytest.approx(limit)
    assert hip_height_bound(0.40, limit, a) == 0.0  # above the limit: any rise fires
    with pytest.raises(ValueError):
        HipHeight(limit, 0.0)


def test_energy_eq15_against_the_energy_gained_in_the_mode() -> None:
    need = energy_required(l1_m=0.22, l0_m=0.3, u_x_mps2=5.0, zdd_f_min_mps2=8.0)
    assert need == pytest.approx(8.0 * 0.22 + 0.3 / 5.0 * 64.0)
    g = Energy(0.22, 0.3, 5.0, 8.0)
    g.reset(tick(com_z=0.12))
    v = math.sqrt(2 * need) * 0.99
    assert g.margin(tick(com_z=0.12, com_zd=v)) < 0
    assert g.margin(tick(com_z=0.14, com_zd=v)) > 0  # 2 cm higher adds g * 0.02 J/kg


def test_pitch_rate() -> None:
    assert PitchRate(3.0).margin(tick(phid=-3.5)) == pytest.approx(0.5)
    assert PitchRate(3.0).margin(tick(phid=-1.0)) < 0
