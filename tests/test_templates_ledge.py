"""Layer 1: the leap's templates on hand-made states (no physics): the flight legs over a ledge's
edge and recirculated (templates.ledge_flight), the equal-leg crouch (templates.ledge_crouch), FT
with a pitch ramp (templates.pitch_ramp)."""

from __future__ import annotations

import math

import pytest

from controllers.commands import FRONT_LEGS, REAR_LEGS
from controllers.hybrid import Tick
from controllers.templates.aim import AimToes, world_angle_to
from controllers.templates.floating_torso import FTGains
from controllers.templates.ledge_crouch import EqualLegCrouch, EqualLegCrouchParams, equal_leg_pose
from controllers.templates.ledge_flight import FootholdBehindEdge, OverTheEdge, Recirculate, SensedLedge, TuckUntilPast
from controllers.templates.pitch_ramp import PitchRampFT, PitchStableLeapParams
from controllers.templates.slot_hopper import RearPushParams
from robots.backend import Observation
from robots.minitaur import constants as C
from robots.sagittal import SagittalState


def tick(**state: float) -> Tick:
    s = SagittalState()
    for k, v in state.items():
        setattr(s, k, v)
    return Tick(o=Observation(), s=s)


def set_toes(k: Tick, legs, x: float, z: float) -> None:
    for li in legs:
        k.o.toe_pos[li][:] = [x, 0.0, z]


def test_over_the_edge_tucks_crosses_then_descends_in_step_with_the_rear_toes() -> None:
    ledge = SensedLedge(edge_x=0.5, top_m=0.22)
    over = OverTheEdge(ledge, 0.12, -0.6, rise_m=0.03, over_m=0.04, past_m=0.02, land_dx_m=0.18, hover_m=-0.03,
                       hover_until_rear=False, r_max_m=0.27)
    k = tick()
    over.region.enter(k)
    set_toes(k, FRONT_LEGS, 0.3, 0.20)
    assert over(k) == ("posture", 0.12, -0.6) and over.region.current == "TUCK"
    set_toes(k, FRONT_LEGS, 0.4, 0.26)  # 4 cm above the top: aimed over the edge
    assert over(k) == ("point", pytest.approx(0.68), pytest.approx(0.26), 0.12, 0.27)
    set_toes(k, FRONT_LEGS, 0.53, 0.27)  # 3 cm past the edge: down, raised by the rear toes' 5 cm
    set_toes(k, REAR_LEGS, -0.1, 0.05)
    _, tx, tz, _, _ = over(k)
    assert over.region.current == "DESCEND" and tz == pytest.approx(0.22 - 0.03 + 0.05)
    set_toes(k, REAR_LEGS, -0.1, 0.30)  # never above the crossing height
    assert over(k)[2] == pytest.approx(0.26)
    k.landed[1] = True  # the rear pair is down: straight to the hover height
    assert over(k)[2] == pytest.approx(0.19)
    # AimToes turns the points into leg-space P-D targets for both front legs.
    assert set(AimToes(FRONT_LEGS, over, unless_landed=False).command(k).legs) == set(FRONT_LEGS)


@pytest.mark.parametrize("follow, body_x, want", [(0.0, -0.30, -0.26), (1.0, -0.24, -0.26), (1.0, -0.20, -0.22),
                                                  (0.5, -0.30, -0.29)])
def test_rear_foothold_fixed_to_the_edge_or_moving_with_the_body(follow: float, body_x: float, want: float) -> None:
    """The foothold: 0.26 m behind the edge, or (follow 1) that far behind it when the body is 0.24 m
    behind it, moving with the body; the recirculated leg points at it and reaches for it falling."""
    foothold = FootholdBehindEdge(SensedLedge(0.0, 0.32), 0.26, follow, 0.24)
    rear = Recirculate(foothold, (-0.3, 0.6), 0.12, 0.26)
    k = tick(x=body_x, z=0.5, phi=0.3, com_zd=-0.5)
    assert foothold(k) == pytest.approx(want)
    hx, hz = k.s.hip(False)
    kind, r, ang = rear(k)
    assert kind == "posture" and ang == pytest.approx(world_angle_to(hx, hz, want, 0.0))
    assert r == pytest.approx(min(max(math.hypot(want - hx, hz), 0.12), 0.26))
    k.s.com_zd = 0.5  # rising: tucked
    assert rear(k)[1] == 0.12
    far_back = Recirculate(lambda k: -5.0, (-0.3, 0.6), 0.12, 0.26)  # the angle is clamped
    assert far_back(k)[2] == -0.3


def test_tuck_until_past_the_edge_then_land_posture() -> None:
    a2 = TuckUntilPast(SensedLedge(0.5, 0.22), REAR_LEGS, 0.03, tuck=(0.10, 0.0), land=(0.20, 0.1))
    k = tick()
    set_toes(k, REAR_LEGS, 0.52, 0.3)
    assert a2(k) == ("posture", 0.10, 0.0)
    k.o.toe_pos[REAR_LEGS[0]][0] = 0.54  # one toe past: still tucked
    assert a2(k) == ("posture", 0.10, 0.0)
    set_toes(k, REAR_LEGS, 0.54, 0.3)
    assert a2(k) == ("posture", 0.20, 0.1)


def test_equal_leg_crouch_chooses_its_pitch_and_height_on_entry() -> None:
    k = tick(phi=0.3, z=0.4)
    set_toes(k, FRONT_LEGS, 0.3, 0.32)  # front toes on a 0.32 m top, rear toes on the floor
    set_toes(k, REAR_LEGS, -0.1, 0.0)
    phi, z = equal_leg_pose(k.o.toe_pos, 0.14)
    assert phi == pytest.approx(math.asin(0.32 / (2.0 * C.HIP_X_M))) and z == pytest.approx(0.16 + 0.14)
    # Level hips above level toes: the same height both ways.
    assert equal_leg_pose([[0.2, 0, 0.0], [-0.2, 0, 0.0], [0.2, 0, 0.0], [-0.2, 0, 0.0]], 0.14) == (0.0, 0.14)
    crouch = EqualLegCrouch(0.24, 0.8, phi_max_rad=1.0, equal_r_m=0.14, mu=(0.3, 0.3))
    crouch.reset(k)
    assert (crouch.phi_t, crouch.z_t) == pytest.approx((phi, z))
    st = crouch.command(k).stance
    assert st.mu == (0.3, 0.3) and st.wrench[0] == pytest.approx(C.MASS_KG * 10.0 * 0.8)  # xd 0 -> 0.8
    held = EqualLegCrouch(0.24, 0.3, phi_max_rad=0.2)  # the entry pitch held (capped), fixed height
    held.reset(k)
    assert (held.phi_t, held.z_t) == (0.2, 0.24)


def test_pitch_ramp_ft_from_a_fixed_value_or_the_entry_pitch() -> None:
    dsg = PitchRampFT(0.2, 1.0, 14.0, FTGains(), rate_radps=5.0, start_s=0.07)
    k = tick(phi=0.5)
    dsg.reset(k)
    k.t_mode = 0.05
    assert dsg.targets(k) == (0.2, 1.0, 14.0)  # before the ramp's start
    k.t_mode = 0.09
    assert dsg.targets(k)[0] == pytest.approx(0.3) and dsg.phi_at(0.09) == pytest.approx(0.3)
    held = PitchRampFT(0.2, 1.0, 14.0, FTGains(), rate_radps=5.0, start_s=None)
    held.reset(k)
    assert held.targets(k)[0] == 0.2
    dss = PitchRampFT(-0.1, 0.9, 18.0, FTGains(), rate_radps=-1.0, from_entry=True, mu=(0.4, 0.4))
    dss.reset(k)  # entered at pitch 0.5
    assert dss.phi_now == pytest.approx(0.4)
    k.t_mode = 0.1
    assert dss.command(k).stance.mu == (0.4, 0.4) and dss.phi_now == pytest.approx(0.3)
    assert dss.phi_at(0.1, entry_phi_rad=0.5) == pytest.approx(0.3)


def test_the_leap_blocks_build_their_templates_from_their_own_parameters() -> None:
    k = tick(phi=0.5)
    dss = PitchStableLeapParams(dss_phi_offset_rad=-0.1, dss_pitch_rate_radps=-1.0,
                                dss_zdd_target_mps2=18.0).pitch_stable_leap(FTGains(), mu=(0.4, 0.3))
    dss.reset(k)  # from the onset pitch 0.5
    k.t_mode = 0.1
    assert dss.targets(k) == pytest.approx((0.3, 0.9, 18.0)) and dss.command(k).stance.mu == (0.4, 0.3)
    # DSS0's bound: the case's (front, rear) unless dss0_mu is lower.
    assert EqualLegCrouchParams().equal_leg_crouch((0.5, 0.3)).mu == (0.5, 0.3)
    assert EqualLegCrouchParams(dss0_mu=0.4).equal_leg_crouch((0.5, 0.3)).mu == (0.4, 0.3)
    push = RearPushParams(ssg_ux_mps2=4.0).rear_push(0.35)
    assert (push.u_x, push.mu) == (4.0, 0.35)
