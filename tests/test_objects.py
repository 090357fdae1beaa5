"""Objects: data files, validation, URDFs pybullet loads, casters that roll, cage regions."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pybullet
import pybullet_data
import pytest

import objects as O
from objects.model import PARAMETERS
from robots.minitaur.pybullet_backend import Engine

# One xdist worker runs the module (pyproject.toml: --dist loadgroup): its module-scoped world once.
pytestmark = pytest.mark.xdist_group("objects")

WHEELED = ("stool", "low_cart", "high_cart")
DT_S = 1e-3


def _world() -> Engine:
    e = Engine(pybullet.DIRECT)
    e.setAdditionalSearchPath(pybullet_data.getDataPath())
    e.setGravity(0.0, 0.0, -9.81)
    e.setPhysicsEngineParameter(fixedTimeStep=DT_S)
    e.plane = e.loadURDF("plane.urdf")
    return e


@pytest.fixture
def world():
    e = _world()
    yield e
    e.disconnect()


def _steps(e: Engine, seconds: float, obj: O.PlacedObject | None = None,
           force: tuple[float, float, float] | None = None) -> None:
    for _ in range(round(seconds / DT_S)):
        if force is not None:
            e.applyExternalForce(obj.body_id, -1, force, obj.com_world(), pybullet.WORLD_FRAME)
        e.stepSimulation()


# -- built-ins ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", O.BUILTIN_OBJECTS)
def test_builtin_loads_and_pybullet_mass_matches(world, name: str) -> None:
    spec = O.load_object(name)
    assert spec.name == name and spec.kind in O.KINDS
    assert spec.wheeled == (spec.kind != "box")
    obj = O.place_object(world, spec, 0.7, 0.1, 0.4)
    if spec.wheeled:
        assert obj.total_mass_kg() == pytest.approx(spec.mass_kg, rel=0.01)
        assert len(obj.joint_ids) == 2 * spec.n_casters
    else:
        assert spec.mass_kg == 0.0 and obj.total_mass_kg() == 0.0
    st = obj.state()  # the object frame's origin, not the base's centre of mass
    assert (st.x, st.y, st.z, st.yaw) == pytest.approx((0.7, 0.1, 0.0, 0.4), abs=1e-6)
    assert O.load_object(name) == spec
    assert O.object_urdf_path(spec) == O.object_urdf_path(O.load_object(name))  # by content


EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples" / "objects").glob("*.toml"))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_every_example_object_file_loads_and_builds(world, path: Path) -> None:
    """The object files the docs point users at load, and their worlds build in pybullet."""
    spec = O.load_object(str(path))
    assert spec.name == path.stem and spec.kind in O.KINDS
    obj = O.place_object(world, spec, 0.7)
    assert obj.state().x == pytest.approx(0.7, abs=1e-6)


def test_the_slippery_ledge_is_the_low_box_with_friction_04_on_its_top() -> None:
    low, slip = O.load_object("low_box"), O.load_object(str(EXAMPLES[0].parent / "slippery_box.toml"))
    assert slip.p("surface.lateral_friction") == 0.4 and low.p("surface.lateral_friction") == 0.8
    for key in ("box.length_m", "box.width_m", "box.height_m"):
        assert slip.p(key) == low.p(key), key


@pytest.mark.parametrize("name", WHEELED)
def test_only_the_wheels_touch_the_floor(world, name: str) -> None:
    spec = O.load_object(name)
    obj = O.place_object(world, spec, 0.0)
    _steps(world, 0.2)
    links = {c[3] for c in world.getContactPoints(bodyA=obj.body_id, bodyB=world.plane)}
    names = {world.getJointInfo(obj.body_id, i)[12].decode() for i in links if i >= 0}
    assert -1 not in links
    assert names == {f"wheel_{k}" for k in range(spec.n_casters)}
    assert abs(obj.state().z) < 1e-3


def test_heights_and_l_params() -> None:
    stool = O.load_object("stool")
    assert stool.landing_height_m == pytest.approx(0.06)
    assert stool.clear_height_m == pytest.approx(0.08)
    assert stool.max_height_m == pytest.approx(0.47)
    assert stool.near_outer_x_m == pytest.approx(-0.19)
    assert stool.near_edge_x_m == pytest.approx(-0.178)
    assert stool.l_params(0.3) == pytest.approx({"L0": 0.3, "L1": 0.06, "L2": 0.47})
    low, high = O.load_object("low_cart"), O.load_object("high_cart")
    assert (low.max_height_m, high.max_height_m) == pytest.approx((0.54, 0.72))
    assert low.clear_height_m - low.landing_height_m > stool.clear_height_m - stool.landing_height_m
    assert low.near_edge_x_m == pytest.approx(-0.288)
    box = O.load_object("high_box")
    assert box.l_params(0.45) == pytest.approx({"L0": 0.45, "L1": 0.32, "L2": 0.72})
    assert box.max_height_m == math.inf and box.near_edge_x_m == pytest.approx(-0.36)
    d = stool.to_dict()
    assert d["kind"] == "stool" and d["params"]["base"]["rim_height_m"] == 0.02


# -- casters -----------------------------------------------------------------------------
PUSH_DIRECTIONS = {"x": 0.0, "y": 90.0, "diagonal": 45.0}


@pytest.fixture(scope="module")
def settled():
    """Per wheeled object: a world where it has settled 0.5 s at x = 0.7, saved."""
    worlds = {}
    for name in WHEELED:
        e = _world()
        obj = O.place_object(e, O.load_object(name), 0.7)
        _steps(e, 0.5)
        worlds[name] = (e, obj, e.saveState())
    yield worlds
    for e, _, _ in worlds.values():
        e.disconnect()


@pytest.mark.parametrize("direction", PUSH_DIRECTIONS)
@pytest.mark.parametrize("name", WHEELED)
def test_casters_roll_and_swivel_under_a_10_n_push(settled, name: str, direction: str) -> None:
    e, obj, saved = settled[name]
    e.restoreState(saved)
    a = math.radians(PUSH_DIRECTIONS[direction])
    s0 = obj.state()
    t0 = time.perf_counter()
    _steps(e, 0.5, obj, (10.0 * math.cos(a), 10.0 * math.sin(a), 0.0))
    wall = time.perf_counter() - t0
    s1 = obj.state()
    dx, dy = s1.x - s0.x, s1.y - s0.y
    moved = math.hypot(dx, dy)
    print(f"{name} push {direction}: moved {moved * 100:.1f} cm ({wall * 1000:.0f} ms wall)")
    assert moved > 0.05
    # ... along the push (within 15 deg), upright.
    assert abs(math.atan2(dy, dx) - a) < math.radians(15)
    assert abs(s1.roll) < 0.01 and abs(s1.pitch) < 0.01


@pytest.mark.parametrize("name", WHEELED)
def test_wheeled_objects_do_not_creep(settled, name: str) -> None:
    e, obj, saved = settled[name]
    e.restoreState(saved)
    s0 = obj.state()
    _steps(e, 1.0)
    s1 = obj.state()
    drift = math.hypot(s1.x - s0.x, s1.y - s0.y)
    print(f"{name} drift in 1 s: {drift * 1000:.3f} mm; since placement "
          f"{math.hypot(s1.x - 0.7, s1.y) * 1000:.3f} mm")
    assert drift < 0.005
    assert math.hypot(s1.x - 0.7, s1.y) < 0.005  # settling included


def test_box_does_not_move_under_a_50_n_push(world) -> None:
    obj = O.place_object(world, O.load_object("low_box"), 0.7)
    _steps(world, 0.5, obj, (50.0, 0.0, 0.0))
    st = obj.state()
    assert math.hypot(st.x - 0.7, st.y) < 1e-9 and st.yaw == pytest.approx(0.0, abs=1e-9)


def test_set_dynamics_scales_mass_and_sets_friction(world) -> None:
    spec = O.load_object("low_cart")
    obj = O.place_object(world, spec, 0.7)
    obj.set_dynamics(mass_scale=1.5, lateral_friction=0.4)
    obj.set_dynamics(mass_scale=1.5, lateral_friction=0.4)  # absolute, not cumulative
    assert obj.total_mass_kg() == pytest.approx(1.5 * spec.mass_kg, rel=1e-9)
    assert {world.getDynamicsInfo(obj.body_id, i)[1] for i in obj.links} == {0.4}
    obj.set_dynamics()
    assert obj.total_mass_kg() == pytest.approx(spec.mass_kg, rel=1e-9)
    assert {world.getDynamicsInfo(obj.body_id, i)[1] for i in obj.links} == {0.8}


# -- cage regions ------------------------------------------------------------------------
def test_stool_cage_region_follows_the_round_rim() -> None:
    spec = O.load_object("stool")
    cage = spec.cage_region()
    z = spec.landing_height_m + 0.01
    assert cage.contains(-0.17, 0.0, z)  # just inside the near rim
    assert cage.contains(-0.14, 0.1, z)  # where a toe stands, rim curving away
    assert not cage.contains(-0.17, 0.1, z)  # that is inside the rim itself, or beyond
    assert not cage.contains(-0.185, 0.0, z)  # in the rim
    assert not cage.contains(-0.10, 0.0, z)  # too far in (7.8 cm behind the rim)
    assert not cage.contains(-0.17, 0.0, spec.landing_height_m - 0.01)  # below the floor
    assert not cage.contains(-0.17, 0.0, spec.landing_height_m + 0.04)  # not resting on it
    assert not cage.contains(0.17, 0.0, z)  # far side
    assert cage.near_face_x(0.0) == pytest.approx(spec.near_edge_x_m)
    assert cage.near_face_x(0.1) == pytest.approx(-math.sqrt(0.178**2 - 0.1**2), abs=2e-3)


@pytest.mark.parametrize("name", ["low_cart", "high_box"])
def test_straight_cage_regions(name: str) -> None:
    spec = O.load_object(name)
    cage = spec.cage_region()
    x0, z = spec.near_edge_x_m, spec.landing_height_m + 0.005
    assert cage.contains(x0 + 0.01, 0.1, z) and cage.contains(x0 + 0.01, -0.1, z)
    assert not cage.contains(x0 - 0.005, 0.1, z)
    assert not cage.contains(x0 + spec.p("cage.depth_m") + 0.01, 0.1, z)
    assert not cage.contains(x0 + 0.01, spec.p("cage.half_width_m") + 0.01, z)


def test_in_cage_after_placing_with_yaw(world) -> None:
    spec = O.load_object("stool")
    x0, y0, yaw = 0.7, 0.05, 1.2
    obj = O.place_object(world, spec, x0, y0, yaw)
    local = (-0.16, 0.05, spec.landing_height_m + 0.01)
    c, s = math.cos(yaw), math.sin(yaw)
    wx, wy = x0 + c * local[0] - s * local[1], y0 + s * local[0] + c * local[1]
    assert obj.world_to_object(wx, wy, local[2]) == pytest.approx(local, abs=1e-6)
    assert obj.in_cage(wx, wy, local[2])
    assert not obj.in_cage(x0 + local[0], y0 + local[1], local[2])  # yaw matters
    assert not obj.in_cage(wx, wy, local[2] + 0.05)


# -- validation --------------------------------------------------------------------------
def _user_file(tmp_path: Path, text: str, name: str = "my_stool.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _stool_text() -> str:
    return (Path(O.load_object("stool").source)).read_text()


def _error(path: Path) -> str:
    with pytest.raises(O.ObjectFileError) as exc:
        O.load_object(path)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"{path}: ")
    return msg


def test_missing_key(tmp_path: Path) -> None:
    text = _stool_text().replace("rim_height_m = 0.02", "")
    msg = _error(_user_file(tmp_path, text))
    assert msg.endswith("missing key base.rim_height_m (allowed [0.005, 0.06] m)")


def test_unknown_key(tmp_path: Path) -> None:
    text = _stool_text().replace("[base]\n", '[base]\ncolour = "red"\n')
    msg = _error(_user_file(tmp_path, text))
    assert "unknown key base.colour (allowed keys: base.radius_m, " in msg
    msg = _error(_user_file(tmp_path, _stool_text() + "\n[legs]\nn = 3\n"))
    assert "unknown key legs (allowed keys for a stool: kind, name, description, base," in msg


def test_out_of_range(tmp_path: Path) -> None:
    text = _stool_text().replace("rim_height_m = 0.02", "rim_height_m = 0.2")
    msg = _error(_user_file(tmp_path, text))
    assert msg.endswith("base.rim_height_m = 0.2 is out of range [0.005, 0.06] m")


def test_wrong_type(tmp_path: Path) -> None:
    text = _stool_text().replace("rim_height_m = 0.02", 'rim_height_m = "high"')
    msg = _error(_user_file(tmp_path, text))
    assert msg.endswith("base.rim_height_m = 'high' has the wrong type "
                        "(expected a number in [0.005, 0.06] m)")
    msg = _error(_user_file(tmp_path, _stool_text().replace("count = 5", "count = 5.0")))
    assert "casters.count = 5.0 has the wrong type (expected an integer in [3, 8])" in msg


def test_broken_toml(tmp_path: Path) -> None:
    text = _stool_text().replace("rim_height_m = 0.02", "rim_height_m = ")
    line = [ln.startswith("rim_height_m = ") for ln in text.splitlines()].index(True) + 1
    msg = _error(_user_file(tmp_path, text))
    assert "TOML syntax error" in msg and f"line {line}" in msg


def test_unknown_kind(tmp_path: Path) -> None:
    msg = _error(_user_file(tmp_path, _stool_text().replace('kind = "stool"', 'kind = "chair"')))
    assert msg.endswith("unknown kind 'chair' (allowed: stool, cart, box)")


def test_cross_checks(tmp_path: Path) -> None:
    low_seat = _stool_text().replace("floor_top_m = 0.06", "floor_top_m = 0.15").replace(
        "underside_m = 0.47", "underside_m = 0.35")
    msg = _error(_user_file(tmp_path, low_seat))
    assert "seat.underside_m = 0.35 must be at least rim top + 0.2 m = 0.37 m" in msg
    wide = _stool_text().replace("radius_m = 0.16 ", "radius_m = 0.18 ")
    msg = _error(_user_file(tmp_path, wide))
    assert "casters.radius_m + casters.trail_m = 0.2 m must be within base.radius_m" in msg
    cart = Path(O.load_object("low_cart").source).read_text()
    big_wheels = cart.replace("wheel_radius_m = 0.03", "wheel_radius_m = 0.058")
    msg = _error(_user_file(tmp_path, big_wheels, "cart.toml"))
    assert "casters.wheel_radius_m = 0.058 must be at least 0.005 m below the lower underside" in msg


def test_not_a_file() -> None:
    with pytest.raises(O.ObjectFileError, match="no such file, and not a built-in object"):
        O.load_object("no_such_stool")


def test_overrides_are_validated() -> None:
    spec = O.load_object("stool")
    heavy = spec.with_overrides({"mass_scale": 1.2, "surface.lateral_friction": 0.5})
    assert heavy.mass_kg == pytest.approx(1.2 * spec.mass_kg)
    assert heavy.p("surface.lateral_friction") == 0.5 and spec.p("surface.lateral_friction") == 0.8
    assert spec.with_overrides({"seat": {"underside_m": 0.5}}).max_height_m == 0.5
    with pytest.raises(O.ObjectFileError, match=r"\(overrides\): surface.lateral_friction = 5 "
                                                r"is out of range \[0.1, 2\]"):
        spec.with_overrides({"surface.lateral_friction": 5})
    with pytest.raises(O.ObjectFileError, match="unknown key seat.colour"):
        spec.with_overrides({"seat.colour": 1})


def test_user_stool_loads_and_places(tmp_path: Path, world) -> None:
    text = _stool_text()
    for old, new in [('name = "stool"', 'name = "big stool"'), ("radius_m = 0.19", "radius_m = 0.24"),
                     ("floor_top_m = 0.06", "floor_top_m = 0.09"),
                     ("rim_height_m = 0.02", "rim_height_m = 0.03"),
                     ("underside_m = 0.47", "underside_m = 0.55"),
                     ("count = 5", "count = 6"), ("radius_m = 0.16 ", "radius_m = 0.20 ")]:
        assert old in text
        text = text.replace(old, new, 1)
    spec = O.load_object(_user_file(tmp_path, text))
    assert (spec.name, spec.clear_height_m, spec.near_outer_x_m) == ("big stool", pytest.approx(0.12), -0.24)
    obj = O.place_object(world, spec, 0.7)
    assert obj.total_mass_kg() == pytest.approx(spec.mass_kg, rel=0.01)
    _steps(world, 0.5)
    st = obj.state()
    assert math.hypot(st.x - 0.7, st.y) < 0.005 and abs(st.z) < 1e-3


def test_ranges_table() -> None:
    md = O.ranges_markdown("stool", [O.load_object("stool")])
    for key in PARAMETERS["stool"]:
        assert f"`{key}`" in md
    assert "| `base.rim_height_m` | 0.005–0.06 | m |" in md
    assert md.count("\n") == len(PARAMETERS["stool"]) + 2



@pytest.mark.parametrize("name", O.BUILTIN_OBJECTS)
def test_planar_state_is_state_exactly(world, name: str) -> None:
    """The per-tick tuple read gives the same numbers as the full ObjectState, moving or not."""
    obj = O.place_object(world, O.load_object(name), 0.4, 0.01, 0.05)
    world.resetBaseVelocity(obj.body_id, [0.3, -0.1, 0.0], [0.0, 0.0, 0.7])
    for _ in range(50):
        st = obj.state()
        assert obj.planar_state() == (st.x, st.y, st.z, st.yaw, st.xd, st.yd, st.yaw_rate)
        world.stepSimulation()
