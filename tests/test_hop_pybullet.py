"""Layer 3: the hop behavior on pybullet's Minitaur, judged by the real criteria."""

from __future__ import annotations


import numpy as np
import pytest

from controllers.behaviors.hop import Hop, HopParams
from pedictl.execution.catalog import CASES, get_case
from pedictl.records import Outcome
from pedictl.execution.runner import TrialSettings, run_trial, trial_seed
from robots.minitaur import constants as C
from robots.minitaur import kinematics as K
from robots.minitaur import motor as M
from robots.minitaur.pybullet_backend import PybulletBackend
from robots.mismatch import FIELDS as MISMATCH_FIELDS

# One xdist worker runs the module (pyproject.toml: --dist loadgroup): its module-scoped world once.
pytestmark = pytest.mark.xdist_group("hop_pybullet")

HOP_CASES = ["hop-level", "hop-pitch", "hop-steep", "hop-high"]
# Wall-clock channels differ run to run by nature; everything else must be identical.
TIMING_CHANNELS = {"tick_compute", "qp_time"}


@pytest.fixture(scope="module")
def backend():
    b = PybulletBackend()
    yield b
    b.close()


@pytest.fixture(scope="module")
def level_trial(backend):
    return run_trial(backend, get_case("hop-level").make(), "hop-level", 0, trial_seed(0, 0))


def test_hop_level_succeeds_by_the_real_criteria(level_trial) -> None:
    rec = level_trial
    assert rec.outcome is Outcome.SUCCESS, rec.reason
    assert [t.guard for t in rec.transitions] == ["settled", "G_DSG_A", "touchdown", "still"]
    m = rec.metrics
    assert abs(m["takeoff_err_phi_rad"]) < 0.05 and abs(m["takeoff_err_xd_mps"]) < 0.1
    assert abs(m["takeoff_err_zd_mps"]) < 0.1
    # The hand-over: the state at real lift-off is inside the basin too, and the COM rises
    # within 10 % of zd*^2 / 2g.
    assert m["liftoff_in_basin"] == 1.0 and abs(m["liftoff_err_zd_mps"]) < 0.1
    assert 0.9 < m["apex_rise_frac_of_target"] < 1.1
    assert m["flight_s"] > 0.15  # a real jump, not a shuffle
    assert m["tick_p99_us"] > 0 and 0 < m["peak_torque_frac"] <= 1.0
    by_q = {p.quantity: p for p in rec.predictions}
    assert by_q["touchdown_t"].actual is not None
    assert abs(by_q["touchdown_t"].actual - by_q["touchdown_t"].predicted) < 0.1


def test_same_seed_same_trial_bit_for_bit(backend, level_trial) -> None:
    again = run_trial(backend, get_case("hop-level").make(), "hop-level", 0, trial_seed(0, 0))
    fresh = PybulletBackend()
    try:
        third = run_trial(fresh, get_case("hop-level").make(), "hop-level", 0, trial_seed(0, 0))
    finally:
        fresh.close()
    for other in (again, third):
        assert other.trajectory.names() == level_trial.trajectory.names()
        for name in level_trial.trajectory.names():
            if name not in TIMING_CHANNELS:
                assert np.array_equal(other.trajectory.get(name), level_trial.trajectory.get(name)), name


def test_another_seed_perturbs_the_start(backend, level_trial) -> None:
    # The start is drawn at reset: the first ticks of trial 1 show it (its hop adds nothing here).
    other = run_trial(backend, get_case("hop-level").make(), "hop-level", 1, trial_seed(0, 1),
                      TrialSettings(max_time_s=0.05))
    assert other.params["draws"] != level_trial.params["draws"]
    assert other.trajectory.get("x")[0] != level_trial.trajectory.get("x")[0]


def test_recorded_qp_forces_satisfy_the_constraints_on_every_tick(level_trial) -> None:
    """Friction cone, f_min, and each motor's torque envelope, recomputed from the recorded
    joint state, on every tick where the QP ran in stance."""
    tr = level_trial.trajectory
    p = HopParams()
    status = tr.get("qp_status")
    f = np.stack([tr.get(n) for n in ("f_fx", "f_fz", "f_rx", "f_rz")], axis=1).astype(float)
    assert np.all(np.isfinite(f))
    motors = [n.replace("motor_", "").replace("_joint", "") for n in C.MOTOR_NAMES]
    q = np.stack([tr.get(f"q.{m}") for m in motors], axis=1)
    qd = np.stack([tr.get(f"qd.{m}") for m in motors], axis=1).astype(float)
    phi = tr.get("phi")
    contact = np.stack([tr.get("qp_contact_front"), tr.get("qp_contact_rear")], axis=1)
    ticks = np.flatnonzero(status > 0)
    assert ticks.size > 500
    tol = 1e-3  # forces are stored as float32
    for i in ticks:
        for k, (fx, fz) in enumerate(((f[i, 0], f[i, 1]), (f[i, 2], f[i, 3]))):
            if contact[i, k]:
                assert fz >= 2.0 - tol
                assert abs(fx) <= p.mu * fz + tol
            else:
                assert fx == 0.0 and fz == 0.0  # a leg in the air carries nothing
        for li in range(4):
            if not contact[i, 0 if C.LEG_IS_FRONT[li] else 1]:
                continue
            pair = (f[i, 0], f[i, 1]) if C.LEG_IS_FRONT[li] else (f[i, 2], f[i, 3])
            t = np.array(K.torque_matrix(q[i, 2 * li], q[i, 2 * li + 1], C.LEG_SIDE[li], phi[i])).reshape(2, 2)
            tau = t @ (np.array(pair) / 2.0)
            for j in range(2):
                lo, hi = M.torque_bounds(qd[i, 2 * li + j])
                assert lo - 5e-3 <= tau[j] <= hi + 5e-3


def test_an_unreachable_target_fails_with_a_reason(backend) -> None:
    hop = Hop(HopParams(xd_target_mps=0.65, zd_target_mps=3.5))
    rec = run_trial(backend, hop, "hop-impossible", 0, 1)
    assert rec.outcome is Outcome.FAILURE
    assert "guard (5) not reached before lift-off" in rec.reason


def test_the_stock_tilted_urdf_is_still_selectable() -> None:
    b = PybulletBackend(untilted=False)
    try:
        assert "stock" in b.engine_info()["urdf"]
        obs = b.reset(get_case("hop-level").make().scene(np.random.default_rng(0))[0])
        assert obs.toe_pos[0][1] != pytest.approx(obs.toe_pos[2][1] * -1.0, abs=1e-4)  # legs splay
    finally:
        b.close()


@pytest.mark.slow
@pytest.mark.parametrize("case", HOP_CASES)
def test_five_of_five(case) -> None:
    b = PybulletBackend()
    try:
        outcomes = [run_trial(b, get_case(case).make(), case, i, trial_seed(0, i)) for i in range(5)]
    finally:
        b.close()
    assert [r.outcome for r in outcomes] == [Outcome.SUCCESS] * 5, [r.reason for r in outcomes]


def test_catalog_targets_are_the_papers() -> None:
    # A dismount case is the task mount -> dismount: its mount's targets are "mount.KEY", the mount cases';
    # object, randomize and the model mismatch are the task's (one world), without the prefix.
    tasks = {n for n in CASES if n.startswith(("dismount-", "rearrange-"))}
    shared = ("object", "randomize", *MISMATCH_FIELDS)
    for n, mount in (("dismount-stool", "mount-stool-level"), ("dismount-low-cart", "mount-cart"),
                     ("dismount-high-cart", "mount-cart"), ("rearrange-stool", "mount-stool-level"),
                     ("rearrange-low-cart", "mount-cart")):
        assert {k: CASES[n].params[f"mount.{k}"] for k in CASES[mount].params if k not in shared} \
            == {k: v for k, v in CASES[mount].params.items() if k not in shared}
        assert all(k in CASES[n].params and f"mount.{k}" not in CASES[n].params for k in shared)
    t = {n: (c.params["xd_target_mps"], c.params["zd_target_mps"], c.params["phi_target_rad"])
         for n, c in CASES.items() if n not in tasks}
    assert t["hop-level"] == (0.65, 1.5, 0.0) and t["hop-pitch"] == (0.65, 1.5, 0.2)
    assert t["hop-steep"] == (0.65, 1.6, 0.2) and t["hop-high"] == (1.1, 2.0, 0.0)
    # Hop and mount share the QP's friction bound 0.5 (a task's mount as mount.mu); both leaps
    # run at 0.4, the least friction --randomize draws (at 0.6 the high box's first leap lands
    # too far forward in every trial: docs/behaviors.md, Leap).
    assert all(c.params["mu"] == 0.5 for n, c in CASES.items() if not n.startswith("leap-") and n not in tasks)
    assert all(c.params["mount.mu"] == 0.5 for n, c in CASES.items() if n in tasks)
    assert CASES["leap-low-box"].params["mu"] == 0.4 and CASES["leap-high-box"].params["mu"] == 0.4


def test_two_kilohertz_physics_under_one_kilohertz_control() -> None:
    b = PybulletBackend(physics_hz=2000)
    try:
        rec = run_trial(b, get_case("hop-level").make(), "hop-level", 0, trial_seed(0, 0))
    finally:
        b.close()
    assert rec.params["engine"]["physics_hz"] == 2000
    assert rec.outcome is Outcome.SUCCESS, rec.reason


def test_ground_friction_reaches_the_world(backend) -> None:
    hop = get_case("hop-level").make({"ground_friction": 0.7})
    # The plane's friction is set at reset: a few ticks show it (the whole hop adds nothing here).
    rec = run_trial(backend, hop, "hop-level", 0, trial_seed(0, 0), TrialSettings(max_time_s=0.05))
    assert rec.params["settings"]["ground_friction"] == 0.7
    dyn = backend.client().getDynamicsInfo(backend._plane, -1)
    assert dyn[1] == pytest.approx(0.7)  # lateral friction of the plane


def test_a_body_link_on_the_ground_is_named(backend) -> None:
    """A landing from too high with legs too soft ends with the chassis on the floor; the
    judge names the links that touched."""
    hop = get_case("hop-level").make({"stand_height_m": 0.05, "flight_extension_m": 0.1})
    rec = run_trial(backend, hop, "hop-low", 0, 1)
    assert rec.outcome is Outcome.FAILURE
    assert "touched the ground" in rec.reason and "_link" in rec.reason
