"""Layer 1: the dismount's pieces (eqs. 8-14) on hand-made states, and its segment judge on
hand-made trajectories (no physics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.behaviors.dismount import Dismount, DismountParams
from controllers.anchor import LegDriver
from controllers.templates.slot_hopper import PinnedToePush, ssg_toe_force
from controllers.criteria import (
    DismountLandsUpright, DismountStillWithin, EndsBehindObject, FrontHipUnderLimit, NoObjectContactAfterRelease,
    ObjectStillOnRelease, OnlyToeTipsTouch, TrialView, dismount_landing_tick, front_release_tick, judge,
)
from controllers.guards import Apex, HipHeight, PitchRate, hip_height_bound, hip_limit
from controllers.hybrid import Tick
from controllers.predictions import RearLandingEq14, fall_time, rear_landing_x, rear_landing_x_eq14
from controllers.records import Channel, Outcome, Trajectory, TransitionRecord
from objects import load_object
from pedictl.execution.catalog import get_case
from robots.backend import Observation
from robots.minitaur import constants as C
from robots.minitaur import kinematics as K
from robots.minitaur.constants import LEG_ABBREV
from robots.sagittal import SagittalState

G = C.GRAVITY_MPS2
D = C.HIP_X_M


def tick(**state: float) -> Tick:
    o = Observation()
    s = SagittalState()
    for k, v in state.items():
        setattr(s, k, v)
    return Tick(o=o, s=s)


# -- eqs. 9-10 through the driver ------------------------------------------------------------------


@pytest.mark.parametrize("theta_a", [-0.3, 0.0, 0.45])
def test_ssg_push_is_eq9s_force_at_each_rear_toe_through_the_drivers_jacobian(theta_a: float) -> None:
    """SSG's PinnedToePush as the robot gets it: the driver turns it into motor torques (eq. 10's
    map, J^T); those torques, read back through the leg's Jacobian, are half of eq. 9's
    (-u_x, u_x / mu) at each rear toe, whatever the leg's angle, and the front legs get none of it."""
    assert ssg_toe_force(48.0, 0.5) == (-48.0, 96.0)  # u_z = u_x / mu: pinned at friction mu
    with pytest.raises(ValueError):
        ssg_toe_force(48.0, 0.0)
    o = Observation(phi=0.1)
    for li in range(4):
        o.q[2 * li], o.q[2 * li + 1] = K.motor_angles(0.2, theta_a - o.phi, C.LEG_SIDE[li])
    cmd = PinnedToePush(48.0, 0.5).command(None)
    assert set(cmd.legs) == {1, 3}
    tau = LegDriver().execute(cmd, o)
    for li in (1, 3):
        t00, t01, t10, t11 = K.torque_matrix(o.q[2 * li], o.q[2 * li + 1], C.LEG_SIDE[li], o.phi)
        det = t00 * t11 - t01 * t10
        tl, tr = tau[2 * li], tau[2 * li + 1]
        fx, fz = (t11 * tl - t01 * tr) / det, (-t10 * tl + t00 * tr) / det
        assert (fx, fz) == pytest.approx((-24.0, 48.0))


def test_hip_limits_follow_the_paper() -> None:
    # L2 - 0.1 m of shank above the hip, less a margin: the paper's 0.35 / 0.43 / 0.55 m are margins
    # of 2, 1 and 7 cm.
    assert hip_limit(0.47, 0.02) == pytest.approx(0.35)
    assert hip_limit(0.54, 0.01) == pytest.approx(0.43)
    assert hip_limit(0.72, 0.07) == pytest.approx(0.55)
    for case, limit in (("dismount-stool", 0.35), ("dismount-low-cart", 0.43), ("dismount-high-cart", 0.55)):
        task = get_case(case).make()
        assert [b.name for b in task.behaviors] == ["mount", "dismount"]
        assert task.behaviors[1].front_hip_limit_m == pytest.approx(limit)
        assert task.params()["dismount"]["front_hip_limit_m"] == pytest.approx(limit)
    # An object file's limit without a case value: derived with the margin.
    d = Dismount(DismountParams(front_hip_limit_m=None, hip_limit_margin_m=0.02), load_object("low_cart"))
    assert d.front_hip_limit_m == pytest.approx(0.42)


# -- guards (12), (13), the pitch-rate guard, eq. 14 ---------------------------------------------------------


def test_guard_12_fires_when_the_hip_rises_as_fast_as_the_limit_allows() -> None:
    g = HipHeight(0.35, 10.0)
    # Front hip at z + d sin(phi) = 0.30 m: the bound is sqrt(2 * 10 * 0.05) = 1.0 m/s.
    assert hip_height_bound(0.30, 0.35, 10.0) == pytest.approx(1.0)
    slow = tick(z=0.30, phi=0.0, zd=0.9, phid=0.0)
    fast = tick(z=0.30, phi=0.0, zd=1.1, phid=0.0)
    assert g.margin(slow) == pytest.approx(-0.1) and g.margin(fast) == pytest.approx(0.1)
    # The pitch rate moves the front hip too: zd_f = zd + d cos(phi) phid.
    assert g.margin(tick(z=0.30, phi=0.0, zd=0.9, phid=1.0)) == pytest.approx(-0.1 + D)
    # At or above the limit any rise fires it.
    assert g.fires(tick(z=0.36, phi=0.0, zd=0.01))


def test_guard_13_and_the_pitch_rate_guard() -> None:
    apex = Apex()
    assert not apex.fires(tick(zd=0.5, phi=0.0, phid=0.0))
    assert apex.fires(tick(zd=-0.01, phi=0.0, phid=0.0))
    # The COM still rises at the front hip's apex when the body pitches nose-down.
    assert apex.fires(tick(zd=0.8, phi=0.0, phid=-4.0))
    pr = PitchRate(3.0)
    assert not pr.fires(tick(phid=-2.9)) and pr.fires(tick(phid=-3.1))


def test_eq14_reset_both_forms_on_a_hand_made_state() -> None:
    # Body at x 0, z 0.30, level, flying back at 1 m/s and rising at 0.5 m/s (COM).
    k = tick(x=0.0, z=0.30, phi=0.0, com_xd=-1.0, com_zd=0.5)
    r_r, th = 0.20, -0.30
    recs = {p.quantity: p.predicted for p in RearLandingEq14(lambda k: (r_r, th)).predict(k)}
    hip_x, hip_z = -D, 0.30
    h = hip_z - r_r * math.cos(th)
    printed = hip_x + r_r * math.sin(th) - 1.0 * math.sqrt(2.0 / G * h)
    t = (0.5 + math.sqrt(0.25 + 2 * G * h)) / G
    ours = hip_x + r_r * math.sin(th) - 1.0 * t
    assert recs["rear_toe_landing_x_eq14"] == pytest.approx(printed)
    assert recs["rear_toe_landing_x"] == pytest.approx(ours)
    assert rear_landing_x(hip_x, -1.0, 0.5, hip_z, r_r, th) == pytest.approx(ours)
    assert rear_landing_x_eq14(-1.0, hip_z, r_r, th) == pytest.approx(-math.sqrt(2.0 / G * h))
    assert fall_time(0.5, hip_z, r_r, th) == pytest.approx(t)
    # With zd0 = 0 the two forms agree; rising, ours flies longer (lands further back).
    k0 = tick(x=0.0, z=0.30, phi=0.0, com_xd=-1.0, com_zd=0.0)
    r0 = [p.predicted for p in RearLandingEq14(lambda k: (r_r, th)).predict(k0)]
    assert r0[0] == pytest.approx(r0[1])
    assert recs["rear_toe_landing_x"] < recs["rear_toe_landing_x_eq14"]


def test_the_graph_declares_the_papers_edges() -> None:
    d = Dismount(DismountParams(), load_object("stool"))
    g = d.system.describe()
    edges = {(e["src"], e["dst"], e["guard"]): e.get("prediction") for e in g["transitions"]}
    assert ("DSS", "SSG", "G_hip_height") in edges
    assert edges[("SSG", "A", "G_apex")] == "R_SSG_DSG"
    assert edges[("SSG", "A", "G_pitch_rate")] == "R_SSG_DSG"
    assert g["modes"]["DSS"]["contact"] == "(1,2)" and g["modes"]["SSG"]["contact"] == "(1,0)"
    assert g["modes"]["A"]["contact"] == "(0,0)" and g["modes"]["LAND"]["contact"] == "(1,1)"
    with pytest.raises(NotImplementedError):
        d.scene(np.random.default_rng(0))


# -- the segment judge on hand-made trajectories ---------------------------------------------------------

N = 2000  # 1 ms ticks
INFO = {"contact_link_bits": {"3": "lower_leg_front_rightR_link", "31": "base_chassis_link"}}
FACE_OBJ_X = -0.30  # object-frame near outer face
OBJ_X = 0.70  # the face at world x 0.40


def dismount_like(**override: np.ndarray) -> dict[str, np.ndarray]:
    """A clean dismount: grasp to 0.40 s (front toes on the object), rear stance to 0.50 s, flight
    0.50-0.75 s, landing behind the object and still from 1.0 s."""
    t = np.arange(N) * 0.001
    grasp = t < 0.40
    flight = (t >= 0.50) & (t < 0.75)
    x = np.where(t < 0.40, 0.28, np.where(t < 0.75, 0.28 - 1.0 * (t - 0.40), -0.07))
    z = np.where(flight, 0.30, 0.24)
    ch = {"t": t, "x": x, "y": np.zeros(N), "z": z, "phi": np.full(N, 0.1), "roll": np.zeros(N),
          "xd": np.where((t >= 0.40) & (t < 1.0), -1.0, 0.0), "yd": np.zeros(N), "zd": np.zeros(N),
          "ground_contact_links": np.zeros(N, np.int64), "object_contact_links": np.zeros(N, np.int64),
          "object_contact_z_max": np.where(grasp, 0.08, 0.0),
          "obj_x": np.full(N, OBJ_X), "obj_y": np.zeros(N), "obj_yaw": np.zeros(N)}
    for j, a in enumerate(LEG_ABBREV):
        front = a in ("FL", "FR")
        if front:
            ch[f"toe_object.{a}"] = grasp
            ch[f"toe_ground.{a}"] = t >= 0.75
            ch[f"toe_z.{a}"] = np.where(grasp, 0.08, np.where(t < 0.75, 0.15, 0.0))
        else:
            ch[f"toe_object.{a}"] = np.zeros(N, bool)
            ch[f"toe_ground.{a}"] = ~flight
            ch[f"toe_z.{a}"] = np.where(flight, 0.05, 0.0)
        ch[f"toe_x.{a}"] = x + (0.2 if front else -0.25)
        ch[f"toe_object_fx.{a}"] = np.where(grasp & front, 1.0, 0.0)
    ch.update(override)
    return ch


def dview(ch: dict[str, np.ndarray]) -> TrialView:
    traj = Trajectory([Channel(k, "", v) for k, v in ch.items()])
    trs = [TransitionRecord(0.20, "PRE", "DSS", "pre_done", {}), TransitionRecord(0.40, "DSS", "SSG", "G_hip_height", {}),
           TransitionRecord(0.50, "SSG", "A", "G_pitch_rate", {}), TransitionRecord(0.75, "A", "LAND", "touchdown", {})]
    return TrialView(traj, trs, [], False, INFO)


def criteria(limit: float = 0.35) -> list:
    return [FrontHipUnderLimit(limit, 0.47), ObjectStillOnRelease(), NoObjectContactAfterRelease(),
            OnlyToeTipsTouch(surfaces=("ground",)), EndsBehindObject(FACE_OBJ_X), DismountLandsUpright(),
            DismountStillWithin()]


def test_a_clean_dismount_passes_every_criterion_and_records_its_metrics() -> None:
    v = dview(dismount_like())
    j = judge(criteria(), v)
    assert j.outcome is Outcome.SUCCESS, j.reasons
    zf = 0.30 + D * math.sin(0.1)
    assert j.metrics["front_hip_peak_m"] == pytest.approx(zf)
    assert j.metrics["front_hip_limit_m"] == 0.35
    assert j.metrics["front_hip_margin_m"] == pytest.approx(0.35 - zf)
    assert j.metrics["peak_object_force_x_N"] == pytest.approx(2.0)  # two front toes, 1 N each
    assert front_release_tick(v) == 400
    assert dismount_landing_tick(v) == 750
    # The robot's front at the end: the nose (front hip, 0.21 m ahead) ahead of the front toes.
    assert j.metrics["end_clearance_m"] == pytest.approx(0.40 - max(-0.07 + 0.2, -0.07 + D * math.cos(0.1)))


def broken(**override: np.ndarray) -> list[str]:
    return judge(criteria(), dview(dismount_like(**override))).reasons


def test_each_criterion_can_fail_and_every_broken_one_is_listed() -> None:
    t = np.arange(N) * 0.001
    # The front hip above the limit.
    assert any("above the limit" in r for r in broken(z=np.where((t > 0.55) & (t < 0.6), 0.40, 0.24)))
    # A link on the upper shelf / seat (contact at L2).
    zc = np.where(t < 0.40, 0.08, 0.0)
    zc[300] = 0.47
    assert any("upper shelf/seat" in r for r in broken(object_contact_z_max=zc))
    # The object dragged 4 cm, or turned 6 deg.
    assert any("object moved 4.0 cm" in r for r in broken(obj_x=np.where(t < 0.3, OBJ_X, OBJ_X + 0.04)))
    assert any("turned" in r for r in broken(obj_yaw=np.where(t < 0.3, 0.0, math.radians(6.0))))
    # After the release a link touches the object.
    ocl = np.zeros(N, np.int64)
    ocl[700:720] = 1 << 3
    assert any("after the front toes' lift-off" in r and "lower_leg_front_rightR_link" in r
               for r in broken(object_contact_links=ocl))
    # The front toes never leave the object.
    assert any("never left the object" in r for r in broken(**{"toe_object.FL": np.ones(N, bool)}))
    # The chassis on the ground.
    gcl = np.zeros(N, np.int64)
    gcl[800:900] = 1 << 31
    assert any("base_chassis_link touched the ground" in r for r in broken(ground_contact_links=gcl))
    # Ends in front of the near face, or with a toe up.
    assert any("does not end behind" in r for r in broken(x=np.full(N, 0.28)))
    assert any("not on the ground" in r for r in broken(**{"toe_ground.RL": np.where(t < 1.5, t < 0.5, False)}))
    # Not upright after landing, not still within 2 s.
    assert any("did not land upright" in r for r in broken(phi=np.where(t > 0.8, 0.6, 0.1)))
    assert any("roll" in r for r in broken(roll=np.where(t > 0.8, 0.35, 0.0)))
    assert any("still moving at the end" in r for r in broken(xd=np.where(t > 0.4, -0.2, 0.0)))
    # Several at once: all listed.
    many = broken(obj_x=np.where(t < 0.3, OBJ_X, OBJ_X + 0.04), phi=np.where(t > 0.8, 0.6, 0.1),
                  ground_contact_links=gcl)
    assert len(many) >= 3


def test_the_criteria_thresholds_are_class_constants() -> None:
    assert FrontHipUnderLimit.SHELF_TOL_M == 0.01
    assert ObjectStillOnRelease.SHIFT_M == 0.03 and ObjectStillOnRelease.TURN_RAD == pytest.approx(math.radians(5))
    assert DismountLandsUpright.PITCH_RAD == 0.5 and DismountLandsUpright.ROLL_RAD == 0.3
    assert DismountStillWithin.WITHIN_S == 2.0
    names = {c.name for c in Dismount(DismountParams(), load_object("stool")).criteria()}
    assert names == {"front_hip_under_limit", "object_undisturbed", "no_object_contact_after_release",
                     "only_toe_tips_touch", "ends_behind_object", "lands_upright", "still_within"}


def test_landing_damps_the_toes_of_legs_in_stance_only() -> None:
    """LAND's toe damping (PairwiseLanding with a ToeDamping): the fore-aft force goes to the
    toes of the legs in stance, not to a pair still holding its flight posture."""
    from controllers.commands import Posture
    from controllers.templates.landing import PairwiseLanding, ToeDamping
    from controllers.templates.stance import StanceGains

    land = PairwiseLanding(Posture(0.2, 0.0), Posture(0.2, -0.3), 0.18, StanceGains(), 0.38, 0.05, 0.02, 0.02,
                           ToeDamping(10.0))
    k = tick(z=0.2)
    k.t = 1.0
    land.reset(k)
    k.o.toe_contact[:] = [True, False, True, False]  # the front pair down, the rear one in the air
    k.landed = [True, True]  # both pairs have touched something since the mode began (ToeDamping damps both)
    assert land.command(k).toe_fx == {}  # no previous toe position yet
    k.t += 0.001
    for li in range(4):
        k.o.toe_pos[li][0] += 0.001  # every toe slides forward at 1 m/s
    cmd = land.command(k)
    assert cmd.stance is not None and cmd.stance.pairs() == (True, False)
    assert cmd.toe_fx == {0: pytest.approx(10.0), 2: pytest.approx(10.0)}
    assert set(cmd.legs) == {1, 3}  # the rear pair holds its posture, undamped
    plain = PairwiseLanding(Posture(0.2, 0.0), Posture(0.2, -0.3), 0.18, StanceGains(), 0.38, 0.05, 0.02, 0.02)
    plain.reset(k)
    assert plain.command(k).toe_fx == {}
