"""Layer 1: five-bar kinematics against finite differences and pybullet's own link positions."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest

from robots.minitaur import constants as C
from robots.minitaur import kinematics as K
from robots.minitaur.urdf import untilted_urdf_path


def test_extension_matches_known_points() -> None:
    # pybullet_envs' initial pose (q_mean = pi/2) and a longer leg, from the model's geometry.
    assert K.extension(math.pi / 2) == pytest.approx(math.sqrt(0.2**2 - 0.115**2), abs=1e-12)
    assert K.extension(2.0) == pytest.approx(0.2183, abs=2e-4)


@pytest.mark.parametrize("r", [0.09, 0.117, 0.163, 0.22, 0.29])
@pytest.mark.parametrize("theta", [-0.6, 0.0, 0.4])
@pytest.mark.parametrize("side", [1, -1])
def test_inverse_kinematics_round_trip(r: float, theta: float, side: int) -> None:
    ql, qr = K.motor_angles(r, theta, side)
    r2, th2 = K.leg_polar(ql, qr, side)
    assert r2 == pytest.approx(r, abs=1e-12)
    assert th2 == pytest.approx(theta, abs=1e-12)


def test_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(200):
        side = int(rng.choice([-1, 1]))
        qm, half = rng.uniform(0.7, 2.6), rng.uniform(-0.8, 0.8)
        ql, qr = qm + half, qm - half
        j = np.array(K.jacobian(ql, qr, side)).reshape(2, 2)

        def toe(a: float, b: float) -> np.ndarray:
            return np.array(K.toe_in_body(*K.leg_polar(a, b, side)))

        fd = np.column_stack([
            (toe(ql + h, qr) - toe(ql - h, qr)) / (2 * h),
            (toe(ql, qr + h) - toe(ql, qr - h)) / (2 * h),
        ])
        assert np.linalg.norm(j - fd) / np.linalg.norm(fd) < 1e-6


def test_torque_matrix_is_minus_jacobian_transpose_in_world_axes() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        side, phi = int(rng.choice([-1, 1])), rng.uniform(-0.4, 0.4)
        ql, qr = rng.uniform(0.8, 2.4) + np.array([1, -1]) * rng.uniform(-0.5, 0.5)
        f = rng.uniform(-30, 30, size=2)
        t = np.array(K.torque_matrix(ql, qr, side, phi)).reshape(2, 2)
        assert np.allclose(t @ f, K.motor_torques_for_force(ql, qr, side, phi, *f), atol=1e-12)
        # Virtual work: the ground's force on the toe times the toe's world velocity equals
        # minus the motor power (the motors push the ground with -f).
        j = np.array(K.jacobian(ql, qr, side)).reshape(2, 2)
        rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
        qdot = rng.normal(size=2)
        assert f @ (rot @ j @ qdot) == pytest.approx(-(t @ f) @ qdot, rel=1e-9, abs=1e-9)


@pytest.fixture(scope="module")
def fixed_minitaur():
    cid = pybullet.connect(pybullet.DIRECT)
    rob = pybullet.loadURDF(str(untilted_urdf_path()), [0, 0, 1], useFixedBase=True, physicsClientId=cid)
    n = pybullet.getNumJoints(rob, physicsClientId=cid)
    joints = {pybullet.getJointInfo(rob, i, physicsClientId=cid)[1].decode(): i for i in range(n)}
    links = {pybullet.getJointInfo(rob, i, physicsClientId=cid)[12].decode(): i for i in range(n)}
    yield cid, rob, joints, links
    pybullet.disconnect(cid)


def _link_point(cid: int, rob: int, link: int, point) -> np.ndarray:
    st = pybullet.getLinkState(rob, link, computeForwardKinematics=True, physicsClientId=cid)
    return np.array(pybullet.multiplyTransforms(st[4], st[5], point, [0, 0, 0, 1])[0])


def test_toe_positions_agree_with_pybullet_over_the_workspace(fixed_minitaur) -> None:
    """Analytic motor and knee angles, set by resetJointState (no settling): the lower-leg
    tips land within 2 mm of the model's toe and the five-bar closes."""
    cid, rob, joints, links = fixed_minitaur
    worst_toe = worst_gap = 0.0
    for r in np.linspace(0.095, 0.30, 8):
        for theta in np.linspace(-0.7, 0.7, 7):
            for li, leg in enumerate(C.LEG_NAMES):
                side = C.LEG_SIDE[li]
                ql, qr = K.motor_angles(r, theta, side)
                knee = K.knee_angle(0.5 * (ql + qr))
                dl, dr = C.MOTOR_DIRECTIONS[2 * li], C.MOTOR_DIRECTIONS[2 * li + 1]
                pybullet.resetJointState(rob, joints[C.MOTOR_NAMES[2 * li]], dl * ql, physicsClientId=cid)
                pybullet.resetJointState(rob, joints[C.MOTOR_NAMES[2 * li + 1]], dr * qr, physicsClientId=cid)
                pybullet.resetJointState(rob, joints[f"knee_{leg}L_link"], dl * knee, physicsClientId=cid)
                pybullet.resetJointState(rob, joints[f"knee_{leg}R_link"], dr * knee, physicsClientId=cid)
                hip = _link_point(cid, rob, links[f"motor_{leg}R_link"], [0, 0, 0])
                tip_r = _link_point(cid, rob, links[f"lower_leg_{leg}R_link"], C.TOE_IN_LOWER_LEG)
                tip_l = _link_point(cid, rob, links[f"lower_leg_{leg}L_link"], C.TOE_IN_LOWER_LEG)
                pivot_r = _link_point(cid, rob, links[f"lower_leg_{leg}R_link"], C.KNEE_CONSTRAINT_POINT_RIGHT)
                pivot_l = _link_point(cid, rob, links[f"lower_leg_{leg}L_link"], C.KNEE_CONSTRAINT_POINT_LEFT)
                tx, tz = K.toe_in_body(r, theta)
                # The base sits at (0, 0, 1) with identity orientation: body axes = world axes.
                for tip in (tip_r, tip_l):
                    worst_toe = max(worst_toe, math.hypot(tip[0] - hip[0] - tx, tip[2] - hip[2] - tz))
                worst_gap = max(worst_gap, float(np.linalg.norm(pivot_r - pivot_l)))
    assert worst_toe < 2e-3, f"toe error {worst_toe * 1000:.2f} mm"
    assert worst_gap < 1e-3, f"five-bar closure gap {worst_gap * 1000:.2f} mm"


def test_com_estimate_agrees_with_pybullets_link_masses() -> None:
    """The controller's whole-robot COM (body state + encoders + link masses) against the
    backend's truth (every link's COM, mass-weighted), over legs swinging in the air and on the
    ground: within 1 mm and 1 cm/s."""
    from robots.backend import Scene
    from robots.minitaur.pybullet_backend import PybulletBackend
    from robots.sagittal import SagittalState

    b = PybulletBackend()
    try:
        b.reset(Scene(start_extension_m=0.15))
        s = SagittalState()
        err = np.zeros(4)
        spread = 0.0
        for i in range(400):
            o = b.read()
            t = b.truth()
            s.update(o)
            err = np.maximum(err, np.abs([s.com_x - t.com_x, s.com_z - t.com_z, s.com_xd - t.com_xd, s.com_zd - t.com_zd]))
            spread = max(spread, abs(t.com_zd - t.zd))
            b.apply([2.0 * math.sin(0.02 * i + k) for k in range(8)])
            b.step()
    finally:
        b.close()
    assert err[0] < 1e-3 and err[1] < 1e-3
    assert err[2] < 0.01 and err[3] < 0.01
    assert spread > 0.05  # the legs really moved the COM apart from the base


def test_sagittal_state_inlines_the_leg_kinematics_exactly() -> None:
    from robots.backend import Observation
    from robots.sagittal import SagittalState

    o = Observation()
    o.q[:] = [1.9, 1.5, 2.2, 2.0, 1.7, 1.8, 2.4, 1.6]
    s = SagittalState().update(o)
    for li in range(4):
        qm = 0.5 * (o.q[2 * li] + o.q[2 * li + 1])
        assert s.r[li] == pytest.approx(K.extension(qm), abs=1e-12)
        assert s.dr[li] == pytest.approx(K.extension_rate(qm), abs=1e-12)
        assert (s.r[li], s.theta[li]) == pytest.approx(K.leg_polar(o.q[2 * li], o.q[2 * li + 1], C.LEG_SIDE[li]))


def test_truth_com_equals_pybullets_mass_weighted_links() -> None:
    """The backend's true COM (base state + motor encoders through the sampled chain model)
    against every link's COM and velocity straight from pybullet, mass-weighted, while the legs
    swing and bend at the knees: equal to pybullet's own numerical precision (1e-7 m, 1e-6 m/s;
    measured ~1e-9)."""
    from robots.backend import Scene
    from robots.minitaur.pybullet_backend import PybulletBackend

    b = PybulletBackend()
    try:
        b.reset(Scene(start_extension_m=0.15))
        pb, rob = b.client(), b.robot_id()
        n = pb.getNumJoints(rob)
        masses = [pb.getDynamicsInfo(rob, i)[0] for i in range(-1, n)]
        total = sum(masses)
        err = np.zeros(6)
        for i in range(300):
            b.read()
            t = b.truth()
            links = pb.getLinkStates(rob, list(range(n)), computeLinkVelocity=1, computeForwardKinematics=1)
            p0, _ = pb.getBasePositionAndOrientation(rob)
            v0, _ = pb.getBaseVelocity(rob)
            p = (masses[0] * np.array(p0) + sum(m * np.array(ls[0]) for m, ls in zip(masses[1:], links))) / total
            v = (masses[0] * np.array(v0) + sum(m * np.array(ls[6]) for m, ls in zip(masses[1:], links))) / total
            got = np.array([t.com_x, t.com_y, t.com_z, t.com_xd, t.com_yd, t.com_zd])
            err = np.maximum(err, np.abs(got - np.concatenate([p, v])))
            b.apply([2.0 * math.sin(0.02 * i + k) for k in range(8)])
            b.step()
    finally:
        b.close()
    assert err[:3].max() < 1e-7, err
    assert err[3:].max() < 1e-6, err


@pytest.mark.parametrize("li", [0, 1, 2, 3])
def test_toe_velocity_from_the_encoders_is_the_derivative_of_the_toes_position(li: int) -> None:
    """SagittalState.toe_xd (the cage hold's D term) against a central difference of the toe's x,
    hip + r sin(theta_a), with body, pitch and motors moving at the given rates."""
    from robots.backend import Observation
    from robots.sagittal import SagittalState

    rng = np.random.default_rng(li)
    q0 = [float(v) for v in rng.uniform(1.2, 2.2, 8)]
    qd = [float(v) for v in rng.uniform(-3.0, 3.0, 8)]
    x0, xd, phi0, phid = 0.1, 0.4, 0.2, -1.5

    def state(t: float) -> SagittalState:
        o = Observation()
        o.q = [a + b * t for a, b in zip(q0, qd)]
        o.qd = list(qd)
        o.x, o.xd, o.phi, o.phid = x0 + xd * t, xd, phi0 + phid * t, phid
        return SagittalState().update(o)

    def toe_x(t: float) -> float:
        s = state(t)
        return s.hip(li in (0, 2))[0] + s.r[li] * s.sin_a[li]

    h = 1e-6
    assert state(0.0).toe_xd(li, qd) == pytest.approx((toe_x(h) - toe_x(-h)) / (2 * h), rel=1e-5, abs=1e-7)
