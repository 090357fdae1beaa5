"""Randomization profiles (``--randomize [PROFILE]``): each profile's draws respect their ranges,
are reproducible from the trial's seed, reach the world and the controller, and are recorded;
``placement`` draws exactly what ``--randomize`` drew before profiles existed."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner

from controllers.behaviors.randomization import LAB, PROFILES, UnknownProfile, components, profile_name
from controllers.behaviors.takeoff import start_draws
from objects import load_object
from objects.variation import RANGES, draw_object
from pedictl.cli.main import cli
from pedictl.execution.catalog import CASES, BadOverride, get_case
from pedictl.execution.runner import trial_seed
from robots.backend import Scene, SceneObject

OBJECT_CASES = [n for n, c in CASES.items() if "object" in c.params]
N = 25  # draws per range check


def _scene(case: str, seed: int, i: int = 0, **sets: str):
    b = get_case(case).make(get_case(case).resolve(sets))
    scene, draws = b.scene(np.random.default_rng(trial_seed(seed, i)))
    return b, scene, draws


# -- profile names -----------------------------------------------------------------------------
@pytest.mark.parametrize("text, name", [(True, "placement"), ("true", "placement"), (False, "none"),
                                        ("false", "none"), ("LAB", "lab"), (" objects ", "objects"),
                                        ("all", "all"), ("none", "none")])
def test_profile_names_and_the_former_boolean(text, name) -> None:
    assert profile_name(text) == name


def test_a_bad_profile_name_is_refused_naming_the_profiles() -> None:
    with pytest.raises(UnknownProfile, match="placement, objects, lab, all"):
        profile_name("lap")
    with pytest.raises(BadOverride, match="'lap' is not a randomization profile"):
        get_case("mount-cart").resolve({"randomize": "lap"})
    with pytest.raises(BadOverride, match="hop-level has no object"):
        get_case("hop-level").resolve({"randomize": "placement"})
    assert get_case("hop-level").resolve({"randomize": "lab"})["randomize"] == "lab"
    assert components("all") == ("placement", "objects", "lab")


# -- placement: the former --randomize, bit for bit ----------------------------------------------
def _former_object_scene(p, spec, x_nominal_m, rng, movable=True, **scene_kw):
    """``object_scene`` as it was when ``randomize`` was a boolean (commit 64655e4)."""
    draws = start_draws(p, rng)
    obj = SceneObject(spec, x_nominal_m)
    ground_mu = p.ground_friction
    dx = float(rng.uniform(-p.rand_object_dx_m, p.rand_object_dx_m))
    ground_mu = float(rng.uniform(p.rand_friction_lo, p.rand_friction_hi))
    obj_mu = float(rng.uniform(p.rand_friction_lo, p.rand_friction_hi))
    draws.update(object_dx_m=dx, ground_friction=ground_mu, object_friction=obj_mu)
    mass = 1.0
    if movable:
        mass = float(rng.uniform(1.0 - p.rand_mass_frac, 1.0 + p.rand_mass_frac))
        draws["object_mass_scale"] = mass
    obj = SceneObject(spec, obj.x_m + dx, mass_scale=mass, lateral_friction=obj_mu)
    err = float(rng.uniform(-p.sense_error_m, p.sense_error_m))
    draws["object_sense_error_m"] = err
    start = {k: draws[k] for k in ("start_x_m", "start_pitch_rad", "start_yaw_rad", "start_extension_m")}
    scene = Scene(ground_friction=ground_mu, objects=[obj], mismatch=p.mismatch(), **start, **scene_kw)
    return scene, draws, obj.x_m + err


@pytest.mark.parametrize("case", ["mount-stool-level", "mount-cart", "leap-high-box", "dismount-low-cart"])
def test_placement_draws_what_the_former_randomize_drew(case) -> None:
    for i in range(5):
        b, scene, draws = _scene(case, 7, i, randomize="true")
        first = b.behaviors[0] if hasattr(b, "behaviors") else b
        leap = first.name == "leap"
        kw = {"start_leg_angle_rad": first.p.start_leg_angle_rad} if leap else {}
        rng = np.random.default_rng(trial_seed(7, i))
        old_scene, old_draws, old_x = _former_object_scene(first.p, first.spec, first.object_x_nominal(), rng,
                                                           movable=not leap, **kw)
        assert draws == old_draws and scene == old_scene
        sensed = first.ledge.edge_x - first.spec.near_edge_x_m if leap else first._obj_x_sensed
        assert sensed == old_x
        # the backend's noise seed comes next from the same stream: unchanged too
        after = np.random.default_rng(trial_seed(7, i))
        _former_object_scene(first.p, first.spec, first.object_x_nominal(), after, movable=not leap, **kw)
        again = np.random.default_rng(trial_seed(7, i))
        first.scene(again)
        assert after.integers(2**31) == again.integers(2**31)


def test_no_profile_draws_only_the_start_and_the_sensing_error() -> None:
    _, scene, draws = _scene("mount-stool-level", 7)
    assert set(draws) == {"start_x_m", "start_pitch_rad", "start_yaw_rad", "start_extension_m", "object_sense_error_m"}
    assert scene.ground_friction == 1.0 and scene.objects[0].lateral_friction is None


# -- objects ------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["stool", "low_cart", "high_cart", "low_box", "high_box"])
def test_object_draws_respect_the_kinds_ranges_and_build(name) -> None:
    spec = load_object(name)
    rng = np.random.default_rng(11)
    seen = {k: [] for k in RANGES[spec.kind]}
    for _ in range(N):
        drawn, rec = draw_object(spec, rng)  # validated by the object model (cross-checks included)
        for key, (lo, hi) in RANGES[spec.kind].items():
            assert lo <= drawn.p(key) <= hi and rec[f"object.{key}"] == drawn.p(key)
            seen[key].append(drawn.p(key))
    for key, (lo, hi) in RANGES[spec.kind].items():  # the draws span the range, not one corner
        assert min(seen[key]) < lo + 0.25 * (hi - lo) and max(seen[key]) > hi - 0.25 * (hi - lo)


def test_the_ranges_corners_build() -> None:
    """Every corner of each kind's range is a valid object (the derived keys keep it buildable)."""
    import itertools

    class Corner:
        def __init__(self, values):
            self.values = iter(values)

        def uniform(self, lo, hi):
            return next(self.values)

    from pathlib import Path

    examples = sorted(str(f) for f in (Path(__file__).resolve().parent.parent / "examples" / "objects").glob("*.toml"))
    for name in ("stool", "low_cart", "high_box", *examples):  # a user's file is drawn around too
        spec = load_object(name)
        ranges = list(RANGES[spec.kind].values())
        for corner in itertools.product(*ranges):
            drawn, _ = draw_object(spec, Corner(corner))
            assert [drawn.p(k) for k in RANGES[spec.kind]] == list(corner)


@pytest.mark.parametrize("case", OBJECT_CASES)
def test_objects_profile_plans_with_the_drawn_object_and_records_it(case) -> None:
    b, scene, draws = _scene(case, 1010, 3, randomize="objects")
    behaviors = getattr(b, "behaviors", [b])
    spec = scene.objects[0].spec
    for key in RANGES[spec.kind]:
        assert draws[f"object.{key}"] == spec.p(key)
    for beh in behaviors:  # every behavior of a task plans with the one drawn object
        assert beh.spec is spec
        assert beh.params()["object"]["params"] == spec.to_dict()["params"]
    first = behaviors[0]
    assert scene.objects[0].x_m == pytest.approx(first.object_x_nominal())  # placed for the drawn size
    again = _scene(case, 1010, 3, randomize="objects")[2]
    other = _scene(case, 1010, 4, randomize="objects")[2]
    assert again == draws and other != draws
    assert "object_dx_m" not in draws and scene.ground_friction == first.p.ground_friction


def test_a_drawn_stool_moves_the_cage_and_the_plan() -> None:
    b, scene, draws = _scene("mount-stool-level", 1010, 0, randomize="objects")
    nominal = get_case("mount-stool-level").make()
    assert b.cage == scene.objects[0].spec.cage_region() != nominal.cage
    assert b.standoff_m == pytest.approx(b.p.approach_gap_m + draws["object.base.radius_m"])


# -- lab ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", ["hop-level", "mount-stool-level", "leap-low-box", "dismount-stool"])
def test_lab_draws_respect_their_ranges_through_the_mismatch(case) -> None:
    ticks = set()
    for i in range(N):
        _, scene, d = _scene(case, 5, i, randomize="lab")
        mm = scene.mismatch
        assert LAB.motor_strength[0] <= mm.motor_strength == d["lab.motor_strength"] <= LAB.motor_strength[1]
        assert LAB.robot_mass_scale[0] <= mm.robot_mass_scale == d["lab.robot_mass_scale"] <= LAB.robot_mass_scale[1]
        assert abs(d["lab.robot_mass_scale"] - 1.0) <= 0.08
        assert LAB.object_mass_scale[0] <= mm.object_mass_scale <= LAB.object_mass_scale[1]
        assert LAB.ground_friction[0] <= scene.ground_friction == d["ground_friction"] <= LAB.ground_friction[1]
        assert mm.latency_ticks == d["lab.latency_ticks"] and 0 <= mm.latency_ticks <= 3
        for k, sd in LAB.noise:
            assert getattr(mm, k) == pytest.approx(sd)
        ticks.add(mm.latency_ticks)
    assert ticks == {0, 1, 2, 3}


def test_lab_composes_with_the_cases_mismatch() -> None:
    _, scene, d = _scene("hop-level", 5, 0, randomize="lab", motor_strength="0.9", latency_ticks="2",
                         noise_imu_rad="0.002")
    mm = scene.mismatch
    assert mm.motor_strength == pytest.approx(0.9 * d["lab.motor_strength"])
    assert mm.latency_ticks == 2 + d["lab.latency_ticks"]
    assert mm.noise_imu_rad == pytest.approx(np.hypot(0.002, dict(LAB.noise)["noise_imu_rad"]))


# -- all ----------------------------------------------------------------------------------------
def test_all_draws_placement_first_then_the_object_then_the_lab() -> None:
    _, scene, d = _scene("mount-cart", 9, 2, randomize="all")
    _, _, placed = _scene("mount-cart", 9, 2, randomize="placement")
    # placement's draws come first from the same stream: the same placement and mass
    assert d["object_dx_m"] == placed["object_dx_m"] and d["object_mass_scale"] == placed["object_mass_scale"]
    obj = scene.objects[0]
    assert obj.lateral_friction is None and d["object_friction"] == obj.spec.p("surface.lateral_friction")
    assert scene.ground_friction == d["ground_friction"] != placed["ground_friction"]  # lab's, the later
    assert obj.mass_scale == placed["object_mass_scale"]
    assert scene.mismatch.object_mass_scale == d["lab.object_mass_scale"]  # the two multiply in the world


def test_profiles_are_separate_configurations() -> None:
    """A profile is part of the trial's configuration hash: report never pools two."""
    from pedictl.analysis.report import variant_labels
    from pedictl.execution import campaign as camp

    cells = [camp.Cell("mount-stool-level", 1, {"randomize": p}, "pybullet") for p in PROFILES]
    plan = camp.prepare(cells, 1010)
    hashes = [p.trial_config_hash for p in plan.planned]
    assert len(set(hashes)) == len(PROFILES)
    again = camp.prepare([camp.Cell("mount-stool-level", 1, {"randomize": "true"}, "pybullet")], 1010)
    assert again.planned[0].trial_config_hash == hashes[PROFILES.index("placement")]

    class Run:
        config = plan.config
        config_hash = "x"

    labels = variant_labels([Run()])
    assert labels[hashes[PROFILES.index("lab")]] == "randomize=lab"


# -- the CLI and one short trial ----------------------------------------------------------------
def _cli(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


@pytest.mark.parametrize("args, words", [
    (("mount-cart", "--randomize", "lap"), "'lap' is not a randomization profile"),
    (("hop-level", "--randomize"), "hop-level has no object"),
    (("hop-level", "--randomize", "objects"), "its profiles: lab"),
    (("--randomize", "mount-cart"), "give the case before --randomize"),
    (("mount-cart", "--set", "randomize=lap"), "'lap' is not a randomization profile"),
])
def test_cli_refuses_a_bad_profile_in_one_line(tmp_path, args, words) -> None:
    db = tmp_path / "t.db"
    res = _cli("run", *args, "--db", str(db))
    assert res.exit_code == 2 and words in res.output
    assert len(res.output.strip().splitlines()) == 1 and not db.exists()


def test_cli_records_the_profile_and_the_draws(tmp_path) -> None:
    """One short trial (0.05 s) of a drawn stool with the lab's mismatch: the world is built from
    the drawn geometry and the draws and profile are recorded."""
    from pedictl.store.writer import Store

    db = tmp_path / "t.db"
    res = _cli("run", "mount-stool-level", "--randomize", "all", "--trials", "1", "--seed", "1010",
               "--max-time", "0.1", "--db", str(db), "--json")
    assert res.exit_code in (0, 1), res.output
    assert json.loads(res.stdout)["counts"]["truncated"] == 1
    with Store.open(db, create=False) as store:
        run = store.list_runs()[0]
        assert "--set randomize=all" in run.command  # the command reproduces the run
        t = store.get_trial(store.list_trials(run_id=run.id)[0].id)
    _, scene, draws = _scene("mount-stool-level", 1010, 0, randomize="all")
    assert t.params["draws"] == pytest.approx(draws)
    assert t.params["randomization"]["randomize"] == "all"
    assert t.params["object"]["params"]["base"]["radius_m"] == draws["object.base.radius_m"]
    engine = t.params["engine"]
    assert json.dumps(engine)  # the backend's record of the trial's world is kept
    assert dataclasses.asdict(scene.mismatch)["latency_ticks"] == draws["lab.latency_ticks"]


@pytest.mark.parametrize("value, profile", [('"lab"', "lab"), ("true", "placement"), ('"all"', "all"), ("false", None)])
def test_a_tune_space_file_names_its_profile(tmp_path, value, profile) -> None:
    from pedictl.tuning.search import load_space

    f = tmp_path / "space.toml"
    f.write_text(f'case = "mount-cart"\nrandomize = {value}\n[params]\nhold_kp = {{lo = 50, hi = 500}}\n')
    assert load_space(f).randomize == profile


def test_a_tune_space_file_with_a_bad_profile_is_refused(tmp_path) -> None:
    from pedictl.tuning.search import TuneError, load_space

    f = tmp_path / "space.toml"
    f.write_text('randomize = "lap"\n[params]\nhold_kp = {lo = 50, hi = 500}\n')
    with pytest.raises(TuneError, match="'lap' is not a randomization profile"):
        load_space(f)
    res = _cli("tune", "hop-level", "--param", "kp_x=40:80", "--randomize", "objects", "--db", str(tmp_path / "t.db"))
    assert res.exit_code == 2 and "hop-level has no object" in res.output


def test_a_campaign_file_names_profiles_as_sets(tmp_path) -> None:
    from pedictl.execution import campaign as camp
    from pedictl.execution.campaign_file import load_campaign

    f = tmp_path / "c.toml"
    f.write_text('[[cells]]\ncases = ["mount-cart"]\nsets = [{randomize = "lab"}, {randomize = true}]\ntrials = 1\n')
    spec = load_campaign(f)
    plan = camp.prepare(spec.cells, 1010)
    assert [p.params["randomize"] for p in plan.planned] == ["lab", "placement"]


@pytest.mark.parametrize("profile", ["objects", "lab", "all"])
def test_the_simulators_draws_are_refused_on_the_robot(profile) -> None:
    from pedictl.execution import campaign as camp

    with pytest.raises(camp.CampaignError, match="the simulator's, not backend hardware"):
        camp.prepare([camp.Cell("mount-cart", 1, {"randomize": profile}, "hardware")], 1010,
                     backend_options={"robot": "udp://127.0.0.1:9"})


def test_the_former_booleans_configurations_keep_their_hash() -> None:
    """``none`` and ``placement`` are hashed as the boolean was (a hop had no such key), so trial
    keys, resumes and report rows recorded before profiles existed stay the same."""
    from pedictl.execution import campaign as camp

    cells = [camp.Cell("mount-cart", 1, {}, "pybullet"), camp.Cell("mount-cart", 1, {"randomize": "placement"}, "pybullet"),
             camp.Cell("mount-cart", 1, {"randomize": "lab"}, "pybullet"), camp.Cell("hop-level", 1, {}, "pybullet"),
             camp.Cell("hop-level", 1, {"randomize": "lab"}, "pybullet")]
    shown = [p.trial_config["behavior_params"] for p in camp.prepare(cells, 1010).planned]
    assert [s.get("randomize", "absent") for s in shown] == [False, True, "lab", "absent", "lab"]
