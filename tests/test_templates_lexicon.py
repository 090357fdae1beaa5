"""Layer 1: every template returns the one Command type (no physics)."""

from __future__ import annotations

import math

import pytest

from controllers.commands import Command, LegPD, Posture, Stance, ToeForce
from controllers.hybrid import Tick
from controllers.templates.floating_torso import FloatingTorso, FTGains
from controllers.templates.pregrasp_cage import CageGeometry, CageHold, PGCApproach, PGCGains
from controllers.templates.slot_hopper import PinnedToePush
from controllers.templates.stance import HoldPosture, ReleaseLegs, StanceGains, StancePD
from controllers.templates.vertical_push import VerticalPush
from robots.backend import Observation
from robots.minitaur import constants as C
from robots.sagittal import SagittalState

G = C.GRAVITY_MPS2


def tick(**state) -> Tick:
    o, s = Observation(), SagittalState()
    for k, v in state.items():
        setattr(s, k, v)
    for li, x in enumerate((0.21, -0.21, 0.21, -0.21)):
        o.toe_pos[li][:] = [x, 0.0, 0.0]
    return Tick(o=o, s=s)


def test_stance_pd_is_gravity_alone_at_its_target_and_pulls_back_off_it() -> None:
    pd = StancePD(StanceGains(kx=25.0, dx=10.0), z=lambda k: 0.18, phi=lambda k: 0.0, x=lambda k: 0.0)
    at = pd.command(tick(z=0.18))
    assert isinstance(at, Command) and at.stance.pairs() == (True, True)
    assert at.stance.wrench == pytest.approx((0.0, C.MASS_KG * G, 0.0))
    low = pd.command(tick(z=0.15, x=0.02, phi=0.1)).stance.wrench
    assert low[1] > C.MASS_KG * G and low[0] < 0 and low[2] < 0
    landed = StancePD(StanceGains(), z=lambda k: 0.18, phi=lambda k: 0.0, pairs="landed")
    k = tick(z=0.18)
    assert landed.command(k).stance is None  # no pair down yet: nothing to stand on
    k.landed[1] = True
    assert landed.command(k).stance.pairs() == (False, True)


def test_floating_torso_servoes_the_com_velocity() -> None:
    ft = FloatingTorso(lambda k: (0.0, 0.65, 13.0), FTGains())
    w = ft.command(tick(com_xd=0.65, xd=0.9)).stance.wrench
    assert w == pytest.approx((0.0, C.MASS_KG * (G + 13.0), 0.0))
    assert ft.command(tick(com_xd=0.5)).stance.wrench[0] > 0


def test_posture_and_release_templates() -> None:
    k = tick()
    assert HoldPosture((1, 3), 0.2, 0.3).command(k).legs == {1: Posture(0.2, 0.3), 3: Posture(0.2, 0.3)}
    k.landed[0] = True
    assert HoldPosture((0, 2), 0.2, 0.0, unless_landed=True).command(k).legs == {}
    assert set(ReleaseLegs().command(k).legs) == {0, 1, 2, 3}


def test_pgc_approach_rises_before_the_rim_and_descends_past_it() -> None:
    geo = CageGeometry(x_outer=0.40, inner_face=lambda y: 0.412, z_over=0.11, inset=0.025,
                       over_margin=0.015, lead=0.05, r_min=0.12, r_max=0.27)
    pgc = PGCApproach(geo, lambda k: 0.05, PGCGains())
    k = tick(x=0.0, z=0.25)
    cmd = pgc.command(k)
    assert set(cmd.legs) == {0, 2} and all(isinstance(c, LegPD) for c in cmd.legs.values())
    rising = cmd.legs[0]
    k.o.toe_pos[0][:] = [0.45, 0.0, 0.12]  # past the rim: head down to the cage point
    falling = pgc.command(k).legs[0]
    assert falling.r > rising.r
    k.landed[0] = True
    assert pgc.command(k).legs == {}


def test_cage_hold_pushes_back_against_the_objects_drift() -> None:
    hold = CageHold(300.0, 30.0, 8.0)
    k = tick()
    k.t = 0.0
    hold.reset(k)
    assert hold.command(k).toe_fx == {0: 0.0, 2: 0.0}
    k.t = 0.01
    k.o.toe_pos[0][0] += 0.01  # the object (and the toe stuck to it) rolled 1 cm away
    fx = hold.command(k).toe_fx[0]
    assert 0 < fx <= 8.0  # the force on the object (-fx) pulls it back; clipped


def test_cage_hold_damps_the_toes_velocity_from_the_encoders_not_its_position_noise() -> None:
    """The D term is kd times the toe's velocity from the body and the encoders (toe_xd): a
    position jump of 1 mm in one tick (estimate noise) moves only the P term, by kp * 1 mm."""
    hold = CageHold(300.0, 30.0, 100.0)
    k = tick()
    k.s.update(k.o)
    hold.reset(k)
    hold.command(k)
    k.o.toe_pos[0][0] += 0.001
    assert hold.command(k).toe_fx[0] == pytest.approx(300.0 * 0.001)
    k.s.xd = 0.1  # the body (and a toe stuck to the object) moving forward at 0.1 m/s
    k.o.toe_pos[0][0] -= 0.001
    assert k.s.toe_xd(0, k.o.qd) == pytest.approx(0.1)
    assert hold.command(k).toe_fx[0] == pytest.approx(30.0 * 0.1)


def test_pinned_toe_push_is_eq9_on_each_rear_toe() -> None:
    """The FSH template's open-loop push (the dismount's SSG): each rear toe carries half of eq. 9's
    (-u_x, u_x / mu), the front toes nothing."""
    cmd = PinnedToePush(34.0, 0.4).command(tick(phi=0.1))
    assert set(cmd.legs) == {1, 3} and all(isinstance(c, ToeForce) for c in cmd.legs.values())
    assert (cmd.legs[1].fx, cmd.legs[1].fz) == pytest.approx((-17.0, 42.5)) and cmd.stance is None


def test_vertical_push_keeps_the_front_toes_force_vertical_and_ramps_pitch() -> None:
    """The dismount's DSS: front pair at friction bound 0 (eq. 8), the pitch target ramping from the
    entry pitch toward its maximum, never below the entry pitch."""
    push = VerticalPush(6.0, 3.0, 0.35, 2.0, 400.0, 40.0, mu=0.38)
    k = tick(phi=0.1)
    k.t = 1.0
    push.reset(k)
    cmd = push.command(k)
    assert cmd.stance.mu == (0.0, 0.38) and cmd.stance.pairs() == (True, True)
    assert cmd.stance.wrench[0] == pytest.approx(-C.MASS_KG * 6.0) and cmd.stance.wrench[1] == pytest.approx(C.MASS_KG * (G + 3.0))
    k.t = 1.05
    assert push.phi_target(k) == pytest.approx(0.2)
    k.t = 2.0
    assert push.phi_target(k) == pytest.approx(0.35)
