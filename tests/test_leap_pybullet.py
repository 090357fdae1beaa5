"""Layer 3: the leap onto the boxes on pybullet, judged by the real criteria."""

from __future__ import annotations

from pathlib import Path

import pytest

from pedictl.records import Outcome

from campaign_floors import floor_for
from pybullet_helpers import backend  # noqa: F401  (the module's world: a fixture)
from pybullet_helpers import case_trial as _trial

MID_BOX = str(Path(__file__).resolve().parent.parent / "examples" / "objects" / "mid_box.toml")


def test_low_box_leap_lands_on_the_ledge_through_the_papers_modes(backend) -> None:
    rec = _trial(backend, "leap-low-box")
    assert rec.outcome is Outcome.SUCCESS, rec.reason
    visited = [rec.transitions[0].src] + [t.dst for t in rec.transitions]
    assert visited[:4] == ["CROUCH", "DSG", "SSG", "A1"] and "DSS" in visited and visited[-1] == "STAND"
    guards = {t.src: t.guard for t in rec.transitions}
    # What this model does (see docs/behaviors.md, Leap): DSG ends on the front stroke, not on
    # guard (15); SSG ends on the rear toes leaving, not on guard (16); DSS ends on guard (5).
    assert guards["DSG"] == "front_stroke_end" and guards["SSG"] == "rear_liftoff"
    assert guards["DSS"] == "G_DSS_A2"
    m = rec.metrics
    assert m["liftoff_in_basin"] == 1.0 and m["mode_sequence_ok"] == 1.0
    assert 0.0 <= m["saturation_frac.DSS"] <= 1.0 and "saturation_frac.DSG" in m
    assert m["corner_clearance_base_m"] >= 0.02 and m["corner_clearance_m"] >= 0.02
    eq17 = [p for p in rec.predictions if p.name == "R_DSS_DSL"]
    assert {p.quantity for p in eq17} == {"touchdown_t_rear", "touchdown_t_front"}
    assert all(p.actual is not None for p in eq17)
    assert rec.params["departures"] and rec.params["L"]["L1"] == pytest.approx(0.22)
    # The front legs' sub-modes in A1/TD1 (region "front"), recorded as switches and per tick.
    subs = [(t.src, t.dst) for t in rec.transitions if t.src.startswith("front:")]
    assert subs == [("front:TUCK", "front:OVER"), ("front:OVER", "front:DESCEND")]
    a1 = next(t.t_s for t in rec.transitions if t.dst == "A1")
    over = next(t.t_s for t in rec.transitions if t.dst == "front:OVER")
    dss = next(t.t_s for t in rec.transitions if t.dst == "DSS")
    assert a1 <= over < dss
    ch, t = rec.trajectory.get("region.front"), rec.trajectory.get("t")
    assert ch[(t > over) & (t < dss)].min() >= 1 and set(ch.tolist()) <= {0.0, 1.0, 2.0}


@pytest.mark.slow
def test_low_box_campaign_five_of_five(backend) -> None:
    """Measured: 5/5 with run seeds 0 and 1 (nominal world), corner clearance 4.0-5.4 cm."""
    recs = [_trial(backend, "leap-low-box", i) for i in range(5)]
    assert [r.outcome for r in recs].count(Outcome.SUCCESS) == 5
    assert min(r.metrics["corner_clearance_m"] for r in recs) >= 0.02


@pytest.mark.slow
def test_low_box_randomized_campaign(backend) -> None:
    """Measured: 20/20 with run seeds 0, 1 and 2 (placement +-2 cm, ground and ledge friction
    0.4-0.8); every link at least 2.7 cm from the box's corner."""
    recs = [_trial(backend, "leap-low-box", i, seed=0, randomize=True) for i in range(20)]
    assert [r.outcome for r in recs].count(Outcome.SUCCESS) >= floor_for("leap-low-box", 20)
    assert min(r.metrics["corner_clearance_m"] for r in recs if r.outcome is Outcome.SUCCESS) >= 0.02


@pytest.mark.slow
def test_a_users_box_between_the_two_heights(backend) -> None:
    """A 0.25 m box from an object file, nothing else given: its top picks the high box's targets
    (catalog.LEAP_SETTING_BY_TOP; the height sweep gave them 19/20 at 0.24 and at 0.26 m,
    docs/experiments/leap-targets-by-height.md)."""
    recs = [_trial(backend, "leap-low-box", i, object=MID_BOX) for i in range(5)]
    assert [r.outcome for r in recs].count(Outcome.SUCCESS) >= 4, [r.reason for r in recs]
    assert all(r.params["L"]["L1"] == pytest.approx(0.25) and r.params["setting"] == "leap-high-box" for r in recs)


@pytest.mark.slow
def test_high_box_campaign_five_of_five(backend) -> None:
    """Measured: 5/5 with run seeds 0 and 2-7, 4/5 with seed 1 (nominal world), every take-off on
    guard (5) inside the basin at the paper's (1.1, 2.0) m/s. The front lower links pass the corner
    0.5-1.0 cm away in DSS0 (chassis >= 4.4 cm, motors >= 8.1 cm): the legs are below the 2 cm
    robustness target, so for them only "no contact" is asserted (docs/behaviors.md, Leap)."""
    recs = [_trial(backend, "leap-high-box", i) for i in range(5)]
    assert [r.outcome for r in recs].count(Outcome.SUCCESS) == 5, [r.reason for r in recs]
    assert all(r.metrics["liftoff_in_basin"] == 1.0 for r in recs)
    assert min(r.metrics["corner_clearance_base_m"] for r in recs) >= 0.02
    assert min(r.metrics["corner_clearance_motors_m"] for r in recs) >= 0.02
    assert min(r.metrics["corner_clearance_m"] for r in recs) > 0.0


@pytest.mark.slow
def test_high_box_randomized_campaign(backend) -> None:
    """Measured: 19/20 on run seed 0 (seeds 0-9: 19, 20, 19, 18, 19, 19, 18, 20, 20, 19 of 20;
    placement +-2 cm, ground and ledge friction 0.4-0.8). The chassis and motors pass the corner
    >= 2 cm away in 18 of the 19 successes (186 of 191 on seeds 0-9); the front lower links do not
    (0.1-0.8 cm), so the links are only required to miss it."""
    recs = [_trial(backend, "leap-high-box", i, seed=0, randomize=True) for i in range(20)]
    assert [r.outcome for r in recs].count(Outcome.SUCCESS) >= floor_for("leap-high-box", 20), [r.reason for r in recs]
    ok = [r for r in recs if r.outcome is Outcome.SUCCESS]
    assert all(r.metrics["liftoff_in_basin"] == 1.0 for r in ok)
    assert min(r.metrics["corner_clearance_base_m"] for r in ok) >= 0.01
    body = [min(r.metrics["corner_clearance_base_m"], r.metrics["corner_clearance_motors_m"]) for r in ok]
    assert sum(c >= 0.02 for c in body) >= len(ok) - 2, body


# Poses where the corner is closest in the high box's trials: the body's x and z from the box's
# near top edge [m], its pitch [rad], and each pair's leg: ("toe", x, z) a toe at (x, z) from
# the edge [m], or ("posture", r, world angle) [m, rad].
_CORNER_POSES = {
    "DSS0 crouch bottom (front lower links 0.6-1 cm)":
        (-0.205, 0.294 - 0.32, 0.876, ("toe", 0.12, 0.0), ("toe", -0.30, -0.32)),
    "DSS0, body 8 cm farther forward": (-0.125, -0.02, 0.880, ("toe", 0.12, 0.0), ("toe", -0.22, -0.32)),
    "A2, rear legs over the corner": (0.06, 0.505 - 0.32, 0.68, ("posture", 0.18, 0.0), ("posture", 0.12, 0.0)),
}


@pytest.mark.parametrize("pose", sorted(_CORNER_POSES))
def test_corner_clearance_outline_agrees_with_pybullet_collision_shapes(backend, pose: str) -> None:
    """The corner clearance every leap trial records is computed from an outline of the
    robot (``leap_geometry``), not read from the engine. Checked here against pybullet's own
    collision shapes: the robot is posed (no stepping) by the high box, a 1 mm probe cylinder
    lies along the box's near top edge, and ``getClosestPoints`` gives each link's distance
    to it. The outline's lower links, motors and chassis agree within 2 mm, and its upper
    links are never farther than the engine's (the outline runs them from the hip axis)."""
    import math

    import numpy as np
    import pybullet

    from controllers.behaviors.leap_geometry import corner_clearance_parts
    from pedictl.execution.catalog import get_case
    from robots.minitaur import constants as C

    behavior = get_case("leap-high-box").make({})
    scene, _ = behavior.scene(np.random.default_rng(0))
    backend.reset(scene)
    pb, rob, cid = backend.client(), backend.robot_id(), backend.client().client_id
    box = backend.placed[0].body_id
    edge = pb.getBasePositionAndOrientation(box)[0][0] - behavior.length_m / 2.0
    l1 = behavior.ledge.top_m
    dx, dz, phi, front, rear = _CORNER_POSES[pose]
    x, z = edge + dx, l1 + dz
    c, s = math.cos(phi), math.sin(phi)
    q = np.zeros(8)
    for leg in range(4):
        fore = 1.0 if C.LEG_IS_FRONT[leg] else -1.0
        hx, hz = x + fore * C.HIP_X_M * c, z + fore * C.HIP_X_M * s
        kind, a, b = front if fore > 0 else rear
        if kind == "toe":
            tx, tz = edge + a, l1 + b
            r, world = math.hypot(tx - hx, tz - hz), math.atan2(tx - hx, -(tz - hz))
        else:
            r, world = a, b
        q[2 * leg], q[2 * leg + 1] = backend.set_leg_polar(leg, r, world - phi)
    pb.resetBasePositionAndOrientation(rob, [x, 0.0, z], pb.getQuaternionFromEuler([0.0, -phi, 0.0]))
    probe_r = 0.001
    shape = pybullet.createCollisionShape(pybullet.GEOM_CYLINDER, radius=probe_r, height=0.6, physicsClientId=cid)
    probe = pybullet.createMultiBody(0, shape, -1, [edge, 0.0, l1], pybullet.getQuaternionFromEuler([math.pi / 2, 0, 0]),
                                     physicsClientId=cid)
    pybullet.setCollisionFilterGroupMask(probe, -1, 0, 0, physicsClientId=cid)
    names = {pb.getJointInfo(rob, j)[12].decode(): j for j in range(pb.getNumJoints(rob))}

    def engine(prefix: str) -> float:
        links = [-1] if prefix == "base" else [j for n, j in names.items() if n.startswith(prefix)]
        d = [p[8] + probe_r for j in links
             for p in pybullet.getClosestPoints(rob, probe, 0.08, linkIndexA=j, physicsClientId=cid)]
        return min(d) if d else math.inf

    outline = {k: float(v[0]) for k, v in corner_clearance_parts(
        np.array([x]), np.array([z]), np.array([phi]), q.reshape(8, 1), edge, l1).items()}
    checked = []
    for leg, ab in enumerate(C.LEG_ABBREV):
        end = ("front_" if C.LEG_IS_FRONT[leg] else "back_") + ("left" if C.LEG_SIDE[leg] > 0 else "right")
        got = engine(f"lower_leg_{end}")
        if min(got, outline[f"lower.{ab}"]) < 0.05:
            assert outline[f"lower.{ab}"] == pytest.approx(got, abs=0.002), (ab, "lower", got)
            checked.append(ab)
        got = engine(f"motor_{end}")
        if min(got, outline[f"motor.{ab}"]) < 0.08:
            assert outline[f"motor.{ab}"] == pytest.approx(got, abs=0.002), (ab, "motor", got)
        assert outline[f"upper.{ab}"] <= engine(f"upper_leg_{end}") + 0.001, (ab, "upper")
    chassis = engine("base")
    if min(chassis, outline["chassis"]) < 0.08:
        assert outline["chassis"] == pytest.approx(chassis, abs=0.002), chassis
    assert len(checked) >= 2, checked  # a pair's lower links near the corner in every pose
