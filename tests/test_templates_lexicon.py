"""Layer 1: every template returns the one Command type (no physics)."""

from __future__ import annotations

import math

import pytest

from controllers.commands import Command, LegPD, Posture, Stance, ToeForce
from controllers.hybrid import Tick
from controllers.templates.floating_torso import FloatingTorso, FTGains
from controllers.templates.pinned_hip import PinnedHip
from controllers.templates.pregrasp_cage import CageGeometry, CageHold, PGCApproach, PGCGains
from controllers.templates.slot_hopper import FrontHipTarget, SlotHopper
from controllers.templates.stance import HoldPosture, ReleaseLegs, StanceGains, StancePD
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


def test_slot_hopper_stands_on_the_rear_pair_only() -> None:
    fsh = SlotHopper(lambda k: FrontHipTarget(x_f=0.3, z_f=0.3))
    cmd = fsh.command(tick(x=0.0, z=0.25))
    assert cmd.stance.pairs() == (False, True)
    assert len(cmd.stance.wrench) == 3 and all(math.isfinite(v) for v in cmd.stance.wrench)


def test_pinned_hip_pushes_with_the_front_toes() -> None:
    ph = PinnedHip(lambda k: 5.0, direction="vertical")
    cmd = ph.command(tick(phi=0.1))
    assert set(cmd.legs) == {0, 2} and all(isinstance(c, ToeForce) for c in cmd.legs.values())
    assert cmd.legs[0].fx == 0.0 and cmd.legs[0].fz > 0
    assert ph.command(tick(phi=0.1)).stance is None and isinstance(Stance((0, 0, 0)), Stance)
