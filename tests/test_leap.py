"""Layer 1: the leap's guards (eqs. 15-16), prediction (eq. 17), templates and criteria on
hand-made states and trajectories, and its Fig. 10 plot from a small fake store (no physics)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from controllers.criteria import ModeSequence, NoOverrun, ToesOnLedgeAtEnd, TrialView, saturation_by_mode  # noqa: E402
from controllers.guards import Energy, PairsLanded, PastX, energy_required  # noqa: E402
from controllers.hybrid import Tick  # noqa: E402
from controllers.predictions import TouchdownEq17, fall_time  # noqa: E402
from controllers.records import Channel, Trajectory, TransitionRecord  # noqa: E402
from controllers.templates.aim import world_angle_to  # noqa: E402
from controllers.templates.slot_hopper import RearPush  # noqa: E402
from factories import DT_S, make_run_info  # noqa: E402
from pedictl.execution.catalog import get_case  # noqa: E402
from pedictl.analysis.plot import build_fig10  # noqa: E402
from pedictl.records import Outcome, RunStatus, TrialRecord  # noqa: E402
from pedictl.store.writer import Store  # noqa: E402
from robots.backend import Observation  # noqa: E402
from robots.minitaur import constants as C  # noqa: E402
from robots.minitaur.motor import torque_bounds  # noqa: E402
from robots.sagittal import SagittalState  # noqa: E402

G = C.GRAVITY_MPS2


def tick(**state: float) -> Tick:
    s = SagittalState()
    for k, v in state.items():
        setattr(s, k, v)
    return Tick(o=Observation(), s=s)


# -- eqs. 15-17 ---------------------------------------------------------------------------------


def test_eq15_energy_guard_fires_on_energy_gained_since_entry() -> None:
    req = energy_required(0.22, 0.24, 5.0, G)
    assert req == pytest.approx(G * 0.22 + 0.24 / 5.0 * G * G)
    g = Energy(0.22, 0.24, 5.0, G)
    k = tick(com_z=0.15)
    g.reset(k)
    # At rest: no energy gained.
    assert not g.fires(k)
    # 1/2 v^2 + g dz just above the requirement fires; just below does not.
    v = math.sqrt(2.0 * (req - G * 0.05))
    assert g.fires(tick(com_z=0.20, com_xd=0.0, com_zd=v + 1e-3))
    assert not g.fires(tick(com_z=0.20, com_xd=0.0, com_zd=v - 1e-3))


def test_eq16_past_x_reads_the_front_hip() -> None:
    g = PastX(lambda k: 0.40)
    # Front hip at x + d cos(phi).
    assert g.margin(tick(x=0.20, phi=0.0)) == pytest.approx(0.20 + C.HIP_X_M - 0.40)
    assert g.fires(tick(x=0.20, phi=0.0))
    assert not g.fires(tick(x=0.20, phi=1.2))  # pitched up, the hip is behind the edge


def test_eq17_touchdown_times_onto_the_ledge() -> None:
    k = tick(x=0.0, z=0.55, phi=0.3, com_zd=1.0)
    k.t = 2.0
    post = (0.18, 0.0, 0.20, 0.1)
    recs = {r.quantity: r.predicted for r in TouchdownEq17(lambda _: post, 0.22).predict(k)}
    zr = 0.55 - C.HIP_X_M * math.sin(0.3)
    zf = 0.55 + C.HIP_X_M * math.sin(0.3)
    t_r = (1.0 + math.sqrt(1.0 + 2 * G * (zr - 0.20 * math.cos(0.1) - 0.22))) / G
    t_f = (1.0 + math.sqrt(1.0 + 2 * G * (zf - 0.18 - 0.22))) / G
    assert recs["touchdown_t_rear"] == pytest.approx(2.0 + t_r)
    assert recs["touchdown_t_front"] == pytest.approx(2.0 + t_f)
    assert fall_time(0.0, 0.42, 0.2, 0.0, 0.22) == pytest.approx(0.0)


# -- templates and the landing guard -------------------------------------------------------------


def test_rear_push_acts_along_the_toe_com_line() -> None:
    k = tick(com_x=0.30, com_z=0.30)
    for li in (1, 3):
        k.o.toe_pos[li] = [0.0, 0.0, 0.0]
    fx, fz, m = RearPush(5.0).command(k).stance.wrench
    assert fx == pytest.approx(C.MASS_KG * 5.0) and fz == pytest.approx(fx) and m == 0.0
    assert world_angle_to(0.0, 0.2, 0.1, 0.0) == pytest.approx(math.atan2(0.1, 0.2))


def test_pairs_landed() -> None:
    k = tick()
    assert not PairsLanded().fires(k)
    k.landed = [True, False]
    assert not PairsLanded().fires(k)
    k.landed = [True, True]
    assert PairsLanded().fires(k)


# -- criteria on hand-made trajectories ----------------------------------------------------------

N = 400
EDGE = 0.0  # the ledge's near edge; the box spans [0, 0.72], top 0.22 m


def ledge_view(toe_z_end: float = 0.22, on_object: bool = True, nose_x: float = 0.3,
               transitions: list[TransitionRecord] | None = None, tau: float = 1.0) -> TrialView:
    t = np.arange(N) * 0.001
    ch = {"t": t, "x": np.linspace(-0.4, nose_x - 0.165, N), "phi": np.zeros(N), "obj_x": np.full(N, 0.36),
          "mode": np.where(t < 0.2, 0, 1)}
    for a in C.LEG_ABBREV:
        ch[f"toe_z.{a}"] = np.full(N, toe_z_end)
        ch[f"toe_x.{a}"] = np.full(N, 0.1 if C.LEG_IS_FRONT[C.LEG_ABBREV.index(a)] else 0.05)
        ch[f"toe_ground.{a}"] = np.zeros(N, bool)
        ch[f"toe_object.{a}"] = np.full(N, on_object)
    for m in C.MOTOR_NAMES:
        n = m.replace("motor_", "").replace("_joint", "")
        ch[f"tau.{n}"] = np.where(t < 0.2, tau, 0.0)
        ch[f"qd.{n}"] = np.zeros(N)
    traj = Trajectory([Channel(k, "", v) for k, v in ch.items()])
    return TrialView(traj, transitions or [], [], False, {})


def test_toes_on_ledge_at_end() -> None:
    c = ToesOnLedgeAtEnd(0.22, 0.72)
    assert c.check(ledge_view()) == []
    assert "not on the ledge's top" in c.check(ledge_view(toe_z_end=0.0, on_object=False))[0]
    assert c.check(ledge_view(toe_z_end=0.25))  # 3 cm up: not resting on the top


def test_no_overrun() -> None:
    assert NoOverrun(0.72).check(ledge_view(nose_x=0.5)) == []
    v = ledge_view(nose_x=0.80)
    assert "overran" in NoOverrun(0.72).check(v)[0]
    assert v.metrics["far_edge_margin_m"] == pytest.approx(0.72 - 0.80, abs=1e-3)


def test_mode_sequence_in_order_with_modes_between() -> None:
    req = ["DSG", "SSG", "A1", "DSS", "A2", "LAND"]
    path = ["CROUCH", "DSG", "SSG", "A1", "TD1", "DSS0", "DSS", "A2", "LAND", "STAND"]
    trs = [TransitionRecord(0.1 * i, a, b, "g", {}) for i, (a, b) in enumerate(zip(path, path[1:]))]
    assert ModeSequence(req).check(ledge_view(transitions=trs)) == []
    no_ssg = [p for p in path if p != "SSG"]
    trs = [TransitionRecord(0.1 * i, a, b, "g", {}) for i, (a, b) in enumerate(zip(no_ssg, no_ssg[1:]))]
    v = ledge_view(transitions=trs)
    assert "missing SSG" in ModeSequence(req).check(v)[0] and v.metrics["mode_sequence_ok"] == 0.0


def test_saturation_by_mode_uses_the_motor_envelope() -> None:
    cap = torque_bounds(0.0)[1]
    sat = saturation_by_mode(ledge_view(tau=cap), ["DSG", "DSS"])
    assert sat == {"DSG": 1.0, "DSS": 0.0}
    assert saturation_by_mode(ledge_view(tau=cap - 0.5), ["DSG", "DSS"])["DSG"] == 0.0


# -- the case and Fig. 10 -------------------------------------------------------------------------


def test_leap_cases_declare_the_papers_graph_and_departures() -> None:
    b = get_case("leap-low-box").make()
    g = b.params()["graph"]
    edges = {(e["src"], e["dst"], e["guard"]) for e in g["transitions"]}
    assert ("DSG", "SSG", "G_energy") in edges and ("DSG", "SSG", "front_stroke_end") in edges
    assert ("SSG", "A1", "G_past_x") in edges and ("DSS", "A2", "G_DSS_A2") in edges
    assert "DSS0" in g["modes"] and b.params()["departures"]
    assert b.params()["L"]["L1"] == pytest.approx(0.22)
    assert get_case("leap-high-box").make().params()["L"]["L1"] == pytest.approx(0.32)


def test_fig10_writes_a_png(tmp_path: Path) -> None:
    n = 600
    t = np.arange(n) * DT_S
    params = {"behavior": "leap", "targets": {"xd_target_mps": 1.0, "zd_target_mps": 1.9, "eps_x_mps": 0.1,
                                              "eps_z_mps": 0.1, "dss_xd_target_mps": 0.9, "dss_zd_target_mps": 1.8}}
    path = ["CROUCH", "DSG", "SSG", "A1", "DSS", "A2", "LAND"]
    with Store.open(tmp_path / "t.db") as store:
        rid = store.begin_run(make_run_info("leap-low-box", n_trials=2))
        for i in range(2):
            traj = Trajectory([Channel("t", "s", t), Channel("com_xd", "m/s", np.sin(t)),
                               Channel("com_zd", "m/s", np.cos(t)), Channel("phi", "rad", 0.1 * t),
                               Channel("z", "m", 0.2 + 0 * t)])
            trs = [TransitionRecord(0.05 + 0.08 * j + 0.002 * i, a, b, "g", {}) for j, (a, b) in enumerate(zip(path, path[1:]))]
            store.save_trial(rid, TrialRecord(
                case="leap-low-box", backend="pybullet", index=i, seed=i, outcome=Outcome.SUCCESS, reason="",
                started_at=1.7e9, duration_s=1.0, sim_time_s=n * DT_S, metrics={}, params=params,
                transitions=trs, predictions=[], trajectory=traj))
        store.end_run(rid, RunStatus.COMPLETED, 1.7e9 + 1)
    out = tmp_path / "fig10.png"
    with Store.open(tmp_path / "t.db", create=False) as store:
        fig = build_fig10(store, "leap-low-box", out=out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    gids = {a.get_gid() for ax in fig.get_axes() for a in ax.patches + ax.lines if a.get_gid()}
    assert {"basin:DSG:com_xd", "basin:DSS:com_zd", "mode:DSG", "mode:SSG", "mode:A2"} <= gids
    assert sum(1 for g in gids if g.startswith("trace:")) == 8


def test_pairs_touching_either_toe_or_all_toes() -> None:
    from controllers.guards import PairsTouching

    k = tick()
    k.o.toe_contact = [True, True, False, False]  # FL and RL only
    assert PairsTouching().fires(k) and not PairsTouching(all_toes=True).fires(k)
    k.o.toe_contact = [True, True, True, True]
    assert PairsTouching(all_toes=True).fires(k)


def test_ledge_landing_is_the_first_contact_after_the_apex() -> None:
    """The front toes brush the ledge just after lift-off (pitch still 0.6 rad): that is not the
    landing; the first contact after the COM's apex is, and from there the body is upright."""
    from controllers.criteria import LedgeLandsUpright, ledge_touchdown_tick

    n = 600
    t = np.arange(n) * 0.001
    lift, brush, apex, land = 100, 110, 250, 400
    touching = (t < lift * 1e-3) | ((t >= brush * 1e-3) & (t < (brush + 5) * 1e-3)) | (t >= land * 1e-3)
    ch = {"t": t, "phi": np.where(t < land * 1e-3, 0.6, 0.2), "roll": np.zeros(n),
          "com_zd": np.where(t < apex * 1e-3, 1.0, -1.0),
          "ground_contact_links": np.zeros(n, np.int64), "object_contact_links": np.zeros(n, np.int64)}
    for a in C.LEG_ABBREV:
        ch[f"toe_ground.{a}"] = np.zeros(n, bool)
        ch[f"toe_object.{a}"] = touching
    trs = [TransitionRecord(0.099, "DSS", "A2", "G_DSS_A2", {})]
    v = TrialView(Trajectory([Channel(k, "", x) for k, x in ch.items()]), trs, [], False, {})
    assert ledge_touchdown_tick(v) == land
    assert LedgeLandsUpright("DSS").check(v) == []


# -- corner clearance and friction bounds ------------------------------------------------------


def _legs_folded_q(n: int, r: float = 0.15) -> np.ndarray:
    """(8, n) motor angles with every leg at extension r [m], straight down in the body."""
    from robots.minitaur.kinematics import motor_angles

    q = np.zeros((8, n))
    for leg in range(4):
        q_l, q_r = motor_angles(r, 0.0, C.LEG_SIDE[leg])
        q[2 * leg], q[2 * leg + 1] = q_l, q_r
    return q


def test_chassis_distance_on_hand_made_poses() -> None:
    from controllers.behaviors.leap_geometry import CHASSIS_HALF_HEIGHT_M, CHASSIS_HALF_LENGTH_M, chassis_distance

    x, z, phi = np.array([0.0, 0.0, 0.0, 0.0]), np.array([0.5] * 4), np.array([0.0, 0.0, 0.0, math.pi / 2])
    cx = np.array([0.0, 0.3, 0.0, 0.0])
    cz = 0.40
    d = chassis_distance(x, z, phi, cx, cz)
    assert d[0] == pytest.approx(0.10 - CHASSIS_HALF_HEIGHT_M)                       # straight below
    assert d[1] == pytest.approx(math.hypot(0.3 - CHASSIS_HALF_LENGTH_M, 0.1 - CHASSIS_HALF_HEIGHT_M))  # off the end
    assert d[3] == pytest.approx(-CHASSIS_HALF_HEIGHT_M)  # pitched vertical: inside, 3.5 cm from a side
    assert d[3] < 0.0


def test_corner_clearance_parts_locate_hips_and_toes() -> None:
    from controllers.behaviors.leap_geometry import LINK_HALF_WIDTH_M, MOTOR_RADIUS_M, corner_clearance_parts

    q = _legs_folded_q(1, r=0.15)
    # Body level at z 0.40: the front toe straight under the front hip at z 0.25.
    hip_x = C.HIP_X_M
    parts = corner_clearance_parts(np.zeros(1), np.full(1, 0.40), np.zeros(1), q, hip_x, 0.40)
    assert parts["motor.FL"][0] == pytest.approx(-MOTOR_RADIUS_M)  # the corner on the hip axis
    parts = corner_clearance_parts(np.zeros(1), np.full(1, 0.40), np.zeros(1), q, hip_x, 0.20)
    assert parts["lower.FL"][0] == pytest.approx(0.05 - LINK_HALF_WIDTH_M, abs=1e-9)  # 5 cm below the toe
    assert parts["lower.RL"][0] > 0.3 and parts["chassis"][0] == pytest.approx(
        math.hypot(hip_x - 0.165, 0.20 - 0.365))


def test_corner_clearance_metrics_stop_legs_at_the_landing() -> None:
    from controllers.behaviors.leap_geometry import MOTOR_CHANNELS, corner_clearance

    n = 4
    q = _legs_folded_q(n)
    ch = {"t": np.arange(n) * DT_S, "x": np.zeros(n), "z": np.full(n, 0.40), "phi": np.zeros(n)}
    ch.update({name: q[i] for i, name in enumerate(MOTOR_CHANNELS)})
    traj = Trajectory([Channel(k, "", v) for k, v in ch.items()])
    v = TrialView(traj, [], [], False)
    # The corner 2 cm below the front toe at ticks 2-3 only (after the "landing" at tick 2).
    corner_x = np.array([5.0, 5.0, C.HIP_X_M, C.HIP_X_M])
    m = corner_clearance(v, corner_x, 0.23, 0, legs_until=2)
    assert m["corner_clearance_legs_m"] > 1.0  # the legs are judged only before tick 2
    assert m["corner_clearance_m"] == pytest.approx(min(m["corner_clearance_base_m"], m["corner_clearance_motors_m"]))
    m_all = corner_clearance(v, corner_x, 0.23, 0, legs_until=None)
    assert m_all["corner_clearance_legs_m"] == pytest.approx(0.02 - 0.005, abs=1e-9)
    assert m_all["corner_clearance_t_s"] == pytest.approx(2 * DT_S)


def test_leap_friction_bound_never_exceeds_the_worlds_least_friction() -> None:
    case = get_case("leap-low-box")
    nominal = case.make()
    assert nominal.friction_bounds() == (pytest.approx(case.params["mu"]), pytest.approx(case.params["mu"]))
    high = get_case("leap-high-box")
    assert high.make({"randomize": True}).friction_bounds() == (pytest.approx(0.4), pytest.approx(0.4))
    assert high.make({"ground_friction": 0.35}).friction_bounds() == (pytest.approx(0.35), pytest.approx(0.4))
    for name in ("leap-low-box", "leap-high-box"):
        c = get_case(name)
        assert max(c.make({"randomize": True}).friction_bounds()) <= c.params["rand_friction_lo"]


def test_lower_link_clearance_matches_the_recorded_outline() -> None:
    """The controller-side clearance (hip and toe from the estimate, knees by the law of
    cosines) agrees with the outline the trial metric uses (encoders)."""
    import math

    import numpy as np

    from controllers.behaviors.leap_geometry import corner_clearance_parts, lower_link_clearance
    from robots.minitaur import constants as C

    x, z, phi, qm, th = 0.0, 0.3, 0.9, 2.0, 0.5
    q = np.zeros((8, 1))
    for leg in range(4):
        d = (th - phi) / C.LEG_SIDE[leg]
        q[2 * leg], q[2 * leg + 1] = qm + d, qm - d
    parts = corner_clearance_parts(np.array([x]), np.array([z]), np.array([phi]), q, 0.15, 0.32)
    hx, hz = x + C.HIP_X_M * math.cos(phi), z + C.HIP_X_M * math.sin(phi)
    r = -C.UPPER_LEG_M * math.cos(qm) + math.sqrt(C.LOWER_LEG_M ** 2 - (C.UPPER_LEG_M * math.sin(qm)) ** 2)
    tx, tz = hx + r * math.sin(th), hz - r * math.cos(th)
    got = lower_link_clearance(np.array([hx]), np.array([hz]), tx, tz, 0.15, 0.32)
    assert got[0] == pytest.approx(parts["lower.FL"][0], abs=1e-9)


def test_toe_damping_pulls_a_sliding_toe_back_and_leaves_a_standing_one() -> None:
    """LAND's toe damping: f_x = d * xd_toe on the toes of landed pairs only, nothing on the first
    tick of the mode (no previous position) nor for a toe that stands still, capped at f_max."""
    from controllers.templates.landing import ToeDamping

    damp = ToeDamping(10.0, f_max_n=20.0)
    k = tick()
    k.landed = [True, False]  # front pair down, rear pair in the air
    k.t = 1.0
    damp.reset(k)
    assert damp.command(k).toe_fx == {}
    k.t += 0.001
    k.o.toe_pos[0][0] += 0.001  # FL slides forward at 1 m/s
    k.o.toe_pos[1][0] += 0.001  # RL moves too, but its pair has not landed
    cmd = damp.command(k)
    assert cmd.toe_fx[0] == pytest.approx(10.0) and cmd.toe_fx[2] == pytest.approx(0.0)
    assert 1 not in cmd.toe_fx and 3 not in cmd.toe_fx
    k.t += 0.001
    k.o.toe_pos[2][0] -= 0.005  # FR slides back at 5 m/s: capped
    assert damp.command(k).toe_fx[2] == pytest.approx(-20.0)
    damp.reset(k)
    assert damp.command(k).toe_fx == {}


def test_high_box_dsg_runs_below_the_worlds_least_friction_front_toes_lowest() -> None:
    """The high box's DSG (and SSG) bound: 0.37, the front toes 0.35, under the case's 0.4 — DSG
    asks for more forward force than friction allows, so its toes run at the bound."""
    leap = get_case("leap-high-box").make({"randomize": True})
    modes, _, _ = leap.graph()
    by_name = {m.name: m for m in modes}
    dsg_ft = by_name["DSG"].templates[0]
    assert dsg_ft.mu == (pytest.approx(0.35), pytest.approx(0.37))
    low = get_case("leap-low-box").make({"randomize": True})
    assert {m.name: m for m in low.graph()[0]}["DSG"].templates[0].mu == pytest.approx(0.4)


def test_a_box_that_is_not_the_cases_own_picks_its_setting_by_its_top(tmp_path: Path) -> None:
    from pedictl.execution.catalog import LEAP_SETTING_BY_TOP, leap_setting_for_top

    low_top = LEAP_SETTING_BY_TOP[0][0]
    assert leap_setting_for_top(0.20) == leap_setting_for_top(low_top) == "leap-low-box"
    assert leap_setting_for_top(low_top + 0.001) == leap_setting_for_top(0.32) == "leap-high-box"
    low, high = get_case("leap-low-box"), get_case("leap-high-box")
    # On its own box a case keeps its own targets, whatever the table says.
    assert low.make().p.standoff_m == low.params["standoff_m"] and low.make().params()["setting"] == "leap-low-box"
    # A box file 0.30 m high: the high box's targets, the run's overrides on top.
    text = Path(__file__).parent.parent.joinpath("objects", "data", "low_box.toml").read_text()
    box = tmp_path / "box.toml"
    box.write_text(text.replace("height_m = 0.22", "height_m = 0.30"))
    b = low.make({"object": str(box), "dss_zd_target_mps": 1.95})
    assert b.params()["setting"] == "leap-high-box" and b.ledge.top_m == pytest.approx(0.30)
    assert (b.p.standoff_m, b.p.dss_zd_target_mps) == (high.params["standoff_m"], 1.95)
    assert b.p.dss_xd_target_mps == high.params["dss_xd_target_mps"]


def test_a_drawn_box_picks_its_setting_before_the_start_is_drawn() -> None:
    from pedictl.execution.catalog import leap_setting_for_top

    case = get_case("leap-low-box")
    seen = set()
    for seed in range(12):
        b = case.make({"randomize": "objects"})
        scene, draws = b.scene(np.random.default_rng(seed))
        setting = leap_setting_for_top(draws["object.box.height_m"])
        seen.add(setting)
        assert b.params()["setting"] == setting and b.ledge.top_m == pytest.approx(draws["object.box.height_m"])
        want = get_case(setting).params
        assert b.p.standoff_m == want["standoff_m"] and b.p.crouch_extension_m == want["crouch_extension_m"]
        # The box is placed for the setting it picked: its face standoff_m ahead of the rear toes.
        assert scene.objects[0].x_m == pytest.approx(b.object_x_nominal())
        # The box is the stream's whichever setting it picks: the one a case without the table draws.
        again = case.make({"randomize": "objects"})
        again.setting_for = None
        drawn = again.scene(np.random.default_rng(seed))[1]
        assert {k: v for k, v in drawn.items() if k.startswith("object.")} == {
            k: v for k, v in draws.items() if k.startswith("object.")}
    assert seen == {"leap-low-box", "leap-high-box"}
