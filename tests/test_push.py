"""Layer 1-2: the push's library pieces (ramp, guards, carry stance, swing step), its criteria
on hand-made trajectories, the behavior's plan and the task hand-over, without physics."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from controllers.behaviors.push import Push, PushParams
from controllers.behaviors.task import NOT_REACHED
from controllers.criteria import (
    ObjectOnWheels, ObjectPushedTo, ToesInCageThroughout, TrialView, UprightThroughout, motor_work,
)
from controllers.guards import Elapsed, InPhase, LegTouchdown
from controllers.hybrid import Region, Tick
from controllers.records import Channel, SegmentRecord, Trajectory
from controllers.templates.carry import CarryStance, SwingStep
from controllers.templates.ramp import TrapezoidRamp, trapezoid, trapezoid_duration
from controllers.templates.stance import StanceGains
from pedictl.execution.catalog import get_case
from robots.minitaur import constants as C

# -- the ramp ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("d, v, a", [(0.16, 0.2, 0.5), (0.02, 0.2, 0.5), (-0.16, 0.2, 0.5), (1.0, 0.1, 2.0)])
def test_trapezoid_is_rest_to_rest_within_its_speed_and_acceleration(d, v, a) -> None:
    T = trapezoid_duration(d, v, a)
    ts = np.linspace(0.0, T, 2001)
    prof = np.array([trapezoid(d, v, a, t) for t in ts])
    assert prof[0] == pytest.approx([0.0, 0.0, a * math.copysign(1, d)], abs=1e-12)
    assert prof[-1][0] == pytest.approx(d) and prof[-1][1] == pytest.approx(0.0, abs=1e-9)
    assert np.abs(prof[:, 1]).max() <= v + 1e-12 and np.abs(prof[:, 2]).max() <= a + 1e-12
    # the velocity is the position's derivative; monotone along the sign of d
    assert np.allclose(np.gradient(prof[:, 0], ts), prof[:, 1], atol=a * (ts[1] - ts[0]) * 2)
    assert (np.diff(prof[:, 0]) * math.copysign(1, d) >= -1e-12).all()
    assert trapezoid(d, v, a, T + 5.0)[0] == pytest.approx(d)  # holds at the end


def test_trapezoid_durations_and_bad_limits() -> None:
    assert trapezoid_duration(0.16, 0.2, 0.5) == pytest.approx(1.2)  # 0.4 s up, 0.4 cruise, 0.4 down
    assert trapezoid_duration(0.02, 0.2, 0.5) == pytest.approx(2 * math.sqrt(0.02 / 0.5))  # a triangle
    assert trapezoid_duration(0.0, 0.2, 0.5) == 0.0
    with pytest.raises(ValueError):
        trapezoid(0.1, 0.0, 0.5, 0.0)
    with pytest.raises(ValueError):
        TrapezoidRamp(lambda k: 0.1, 0.2, -1.0)


def _tick(t=0.0, x=0.0, toes=None, contact=(True, True, True, True), xd=0.0):
    toes = toes or [[0.40, 0.1, 0.08], [0.0, 0.1, 0.0], [0.40, -0.1, 0.08], [0.0, -0.1, 0.0]]
    s = SimpleNamespace(x=x, z=0.2, phi=0.1, xd=xd, zd=0.0, phid=0.0,
                        hip=lambda front: (x + (0.2 if front else -0.2), 0.2))
    return Tick(o=SimpleNamespace(toe_pos=toes, toe_contact=list(contact)), s=s, t=t)


def test_a_ramp_starts_where_the_body_is_on_entry() -> None:
    ramp = TrapezoidRamp(lambda k: -0.16, 0.2, 0.5)
    ramp.reset(_tick(t=3.0, x=0.25))
    assert ramp.x_target(_tick(t=3.0)) == pytest.approx(0.25)
    assert ramp.x_target(_tick(t=3.0 + ramp.duration())) == pytest.approx(0.09)
    assert ramp.at(_tick(t=3.6))[1] == pytest.approx(-0.2)


# -- guards -----------------------------------------------------------------------------------------


def test_elapsed_times_from_its_own_reset_with_a_length_chosen_late() -> None:
    length = [1.0]
    g = Elapsed(lambda k: length[0], "stroke_done")
    g.reset(_tick(t=5.0))
    assert not g.fires(_tick(t=5.9))
    length[0] = 0.5  # chosen after the guard's reset (the template resets after the guards)
    assert g.fires(_tick(t=5.6)) and g.name == "stroke_done"
    assert Elapsed(0.2).fires(Tick(t=0.3))


def test_leg_touchdown_waits_its_delay_and_reads_one_leg() -> None:
    g = LegTouchdown(1, after_s=0.01)
    g.reset(_tick(t=1.0))
    assert not g.fires(_tick(t=1.005))  # touching, but too early
    assert g.fires(_tick(t=1.02))
    assert not g.fires(_tick(t=1.02, contact=(True, False, True, True)))  # its partner touching does not count


def test_in_phase_reads_the_region_and_refuses_an_unknown_phase() -> None:
    r = Region("r", ("A", "B"), [])
    g = InPhase(r, "B")
    assert not g.fires(Tick())
    r.current = "B"
    assert g.fires(Tick())
    with pytest.raises(ValueError):
        InPhase(r, "C")


# -- the swing step and the carry stance -------------------------------------------------------------


def test_swing_step_lifts_swings_and_lowers_to_its_foothold() -> None:
    step = SwingStep(1, ahead_m=0.06, clear_m=0.04)
    toes = [[0.40, 0.1, 0.08], [-0.25, 0.1, 0.0], [0.40, -0.1, 0.08], [-0.25, -0.1, 0.0]]
    step.reset(_tick(t=0.0, toes=toes))
    assert step.x_place == pytest.approx(-0.2 + 0.06)  # 6 cm ahead of the rear hip
    assert step.point(_tick(t=0.001, toes=toes)) == pytest.approx((-0.25, 0.04))  # LIFT: straight up
    toes[1] = [-0.25, 0.1, 0.035]
    assert step.point(_tick(t=0.03, toes=toes)) == pytest.approx((-0.14, 0.04))  # SWING at height
    toes[1] = [-0.145, 0.1, 0.04]
    assert step.region.current == "SWING"
    p = step.posture(_tick(t=0.05, toes=toes))  # already over the foothold: LOWER, 2 cm into the ground
    assert step.region.current == "LOWER"
    assert p.r == pytest.approx(math.hypot(0.06, 0.22)) and p.theta_a == pytest.approx(math.atan2(0.06, 0.22))
    step.point(_tick(t=0.07, toes=toes, contact=(True, True, True, True)))
    assert step.region.current == "DOWN"
    with pytest.raises(ValueError):
        SwingStep(0, 0.06, 0.04)  # a front leg holds the object


def test_carry_stance_pushes_through_the_cage_and_asks_the_rear_toes_for_it() -> None:
    ramp = TrapezoidRamp(lambda k: 0.16, 0.2, 0.5)
    gains = StanceGains(kz=200.0, dz=30.0, kx=60.0, dx=15.0)
    tpl = CarryStance(ramp, gains, lambda k: 0.2, lambda k: 0.1, 0.35, 300.0, 30.0, 8.0, f_min=(10.0, 2.0))
    tpl.reset(_tick(t=0.0))
    cmd = tpl.command(_tick(t=0.0))
    st = cmd.stance
    assert st.mu == (0.0, 0.35) and st.f_min == (10.0, 2.0) and st.lifted == () and st.yaw_pairs == (False, True)
    # 0.4 s in the ramp is 4 cm ahead and at 0.2 m/s; toes and body left behind: the hold pushes forward
    cmd = tpl.command(_tick(t=0.4))
    push = tpl.push_n
    assert 0.0 < push <= 16.0 and all(fx == pytest.approx(-push / 2) for fx in cmd.toe_fx.values())
    fx = cmd.stance.wrench[0]
    assert fx == pytest.approx(C.MASS_KG * (60.0 * 0.04 + 15.0 * 0.2 + 0.0) + push, rel=1e-6)
    # with a step: the stepping leg is lifted out of the QP and follows the step's posture
    step = SwingStep(3, 0.06, 0.04)
    tpl2 = CarryStance(TrapezoidRamp(lambda k: 0.0, 0.2, 0.5), gains, lambda k: 0.2, lambda k: 0.1, 0.35,
                       300.0, 30.0, 8.0, step=step)
    tpl2.reset(_tick(t=1.0))
    cmd = tpl2.command(_tick(t=1.001))
    assert cmd.stance.lifted == (3,) and set(cmd.legs) == {3} and cmd.stance.yaw_pairs == (False, False)


# -- criteria on hand-made trajectories -------------------------------------------------------------


def _traj(n=200, along=0.5, lateral=0.0, turn_rad=0.0, yaw=0.0, dz=0.0, toe_dx=0.0, contact=1.0, phi=0.2):
    """The object moving ``along`` the heading ``yaw`` (and ``lateral`` across it) and turning,
    the front toes riding in its cage (``toe_dx`` shifts them out along x at the last tick)."""
    t = np.arange(n) * 0.001
    u = np.linspace(0.0, 1.0, n)
    c, s = math.cos(yaw), math.sin(yaw)
    ox, oy = 1.0 + (c * along - s * lateral) * u, (s * along + c * lateral) * u
    ch = {"t": t, "yaw": np.full(n, yaw), "obj_x": ox, "obj_y": oy, "obj_z": np.full(n, 0.1) + dz * u,
          "obj_yaw": yaw + turn_rad * u, "phi": np.full(n, phi), "roll": np.zeros(n)}
    for a, y in (("FL", 0.1), ("FR", -0.1)):
        ch[f"toe_x.{a}"] = ox - 0.2 + np.where(u == 1.0, toe_dx, 0.0)
        ch[f"toe_y.{a}"] = oy + y
        ch[f"toe_z.{a}"] = np.full(n, 0.08)
    for j, a in enumerate(C.LEG_ABBREV):
        ch[f"toe_object.{a}"] = (np.arange(n) < contact * n) if a in ("FL", "FR") else np.zeros(n, bool)
        ch[f"toe_ground.{a}"] = np.zeros(n, bool) if a in ("FL", "FR") else np.ones(n, bool)
    ch["ground_contact_links"] = ch["object_contact_links"] = np.zeros(n, np.int64)
    for i, name in enumerate(C.MOTOR_NAMES):
        m = name.replace("motor_", "").replace("_joint", "")
        ch[f"tau.{m}"], ch[f"qd.{m}"] = np.full(n, 2.0 if i < 2 else 0.0), np.full(n, -3.0)
    return TrialView(Trajectory([Channel(k, "", v) for k, v in ch.items()]), [], [], False)


def test_object_pushed_to_accepts_the_goal_band_along_any_heading() -> None:
    for yaw in (0.0, 0.7):
        v = _traj(along=0.53, yaw=yaw)
        assert ObjectPushedTo(0.5).check(v) == []
        assert v.metrics["push_err_m"] == pytest.approx(0.03) and v.metrics["push_lateral_max_m"] == pytest.approx(0.0, abs=1e-9)
    assert ObjectPushedTo(-0.3).check(_traj(along=-0.28)) == []


@pytest.mark.parametrize("kw, words", [(dict(along=0.44), "from the goal"), (dict(lateral=0.06), "drifted"),
                                       (dict(turn_rad=math.radians(11)), "turned")])
def test_object_pushed_to_names_what_broke(kw, words) -> None:
    reasons = ObjectPushedTo(0.5).check(_traj(**kw))
    assert len(reasons) == 1 and words in reasons[0]


def test_object_on_wheels_and_upright() -> None:
    assert ObjectOnWheels().check(_traj(dz=0.005)) == []
    assert "off its wheels" in ObjectOnWheels().check(_traj(dz=0.02))[0]
    assert UprightThroughout().check(_traj()) == []
    assert "not upright" in UprightThroughout().check(_traj(phi=0.55))[0]


def test_toes_in_cage_every_tick_and_mostly_touching() -> None:
    def inside(toe, pose):  # a 10 cm box behind the object's centre, in its frame
        dx = (toe[0] - pose[0]) * math.cos(pose[3]) + (toe[1] - pose[1]) * math.sin(pose[3])
        return -0.25 <= dx <= -0.15

    crit = ToesInCageThroughout(inside)
    assert crit.check(_traj()) == []
    out = crit.check(_traj(toe_dx=0.1))  # one tick out is enough
    assert len(out) == 2 and "left the object's cage (1 ticks" in out[0]
    v = _traj(contact=0.8)
    assert any("80 %" in r for r in crit.check(v)) and v.metrics["object_contact_frac.FL"] == pytest.approx(0.8)


def test_motor_work_integrates_the_absolute_power() -> None:
    v = _traj(n=1001)
    assert motor_work(v) == pytest.approx(2 * 6.0 * 1.0)  # two motors at |2 N*m x 3 rad/s| for 1 s


# -- the behavior ---------------------------------------------------------------------------------------


def _push(**kw) -> Push:
    from objects import load_object

    return Push(PushParams(**kw), load_object("low_cart"))


def test_strokes_cover_what_is_left_and_the_handover_carries_the_travel() -> None:
    b = _push()
    b.take_over(SimpleNamespace(obj_x=0.70))
    b._settle(_tick())
    assert b.goal_x() == pytest.approx(0.9)
    assert b.stroke(_tick()) == pytest.approx(b.p.stroke_m)
    toes = [[0.85, 0.1, 0.08], [0.0, 0.1, 0.0], [0.85, -0.1, 0.08], [0.0, -0.1, 0.0]]
    assert b.stroke(_tick(toes=toes)) == pytest.approx(0.05)
    b.plan.toe_x = 0.85
    assert b.obj_x == pytest.approx(0.70 + 0.45)  # the dismount plans from where the object now is
    back = _push(push_m=-0.3)
    back._settle(_tick())
    assert back.direction == -1 and back.stroke(_tick()) == pytest.approx(-back.p.stroke_m)


def test_the_graph_is_declared_on_the_library() -> None:
    b = _push()
    g = b.system.describe()
    assert set(g["modes"]) == {"SETTLE", "STEP_A", "STEP_B", "PUSH", "STOP", "HELD"}
    assert {(e["src"], e["dst"], e["guard"]) for e in g["transitions"]} >= {
        ("PUSH", "STOP", "pushed_far"), ("PUSH", "STEP_A", "stroke_done"), ("STEP_B", "PUSH", "step_done")}
    assert set(g["regions"]) == {"step_RL", "step_RR"}
    import inspect
    import controllers.behaviors.push as mod

    assert len(inspect.getsource(mod).splitlines()) <= 200


def test_rearrange_cases_take_push_parameters_with_their_bounds() -> None:
    from pedictl.execution.catalog import BadOverride
    from pedictl.execution.validate import BadParameterValue, check_value

    case = get_case("rearrange-low-cart")
    assert case.resolve({"push.push_m": "1.0"})["push.push_m"] == 1.0
    task = case.make(case.resolve({"push.push_m": "0.25"}))
    assert [b.name for b in task.behaviors] == ["mount", "push", "dismount"]
    assert task.behaviors[1].p.push_m == 0.25
    with pytest.raises(BadOverride):
        case.resolve({"push_m": "1.0"})  # the push's own parameters are push.KEY
    with pytest.raises(BadParameterValue):
        check_value("push.push_m", 3.0, case.bounds)


def test_a_failed_push_leaves_the_dismount_not_reached() -> None:
    case = get_case("rearrange-stool")
    task = case.make()
    task.i = 1  # the mount succeeded; the push ends without moving the object
    task.segments = [SegmentRecord("mount", "mount", 0.0, 2.6, "success", "", {}, [], [])]
    task._obs = None
    v = _traj(along=0.0)
    assert task.next_segment(v.traj) is False
    j = task.judge(v.traj, [], [], False)
    assert [s.outcome for s in task.segments] == ["success", "failure", NOT_REACHED]
    assert j.reason.startswith("push: ") and j.reason.endswith("dismount: not reached")


def test_the_body_follows_the_front_toes_toward_the_set_distance() -> None:
    b = _push(toes_ahead_m=0.175)
    b._settle(_tick(x=0.25))  # toes 0.40: 0.15 ahead of the body at SETTLE
    assert b.body_x(_tick()) == pytest.approx(0.40 - 0.15)
    half = [[0.65, 0.1, 0.08], [0.0, 0.1, 0.0], [0.65, -0.1, 0.08], [0.0, -0.1, 0.0]]
    assert b.body_x(_tick(toes=half)) == pytest.approx(0.65 - 0.1625)  # half-way: half-way to 0.175
    done = [[0.95, 0.1, 0.08], [0.0, 0.1, 0.0], [0.95, -0.1, 0.08], [0.0, -0.1, 0.0]]
    assert b.body_x(_tick(toes=done)) == pytest.approx(0.95 - 0.175)
    keep = _push(toes_ahead_m=None)
    keep._settle(_tick(x=0.25))
    assert keep.body_x(_tick(toes=done)) == pytest.approx(0.95 - 0.15)


def test_carry_stance_servoes_a_given_body_reference_with_the_ramps_feedforward() -> None:
    gains = StanceGains(kz=200.0, dz=30.0, kx=60.0, dx=15.0)
    tpl = CarryStance(TrapezoidRamp(lambda k: 0.16, 0.2, 0.5), gains, lambda k: 0.2, lambda k: 0.1, 0.35,
                      0.0, 0.0, 8.0, x_ref=lambda k: 0.03, on_reset=lambda k: seen.append(k.t))
    seen: list[float] = []
    tpl.reset(_tick(t=0.0))
    assert seen == [0.0]
    fx = tpl.command(_tick(t=0.1)).stance.wrench[0]  # 0.1 s in: v* 0.05 m/s, a* 0.5 m/s^2
    assert fx == pytest.approx(C.MASS_KG * (60.0 * 0.03 + 15.0 * 0.05 + 0.5))


def test_tilted_fires_past_either_limit() -> None:
    from controllers.guards import Tilted

    g = Tilted(0.3, 0.5)
    k = _tick()
    k.o.roll = 0.1
    assert not g.fires(k)
    k.o.roll = -0.31
    assert g.fires(k)
    k.o.roll, k.s.phi = 0.0, 0.55
    assert g.fires(k)


def test_a_rearrangement_runs_with_its_own_time_limit_unless_one_is_given(tmp_path, monkeypatch) -> None:
    """A rearrangement trial runs ~15 s: its case's 30 s limit is the run's default (the other
    cases keep 6 s), in a one-case run and in a campaign file that gives none."""
    from click.testing import CliRunner

    from pedictl.cli.main import _parse_run, cli
    from pedictl.execution.catalog import default_max_time

    assert default_max_time(["rearrange-stool"]) == 30.0 and default_max_time(["hop-level"]) == 6.0
    assert default_max_time(["hop-level", "rearrange-low-cart"]) == 30.0
    seen = {}

    def capture(ctx, *args, **kw):
        req = _parse_run(ctx, *args, **kw)
        seen["limit"] = req.settings.max_time_s
        raise SystemExit(0)

    import pedictl.cli.main as main_mod

    monkeypatch.setattr(main_mod, "_parse_run", capture)
    camp_file = tmp_path / "c.toml"
    camp_file.write_text('name = "c"\ntrials = 1\n[[cells]]\ncases = ["hop-level", "rearrange-stool"]\n')
    for args, limit in ((["rearrange-stool"], 30.0), (["hop-level"], 6.0), (["rearrange-stool", "--max-time", "9"], 9.0),
                        (["--campaign", str(camp_file)], 30.0)):
        CliRunner().invoke(cli, ["run", *args, "--db", str(tmp_path / "t.db")])
        assert seen.pop("limit") == limit, args
