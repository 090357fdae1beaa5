"""Layer 3: the dismount cases on pybullet -- the task mount -> dismount in one world, each
segment judged by its own criteria on the recorded ground truth."""

from __future__ import annotations

import pytest

from pedictl.records import Outcome

from campaign_floors import floor_for
from pybullet_helpers import backend  # noqa: F401  (the module's world: a fixture)
from pybullet_helpers import case_trial as _trial

DISMOUNT_CASES = ["dismount-stool", "dismount-low-cart", "dismount-high-cart"]
#: The randomized campaign's run seed: one no setting was tuned on. Seed 0, where these tests ran
#: before, is the seed the dismounts and the cart tasks' former mount were tuned on, so it favoured
#: those settings (the cart tasks' mount with its DSG margin: 15/20 there, against 114/120 of
#: either setting on paired fresh seed 1620; docs/experiments/mount-lab-noise.md).
RANDOMIZED_SEED = 1800


def test_low_cart_dismount_from_the_mounts_grasp(backend) -> None:
    rec = _trial(backend, "dismount-low-cart")
    assert rec.outcome is Outcome.SUCCESS, rec.reason
    segs = rec.segments
    assert [s.name for s in segs] == ["mount", "dismount"]
    assert all(s.outcome == "success" for s in segs)
    assert segs[1].t0_s >= segs[0].t1_s  # one world: the dismount starts where the mount ended
    guards = [t.guard for t in rec.transitions]
    assert guards[guards.index("grasp_held") + 1] == "pre_done"
    m = rec.metrics
    assert m["dismount.front_hip_limit_m"] == pytest.approx(0.43)
    assert m["dismount.front_hip_peak_m"] < 0.43 and m["dismount.front_hip_margin_m"] > 0
    assert m["dismount.object_shift_max_m"] < 0.03
    for k in ("peak_object_force_x_N", "eq14_err_m", "eq14_err_printed_m"):
        assert k in segs[1].metrics and f"dismount.{k}" in m
    assert {p.quantity for p in rec.predictions if p.name == "R_SSG_DSG"} == {
        "rear_toe_landing_x", "rear_toe_landing_x_eq14"}
    assert rec.params["dismount"]["departures"]
    # The dismount's own QP is recorded on its span (not the mount's last forces, frozen).
    t = rec.trajectory.get("t")
    span = t >= segs[1].t0_s
    for ch in ("f_fz", "qp_status", "cmd_fz"):
        assert len(set(rec.trajectory.get(ch)[span].tolist())) > 1, ch
    # Eq. 8 in DSS: the front toes' allocated force is vertical (friction bound 0), the push
    # carried by the rear toes.
    entry = next(tr.t_s for tr in rec.transitions if tr.src == "PRE" and tr.dst == "DSS")
    leave = next(tr.t_s for tr in rec.transitions if tr.src == "DSS" and tr.t_s > entry)
    dss = (t >= entry + 0.002) & (t < leave)  # from the first tick the DSS command was applied
    assert dss.sum() > 50
    assert abs(rec.trajectory.get("f_fx")[dss]).max() < 1e-6 and abs(rec.trajectory.get("f_rx")[dss]).max() > 5.0


@pytest.mark.slow
@pytest.mark.parametrize("case", DISMOUNT_CASES)
def test_five_of_five(backend, case) -> None:
    recs = [_trial(backend, case, i) for i in range(5)]
    assert [r.outcome for r in recs] == [Outcome.SUCCESS] * 5, [r.reason for r in recs]
    assert all(r.metrics["dismount.front_hip_margin_m"] > 0 for r in recs)


@pytest.mark.slow
@pytest.mark.parametrize("case", DISMOUNT_CASES)
def test_randomized_twenty(backend, case) -> None:
    recs = [_trial(backend, case, i, RANDOMIZED_SEED, randomize=True) for i in range(20)]
    n_ok = sum(r.outcome is Outcome.SUCCESS for r in recs)
    assert n_ok >= floor_for(case, 20), [r.reason for r in recs if r.outcome is not Outcome.SUCCESS]
    # Every trial that reached the dismount records its front hip's margin under guard (12)'s
    # limit, every success kept it positive, and a negative one fails its trial by name. (A
    # randomized campaign is 85-93 % on fresh seeds: a hip over its limit is one of its
    # failures, counted by the floor above, not excluded.)
    reached = [r for r in recs if "dismount.front_hip_margin_m" in r.metrics]
    assert len(reached) >= floor_for(case, 20)
    for r in reached:
        if r.outcome is Outcome.SUCCESS:
            assert r.metrics["dismount.front_hip_margin_m"] > 0, r.metrics
        elif r.metrics["dismount.front_hip_margin_m"] <= 0:
            assert "front hip" in r.reason, r.reason
