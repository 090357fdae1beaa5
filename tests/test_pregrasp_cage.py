"""Layer 1: the pre-grasp cage template on hand-made states."""

from __future__ import annotations

import math

import pytest

from controllers.anchor import leg_pd_torques
from controllers.templates.pregrasp_cage import (
    CageGeometry, PGCGains, approach_point, leg_target_for_point, to_object_frame, toe_in_cage, within_reach,
)
from objects import load_object
from robots.minitaur import constants as C
from robots.minitaur import kinematics as K


def test_object_frame_and_cage_membership() -> None:
    spec = load_object("stool")
    cage = spec.cage_region()
    x_in = cage.near_face_x(0.09)
    inside = (x_in + 0.02, 0.09, spec.landing_height_m + 0.005)
    # An object at x = 0.7 turned by 90 deg: its +x axis is the world's +y.
    pose = (0.7, 0.0, 0.0, math.pi / 2)
    world = (0.7 - inside[1], inside[0], inside[2])
    assert to_object_frame(*world, *pose) == pytest.approx(inside)
    assert toe_in_cage(world, pose, cage)
    assert not toe_in_cage((world[0], world[1] - 0.05, world[2]), pose, cage)  # outside the rim
    assert not toe_in_cage((world[0], world[1], world[2] + 0.1), pose, cage)  # in the air


def test_leg_target_reaches_the_point() -> None:
    r, th = leg_target_for_point(0.3, 0.25, 0.1, 0.35, 0.06, 0.08, 0.3)
    tx, tz = K.toe_in_body(r, th)
    c, s = math.cos(0.1), math.sin(0.1)
    assert (0.3 + c * tx - s * tz, 0.25 + s * tx + c * tz) == pytest.approx((0.35, 0.06), abs=1e-12)
    assert leg_target_for_point(0.3, 0.25, 0.0, 0.3, 0.24, 0.12, 0.3)[0] == 0.12  # clamped


def test_leg_pd_is_zero_at_its_target_and_restoring_away_from_it() -> None:
    g = PGCGains()
    ql, qr = K.motor_angles(0.18, 0.2, 1)
    assert leg_pd_torques(ql, qr, 0.0, 0.0, 1, 0.18, 0.2, g) == pytest.approx((0.0, 0.0), abs=1e-12)
    tl, tr = leg_pd_torques(ql, qr, 0.0, 0.0, 1, 0.20, 0.2, g)
    assert tl > 0 and tr > 0  # extending the leg means raising the mean motor angle
    tl, tr = leg_pd_torques(ql, qr, 0.0, 0.0, 1, 0.18, 0.3, g)
    assert tl > 0 > tr  # swinging forward on a left leg: q_L up, q_R down


def test_approach_rises_then_crosses_then_descends() -> None:
    args = dict(hip_x=0.30, x_outer=0.38, x_over=0.405, z_over=0.11, x_cage=0.41, z_cage=0.05, lead_m=0.05)
    assert approach_point(toe_x=0.30, toe_z=0.02, **args) == (0.35, 0.11)  # rise, behind the rim
    assert approach_point(toe_x=0.37, toe_z=0.105, **args) == (0.41, 0.11)  # cross at height
    assert approach_point(toe_x=0.41, toe_z=0.11, **args) == (0.41, 0.05)  # past it: descend


def test_the_cage_point_is_set_from_the_outboard_links_face_on_a_round_basin() -> None:
    """On the round basin the inner face is farther in away from the centre line: the face a leg
    clears is its outboard lower link's, and the cage point is ``inset`` past it. On a straight lip
    (the cart) the face is the same at every offset and the point does not move."""
    geo = dict(x_outer=0.3, z_over=0.12, inset=0.025, over_margin=0.015, lead=0.05, r_min=0.12, r_max=0.27)
    for name, moves in (("stool", True), ("low_cart", False)):
        cage = load_object(name).cage_region()
        on_line = CageGeometry(inner_face=cage.near_face_x, **geo)
        outboard = CageGeometry(inner_face=cage.near_face_x, link_offset=C.LOWER_LINK_OUTBOARD_M, **geo)
        for y in (C.HIP_Y_M, -C.HIP_Y_M):
            assert on_line.cage_x(y) == cage.near_face_x(y) + 0.025
            assert outboard.face_x(y) == cage.near_face_x(y + math.copysign(C.LOWER_LINK_OUTBOARD_M, y))
            assert outboard.cage_x(y) == outboard.face_x(y) + 0.025
            if moves:
                assert outboard.cage_x(y) > on_line.cage_x(y) + 0.003  # about 1 cm deeper on the catalog's stool
            else:
                assert outboard.cage_x(y) == on_line.cage_x(y)


def test_a_cage_point_within_the_tucked_legs_reach_is_aimed_at_lower_at_its_x() -> None:
    """A point at least ``r_min`` from the hip is kept; a nearer one keeps its x and goes down to
    where a leg ``r_min`` long reaches it, where the ray clamp would have put the toe past it."""
    hip, r_min = (0.44, 0.20), 0.12
    assert within_reach(*hip, 0.47, 0.05, r_min) == 0.05  # 0.15 m away: as given
    tz = within_reach(*hip, 0.475, 0.122, r_min)  # 0.085 m away
    assert math.hypot(0.475 - hip[0], tz - hip[1]) == pytest.approx(r_min)
    assert tz < 0.122
    r, th = leg_target_for_point(*hip, 0.0, 0.475, 0.122, r_min, 0.27)  # the ray clamp
    assert hip[0] + r * math.sin(th) > 0.475 + 0.005  # would put the toe 1.1 cm past the point
    r, th = leg_target_for_point(*hip, 0.0, 0.475, tz, r_min, 0.27)
    assert hip[0] + r * math.sin(th) == pytest.approx(0.475)
