"""Layer 1: the leg targets that take toes off an object (controllers/templates/clear_object.py)
and the crouch rule of the dismount's PRE (controllers/templates/crouch.py), on hand-made ticks."""

from __future__ import annotations

import math

import pytest

from controllers.commands import FRONT_LEGS, REAR_LEGS, LegPD, Posture
from controllers.hybrid import Tick
from controllers.templates.clear_object import BackBehindFace, RiseThenFold, SwingShortThenExtend
from controllers.templates.crouch import CrouchBehindToes
from robots.backend import Observation
from robots.minitaur import constants as C
from robots.sagittal import SagittalState

D = C.HIP_X_M


def tick(toes: dict[int, tuple[float, float]] | None = None, **state: float) -> Tick:
    """A tick with the body state ``state`` and toe world (x, z) per leg (others at 0)."""
    o, s = Observation(), SagittalState()
    for k, v in state.items():
        setattr(s, k, v)
    for li, (x, z) in (toes or {}).items():
        o.toe_pos[li][:] = [x, 0.0, z]
    return Tick(o=o, s=s)


def test_rise_then_fold_rises_from_where_the_toes_stood_then_folds_once_both_are_over_the_top() -> None:
    fold = Posture(0.13, -1.3)
    t = RiseThenFold(FRONT_LEGS, 0.11, fold)
    k = tick({0: (0.40, 0.08), 2: (0.42, 0.08)}, x=0.2, z=0.25)
    t.reset(k)
    assert t.region.current == "RISE"
    assert t.target(k) == ("point", pytest.approx(0.41), pytest.approx(0.12), 0.10, 0.28)
    cmd = t.command(k)
    assert set(cmd.legs) == set(FRONT_LEGS) and all(isinstance(c, LegPD) for c in cmd.legs.values())
    # One toe over the top (0.11 - 5 mm) is not enough; the x aimed at stays the entry's.
    k.o.toe_pos[0][:] = [0.30, 0.0, 0.12]
    assert t.target(k)[:2] == ("point", pytest.approx(0.41))
    k.o.toe_pos[2][:] = [0.30, 0.0, 0.106]
    assert t.target(k) == ("posture", 0.13, -1.3) and t.region.current == "FOLD"
    assert t.command(k).legs == {0: fold, 2: fold}
    assert t.region.edges["RISE"][0][1].name == "front_toes_over_top"


def test_rise_then_fold_with_a_lead_leads_the_toes_back_over_the_top_before_folding() -> None:
    behind = [0.36]
    t = RiseThenFold(FRONT_LEGS, 0.11, Posture(0.13, -1.3), lead=(lambda: behind[0], 0.13))
    k = tick({0: (0.40, 0.08), 2: (0.42, 0.08)}, x=0.2, z=0.25)
    t.reset(k)
    assert t.region.phases == ["RISE", "LEAD", "FOLD"]
    assert t.target(k)[0] == "point" and t.region.current == "RISE"
    for li in FRONT_LEGS:  # over the top, still ahead of x = 0.36 + 1 cm: led back in leg space
        k.o.toe_pos[li][:] = [0.40, 0.0, 0.12]
    assert t.target(k) == ("point", 0.36, 0.13, 0.10, 0.22) and t.region.current == "LEAD"
    assert isinstance(t.command(k).legs[0], LegPD)
    behind[0] = 0.30  # read each tick
    assert t.target(k)[1] == 0.30
    for li in FRONT_LEGS:
        k.o.toe_pos[li][:] = [0.305, 0.0, 0.12]
    assert t.target(k) == ("posture", 0.13, -1.3) and t.region.current == "FOLD"
    # Toes already behind when they clear the top: RISE -> LEAD -> FOLD on one tick.
    t.reset(tick({0: (0.20, 0.08), 2: (0.20, 0.08)}))
    k2 = tick({0: (0.20, 0.12), 2: (0.20, 0.12)})
    assert t.target(k2) == ("posture", 0.13, -1.3)


def face_template(face: list[float]) -> BackBehindFace:
    return BackBehindFace(FRONT_LEGS, lambda: face[0], over_back_m=0.04, over_z_m=0.13,
                          back=Posture(0.22, -1.3), land=Posture(0.20, 0.4), clear_m=0.04, lookahead_s=0.03)


def test_back_behind_face_leads_the_toes_back_over_the_top_then_keeps_them_behind_the_face() -> None:
    face = [0.40]
    t = face_template(face)
    k = tick({0: (0.45, 0.15), 2: (0.45, 0.15)}, x=0.30, z=0.30)
    t.reset(k)
    assert t.target(k) == ("point", pytest.approx(0.36), 0.13, 0.10, 0.22)
    face[0] = 0.38  # read each tick
    assert t.target(k)[1] == pytest.approx(0.34) and t.region.current == "LEAD"
    face[0] = 0.40
    # Every toe 1 cm behind face - 4 cm: SWING. The hip (x + d) is ahead of face - 4 cm: all back.
    for li in FRONT_LEGS:
        k.o.toe_pos[li][:] = [0.359, 0.0, 0.15]
    assert t.target(k) == ("posture", 0.22, -1.3) and t.region.current == "SWING"
    # The hip 10 cm behind the face: room 6 cm, the leg reaches no further than face - 4 cm.
    k.s.x = 0.30 - D
    tgt = t.target(k)
    assert tgt[:2] == ("posture", 0.22) and tgt[2] == pytest.approx(math.asin(0.06 / 0.22))
    hx = k.s.hip(True)[0]
    assert hx + tgt[1] * math.sin(tgt[2]) == pytest.approx(face[0] - 0.04)
    # Moving forward, the hip is looked at 30 ms ahead.
    k.s.xd = 1.0
    assert t.target(k)[2] == pytest.approx(math.asin(0.03 / 0.22))
    # Far behind: the landing posture.
    k.s.xd, k.s.x = 0.0, 0.0
    assert t.target(k) == ("posture", 0.20, 0.4)
    with pytest.raises(ValueError):
        BackBehindFace(REAR_LEGS, lambda: 0.0, 0.04, 0.13, Posture(0.22, -1.3), Posture(0.2, 0.0), 0.04, 0.03)


def test_swing_short_then_extend_shortens_the_leg_until_it_is_near_its_angle() -> None:
    t = SwingShortThenExtend(REAR_LEGS, Posture(0.20, -0.30), 0.14)
    k = tick(theta_r=0.2, phi=0.0)
    assert t.target(k) == ("posture", 0.14, -0.30)
    k.s.theta_r = -0.2  # within 0.15 rad
    assert t.target(k) == ("posture", 0.20, -0.30)
    assert t.command(k).legs == {1: Posture(0.20, -0.30), 3: Posture(0.20, -0.30)}
    k.s.phi = 0.2  # the world angle counts: theta + phi = 0.0
    assert t.target(k) == ("posture", 0.14, -0.30)


def test_crouch_behind_toes_puts_the_front_hip_behind_the_toes_unless_the_rear_toes_cap_it() -> None:
    rule = CrouchBehindToes(drop_m=0.04, hip_ahead_m=-0.02, rear_ahead_max_m=0.10, rear_toe_ahead_m=0.078)
    toes = {0: (0.40, 0.08), 2: (0.40, 0.08), 1: (-0.05, 0.0), 3: (-0.05, 0.0)}
    k = tick(toes, x=0.20, z=0.25, phi=0.0)
    x, z, x_toe = rule(k)
    assert x == pytest.approx(0.40 - 0.02 - D) and z == pytest.approx(0.21)
    assert x_toe == pytest.approx(x - D + 0.078)  # 7.8 cm ahead of the rear hip at the crouch
    # Rear toes far forward: the body no further back than keeps them 10 cm ahead of the rear hip.
    for li in REAR_LEGS:
        k.o.toe_pos[li][:] = [0.25, 0.0, 0.0]
    x, _, _ = rule(k)
    assert x == pytest.approx(0.25 - 0.10 + D) and x > 0.40 - 0.02 - D
    # Pitched, the hips' offset is d cos(phi).
    k.s.phi = 0.3
    assert rule(k)[0] == pytest.approx(0.25 - 0.10 + D * math.cos(0.3))
