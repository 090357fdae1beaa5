"""Layer 1: success criteria on hand-made trajectories (no physics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.behaviors.mount import GraspAtEnd, GraspHeld
from controllers.criteria import (
    LandsUpright, ObjectUndisturbed, OnlyToeTipsTouch, RollUpright, StillWithin, TakeoffInBasin, TrialView, judge,
)
from controllers.records import BASIN_STATE_KEYS, Channel, Outcome, Trajectory, TransitionRecord
from robots.minitaur.constants import LEG_ABBREV

N = 1000  # ticks, 1 ms each
INFO = {"contact_link_bits": {"31": "base_chassis_link", "3": "lower_leg_front_rightR_link"}}


def hop_like(**override: np.ndarray) -> dict[str, np.ndarray]:
    """A hop: stance to 0.30 s, flight 0.30-0.55 s, landing and still after 0.70 s."""
    t = np.arange(N) * 0.001
    flight = (t >= 0.30) & (t < 0.55)
    ch = {"t": t, "x": 0.5 * t, "phi": np.zeros(N), "roll": np.zeros(N), "yd": np.zeros(N),
          "xd": np.where(t < 0.7, 0.65, 0.0), "zd": np.where(t < 0.7, 0.3, 0.0),
          "com_xd": np.where(t < 0.7, 0.65, 0.0), "com_zd": np.where(t < 0.30, 1.5, 0.0),
          "com_z": np.where(flight, 0.2 + 0.1 * np.sin(np.pi * (t - 0.3) / 0.25), 0.2),
          "ground_contact_links": np.zeros(N, np.int64), "object_contact_links": np.zeros(N, np.int64),
          "obj_x": np.full(N, 1.0), "obj_y": np.zeros(N), "obj_yaw": np.zeros(N),
          "obj_xd": np.zeros(N), "obj_yd": np.zeros(N)}
    for a in LEG_ABBREV:
        ch[f"toe_ground.{a}"] = ~flight
        ch[f"toe_object.{a}"] = np.zeros(N, bool)
        ch[f"toe_z.{a}"] = np.where(flight, 0.05, 0.0)
    ch.update(override)
    return ch


def view(ch: dict[str, np.ndarray], transitions=None, truncated=False) -> TrialView:
    traj = Trajectory([Channel(k, "", v) for k, v in ch.items()])
    trs = transitions if transitions is not None else [
        TransitionRecord(0.10, "CROUCH", "DSG", "settled", {}), TransitionRecord(0.299, "DSG", "A", "G_DSG_A", AIM)]
    return TrialView(traj, trs, [], truncated, INFO)


TAKEOFF = TakeoffInBasin("DSG", "G_DSG_A", (0.05, 0.1, 0.1))
#: The basin's centre as the basin guard records it with DSG's exit.
AIM = dict(zip(BASIN_STATE_KEYS, (0.0, 0.65, 1.5)))


def test_takeoff_in_basin_holds_and_records_liftoff_and_apex() -> None:
    v = view(hop_like())
    assert TAKEOFF.check(v) == []
    assert v.metrics["liftoff_t_s"] == pytest.approx(0.30)
    assert v.metrics["apex_rise_m"] == pytest.approx(0.1, abs=1e-3)
    assert v.metrics["apex_rise_target_m"] == pytest.approx(1.5 ** 2 / (2 * 9.81))


def test_takeoff_outside_the_basin_or_never_reached_is_named() -> None:
    slow = hop_like(com_zd=np.where(np.arange(N) < 300, 1.3, 0.0))
    assert "outside the basin" in TAKEOFF.check(view(slow))[0]
    other = [TransitionRecord(0.10, "CROUCH", "DSG", "settled", {}), TransitionRecord(0.299, "DSG", "A", "stroke_end", AIM)]
    assert TAKEOFF.check(view(hop_like(), other)) == ["guard (5) not reached before lift-off (DSG ended on stroke_end)"]
    late = [TransitionRecord(0.10, "CROUCH", "DSG", "settled", {}), TransitionRecord(0.35, "DSG", "A", "G_DSG_A", AIM)]
    assert "lift-off happened before guard (5)" in TAKEOFF.check(view(hop_like(), late))
    # The verdict is the record's: the basin's centre comes from DSG's recorded exit.
    elsewhere = [TransitionRecord(0.10, "CROUCH", "DSG", "settled", {}),
                 TransitionRecord(0.299, "DSG", "A", "G_DSG_A", {**AIM, "basin_zd_mps": 1.8})]
    assert "outside the basin" in TAKEOFF.check(view(hop_like(), elsewhere))[0]
    unrecorded = [TransitionRecord(0.10, "CROUCH", "DSG", "settled", {}), TransitionRecord(0.299, "DSG", "A", "G_DSG_A", {})]
    assert "no basin targets" in TAKEOFF.check(view(hop_like(), unrecorded))[0]


def test_only_toe_tips_may_touch_anything_over_the_whole_trial() -> None:
    ok = view(hop_like())
    assert OnlyToeTipsTouch().check(ok) == []
    mask = np.zeros(N, np.int64)
    mask[820:870] = 1 << 31  # the chassis strikes the object after landing: still a failure
    v = view(hop_like(object_contact_links=mask))
    reasons = OnlyToeTipsTouch().check(v)
    assert reasons == ["base_chassis_link touched the object (50 ticks, first at t = 0.820 s)"]
    shank = np.zeros(N, np.int64)
    shank[-5:] = 1 << 3  # a shank on the ground at the end
    reasons = OnlyToeTipsTouch().check(view(hop_like(ground_contact_links=shank)))
    assert any("lower_leg_front_rightR_link touched the ground" in r for r in reasons)
    assert any(r.startswith("at the end lower_leg_front_rightR_link still touches the ground") for r in reasons)


def test_landing_criteria() -> None:
    assert LandsUpright().check(view(hop_like())) == [] and StillWithin().check(view(hop_like())) == []
    tipped = hop_like(phi=np.where(np.arange(N) > 600, 0.6, 0.0))
    assert "did not land upright" in LandsUpright().check(view(tipped))[0]
    moving = hop_like(xd=np.full(N, 0.2))
    assert "still moving at the end" in StillWithin().check(view(moving))[0]
    rolled = hop_like(roll=np.where(np.arange(N) == 10, 0.31, 0.0))
    assert RollUpright().check(view(rolled)) == ["the body rolled 0.31 rad (limit 0.3 rad)"]


def test_object_undisturbed() -> None:
    pushed = hop_like(obj_x=1.0 + np.linspace(0, 0.04, N))
    v = view(pushed)
    assert ObjectUndisturbed().check(v) == ["the object moved 4.0 cm (limit 3 cm)"]
    assert v.metrics["object_shift_max_m"] == pytest.approx(0.04)
    turned = hop_like(obj_yaw=np.linspace(0, math.radians(6), N))
    assert "turned 6.0 deg" in ObjectUndisturbed().check(view(turned))[0]


def test_judge_lists_every_broken_criterion_and_truncation_wins() -> None:
    bad = hop_like(roll=np.full(N, 0.4), obj_x=np.linspace(1.0, 1.1, N))
    j = judge([RollUpright(), ObjectUndisturbed()], view(bad))
    assert j.outcome is Outcome.FAILURE and len(j.reasons) == 2
    j = judge([RollUpright()], view(hop_like(), truncated=True))
    assert j.outcome is Outcome.TRUNCATED and j.reasons[0].startswith("time limit")
    assert judge([RollUpright()], view(hop_like())).outcome is Outcome.SUCCESS


def test_grasp_criteria_on_a_hand_made_grasp() -> None:
    class Box:
        def contains(self, x, y, z):
            return 0.0 <= x <= 0.1

    ch = hop_like()
    for a in ("FL", "FR"):
        ch[f"toe_object.{a}"] = np.arange(N) > 600
        ch[f"toe_x.{a}"] = np.full(N, 1.05)
        ch[f"toe_y.{a}"] = np.zeros(N)
    ch["obj_z"] = np.zeros(N)
    trs = [TransitionRecord(0.6, "A", "DSS", "both_touchdown", {}), TransitionRecord(0.95, "DSS", "HELD", "grasp_held", {})]
    v = view(ch, trs)
    assert GraspAtEnd(Box()).check(v) == []
    reasons = GraspHeld().check(v)
    assert reasons == ["the grasp lasted 0.40 s, less than 1 s",
                       "in the last 1 s a front toe touched the object only 40 % of the time"]
    timeout = [TransitionRecord(0.6, "A", "DSS", "both_touchdown", {}), TransitionRecord(0.95, "DSS", "HELD", "grasp_timeout", {})]
    assert GraspHeld().check(view(ch, timeout)) == ["the grasp was never closed and held (ended on grasp_timeout)"]
    ch["toe_x.FR"] = np.full(N, 1.2)  # outside the cage
    assert "FR are not on the object inside its cage" in GraspAtEnd(Box()).check(view(ch, trs))[0]


def test_criteria_thresholds_are_recorded_constants() -> None:
    assert ObjectUndisturbed().thresholds() == {"SHIFT_M": 0.03, "TURN_RAD": math.radians(5.0)}
    assert GraspHeld().thresholds()["CONTACT_FRAC"] == 0.9
