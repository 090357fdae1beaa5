"""Layer 3: the mount behavior on pybullet with rolling objects, judged by the real criteria."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from campaign_floors import floor_for
from controllers.behaviors.mount import cage_flags
from objects import load_object
from pedictl.execution.catalog import get_case
from pedictl.records import Outcome
from pedictl.execution.runner import trial_seed
from robots.minitaur.pybullet_backend import PybulletBackend

from pybullet_helpers import backend  # noqa: F401  (the module's world: a fixture)
from pybullet_helpers import case_trial as _trial

# One xdist worker runs the module (pyproject.toml: --dist loadgroup): its module-scoped world once.
pytestmark = pytest.mark.xdist_group("mount_pybullet")

MOUNT_CASES = ["mount-stool-level", "mount-stool-pitch", "mount-cart"]
EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "objects"


def test_stool_mount_succeeds_and_records_the_object(backend) -> None:
    rec = _trial(backend, "mount-stool-level")
    assert rec.outcome is Outcome.SUCCESS, rec.reason
    guards = [t.guard for t in rec.transitions]
    assert guards[:2] == ["settled", "G_DSG_A"] and guards[-1] == "grasp_held"
    tr = rec.trajectory
    # Ground truth the judge used: the object barely moved, and both toes end in the cage.
    shift = np.hypot(tr.get("obj_x") - tr.get("obj_x")[0], tr.get("obj_y") - tr.get("obj_y")[0])
    assert shift.max() < 0.03
    cage = cage_flags(tr, load_object("stool").cage_region())
    assert cage["FL"][-1] and cage["FR"][-1]
    assert rec.params["object"]["name"] == "stool" and rec.params["L"]["L1"] == pytest.approx(0.06)
    assert rec.params["standoff_m"] == pytest.approx(0.36)
    assert rec.metrics["object_shift_max_m"] == pytest.approx(shift.max())
    assert any(p.quantity == "touchdown_x_front_hip" and p.actual is not None for p in rec.predictions)


def test_a_level_take_off_does_not_clear_the_carts_lip(backend) -> None:
    """The cart needs the steeper take-off: at the stool's level targets the front toes
    cannot get over the lip into the cage."""
    rec = _trial(backend, "mount-cart", xd_target_mps=0.65, zd_target_mps=1.5, phi_target_rad=0.0)
    assert rec.outcome is Outcome.FAILURE


def test_randomize_draws_are_reproducible_recorded_and_in_range() -> None:
    case = get_case("mount-stool-level")
    draws = [case.make({"randomize": True}).scene(np.random.default_rng(trial_seed(3, i)))[1] for i in range(20)]
    again = case.make({"randomize": True}).scene(np.random.default_rng(trial_seed(3, 0)))[1]
    assert draws[0] == again
    dx = np.array([d["object_dx_m"] for d in draws])
    mu = np.array([d["ground_friction"] for d in draws] + [d["object_friction"] for d in draws])
    mass = np.array([d["object_mass_scale"] for d in draws])
    assert np.all(np.abs(dx) <= 0.02) and np.all((mu >= 0.4) & (mu <= 0.8)) and np.all(np.abs(mass - 1) <= 0.2)
    assert len(set(dx.tolist())) == 20


def test_randomized_draws_reach_the_world(backend) -> None:
    # The draws are placed at reset: the first ticks hold them (a whole trial adds nothing here).
    rec = _trial(backend, "mount-stool-level", i=1, seed=5, max_time_s=0.05, randomize=True)
    d = rec.params["draws"]
    x0 = rec.trajectory.get("obj_x")[0]
    assert x0 == pytest.approx(rec.params["object_x_nominal_m"] + d["object_dx_m"], abs=1e-6)
    placed = backend.placed[0]
    assert placed.total_mass_kg() == pytest.approx(5.5 * d["object_mass_scale"], rel=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("case", MOUNT_CASES)
def test_five_of_five(case) -> None:
    b = PybulletBackend()
    try:
        recs = [_trial(b, case, i) for i in range(5)]
    finally:
        b.close()
    assert [r.outcome for r in recs] == [Outcome.SUCCESS] * 5, [r.reason for r in recs]


@pytest.mark.slow
@pytest.mark.parametrize("case", MOUNT_CASES)
def test_randomized_twenty_above_the_fresh_seed_floor(case) -> None:
    b = PybulletBackend()
    try:
        recs = [_trial(b, case, i, seed=1, randomize=True) for i in range(20)]
    finally:
        b.close()
    ok = sum(r.outcome is Outcome.SUCCESS for r in recs)
    assert ok >= floor_for(case, 20), [r.reason for r in recs if r.outcome is not Outcome.SUCCESS]


@pytest.mark.slow
@pytest.mark.parametrize("case, path", [("mount-stool-level", "wide_stool.toml"), ("mount-cart", "deep_cart.toml")])
def test_user_object_files_are_mounted(case, path) -> None:
    b = PybulletBackend()
    try:
        recs = [_trial(b, case, i, object=str(EXAMPLES / path)) for i in range(5)]
    finally:
        b.close()
    assert [r.outcome for r in recs] == [Outcome.SUCCESS] * 5, [r.reason for r in recs]
