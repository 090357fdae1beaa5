"""Fore-aft slot hopper (eq. 2) and pinned-hip (eq. 3) templates: models and controllers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.templates.pinned_hip import (
    PinnedHipController,
    PinnedHipGains,
    front_hip_force,
    inertia_about_rear_hip,
    ph_dynamics,
    ph_energy,
)
from controllers.templates.slot_hopper import (
    FrontHipServo,
    FrontHipTarget,
    front_hip_acceleration,
    fsh_dynamics,
    fsh_wrench,
    hip_positions,
    hip_positions_small_angle,
    hip_velocities,
    kappa,
)

G = 9.81
M_B, I_B, D = 6.0, 0.165, 0.21


def rk4(f, y, dt):
    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    return y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


# ---- FSH kinematics ---------------------------------------------------------------------------


def test_hip_positions_front_is_ahead_and_up_when_nose_up():
    xr, zr, xf, zf = hip_positions(1.0, 0.3, 0.2, 0.21)
    assert xf > 1.0 > xr and zf > 0.3 > zr
    assert math.hypot(xf - xr, zf - zr) == pytest.approx(0.42)
    assert (xf + xr) / 2 == pytest.approx(1.0) and (zf + zr) / 2 == pytest.approx(0.3)


def test_small_angle_hips_agree_to_second_order():
    ratios = []
    for phi in (0.1, 0.03, 0.01, 0.003, -0.01):
        ex = np.array(hip_positions(0.4, 0.25, phi, D))
        sa = np.array(hip_positions_small_angle(0.4, 0.25, phi, D))
        err = np.max(np.abs(ex - sa))
        assert err <= D * phi * phi  # O(phi^2) with the constant d/2 < d
        ratios.append(err / phi**2)
    assert ratios[-2] == pytest.approx(D / 2, rel=1e-3)  # x error d(1 - cos phi) ~ d phi^2/2


def test_hip_velocities_are_the_derivative_of_positions():
    rng = np.random.default_rng(0)
    for _ in range(20):
        x, z, phi = rng.normal(size=3)
        xd, zd, phid = rng.normal(size=3)
        h = 1e-6
        p1 = np.array(hip_positions(x + h * xd, z + h * zd, phi + h * phid, D))
        p0 = np.array(hip_positions(x - h * xd, z - h * zd, phi - h * phid, D))
        np.testing.assert_allclose(hip_velocities(xd, zd, phi, phid, D), (p1 - p0) / (2 * h),
                                   atol=1e-7)


def test_kappa_of_minitaur():
    assert kappa(I_B, M_B, D) == pytest.approx(0.165 / (6 * 0.21**2))


# ---- eq. 2 as printed -------------------------------------------------------------------------


def test_fsh_dynamics_reproduces_eq2_as_printed():
    x_r, z_r, u_x, u_z, m, k = 0.05, 0.2, 12.0, 70.0, 6.0, 0.6
    l = math.sqrt(x_r**2 + z_r**2)
    expected = (
        -G * m * k + u_z * (m + 1) / m - u_x * (1 + k) * x_r / (m * k * l),
        -G + u_z * (1 - k) / (m * k) + u_x * (-1 + k) * x_r / (m * k * l),
        u_x / m + u_z * x_r / (m * l),
        u_x / m,
    )
    np.testing.assert_allclose(fsh_dynamics(x_r, z_r, u_x, u_z, m, k), expected, rtol=1e-14)


def test_fsh_dynamics_structure():
    # the front hip's horizontal dynamics mimic the COM's; kappa = 1 decouples z_f from u
    zdd_r, zdd_f, xdd_r, xdd_f = fsh_dynamics(0.0, 0.2, 30.0, 80.0, M_B, 1.0)
    assert xdd_f == pytest.approx(30.0 / M_B)
    assert zdd_f == pytest.approx(-G)
    assert xdd_r == pytest.approx(30.0 / M_B)  # leg vertical: u_z adds nothing horizontally


# ---- FrontHipServo ----------------------------------------------------------------------------


def test_servo_output_at_target_is_the_gravity_feedforward():
    t = FrontHipTarget(x_f=0.3, z_f=0.35, xd_f=0.1, zd_f=-0.2)
    u = FrontHipServo(m_b=M_B)(0.3, 0.35, 0.1, -0.2, t)
    assert u == pytest.approx((0.0, M_B * G), abs=1e-12)
    u0 = FrontHipServo(m_b=M_B, gravity_ff=False)(0.3, 0.35, 0.1, -0.2, t)
    assert u0 == pytest.approx((0.0, 0.0), abs=1e-12)


def test_servo_pushes_toward_the_target():
    t = FrontHipTarget(x_f=0.3, z_f=0.35)
    u_x, u_z = FrontHipServo(m_b=M_B, gravity_ff=False)(0.2, 0.40, 0.0, 0.0, t)
    assert u_x > 0 and u_z < 0


def test_servo_closed_loop_on_a_point_mass():
    """xdd = u_x / m, zdd = -g + u_z / m (eq. 2's xdd_f row and its point-mass reading)."""
    servo = FrontHipServo(m_b=M_B)
    t = FrontHipTarget(x_f=0.30, z_f=0.35)
    k = servo.gains

    def f(y):
        u_x, u_z = servo(y[0], y[1], y[2], y[3], t)
        return np.array([y[2], y[3], u_x / M_B, -G + u_z / M_B])

    y = np.array([0.18, 0.25, 0.0, 0.0])
    e0 = math.hypot(y[0] - t.x_f, y[1] - t.z_f)

    def lyap(y):  # critically damped PD: V = 1/2 kp e^2 + 1/2 ed^2 never increases
        ex, ez = y[0] - t.x_f, y[1] - t.z_f
        return 0.5 * (k.kp_x * ex * ex + k.kp_z * ez * ez + y[2] ** 2 + y[3] ** 2)

    v_prev = lyap(y)
    for _ in range(1000):  # 1 s at 1 ms
        y = rk4(f, y, 1e-3)
        v = lyap(y)
        assert v <= v_prev * (1 + 1e-9)
        v_prev = v
    assert math.hypot(y[0] - t.x_f, y[1] - t.z_f) < 1e-3 * e0


# ---- fsh_wrench: the servo's request on the rigid body ------------------------------------------


def test_wrench_with_given_moment_realises_the_acceleration():
    rng = np.random.default_rng(1)
    for _ in range(50):
        u_x, u_z = rng.normal(0, 30), rng.normal(60, 20)
        phi, phid, M = rng.uniform(-0.4, 0.4), rng.normal(0, 2), rng.normal(0, 3)
        F_x, F_z, M_out = fsh_wrench(u_x, u_z, phi, phid, m_b=M_B, i_b=I_B, d=D, M=M)
        assert M_out == M
        a = front_hip_acceleration(F_x, F_z, M, phi, phid, M_B, I_B, D)
        np.testing.assert_allclose(a, (u_x / M_B, u_z / M_B - G), atol=1e-10)
    # no rotation, no moment: the wrench is the affordance itself
    assert fsh_wrench(5.0, 70.0, 0.1, 0.0, m_b=M_B, i_b=I_B, d=D) == pytest.approx((5.0, 70.0, 0.0))


def test_wrench_in_single_stance_acts_through_the_toe_and_realises_the_acceleration():
    rng = np.random.default_rng(2)
    for _ in range(50):
        u_x, u_z = rng.normal(0, 30), rng.normal(60, 20)
        phi, phid = rng.uniform(-0.3, 0.3), rng.normal(0, 2)
        p = (-D * math.cos(phi) + rng.uniform(-0.08, 0.08), -0.2 + rng.uniform(-0.05, 0.05))
        F_x, F_z, M = fsh_wrench(u_x, u_z, phi, phid, m_b=M_B, i_b=I_B, d=D, p_stance=p)
        assert M == pytest.approx(p[0] * F_z - p[1] * F_x)
        a = front_hip_acceleration(F_x, F_z, M, phi, phid, M_B, I_B, D)
        np.testing.assert_allclose(a, (u_x / M_B, u_z / M_B - G), atol=1e-9)


def test_wrench_near_the_singular_toe_stays_finite():
    # kappa = 1 and the toe right under the rear hip: a push there cannot move the front hip
    i_b = M_B * D * D
    F = fsh_wrench(10.0, 60.0, 0.0, 0.0, m_b=M_B, i_b=i_b, d=D, p_stance=(-D, -0.2))
    assert all(math.isfinite(v) for v in F)


def test_servo_on_a_rigid_body_in_single_stance_gives_the_pd_error_dynamics():
    """The servo through fsh_wrench on a free rigid body whose only force acts at a fixed
    stance toe: the front hip's error follows the linear PD response exactly (the wrench
    inverts the nonlinear, pitch-coupled kinematics, centripetal terms included).

    Only the front hip is servoed; the pitch is the internal dynamics of that choice and is
    not stabilised (it diverges after ~0.15 s here), so this checks a stance-length horizon.
    """
    servo = FrontHipServo(m_b=M_B)
    w = math.sqrt(servo.gains.kp_x)  # critically damped: kd = 2 w
    toe = (-0.22, 0.0)  # world position of the stance (rear) toe
    t = FrontHipTarget(x_f=0.24, z_f=0.26)

    def f(y):
        x, z, phi, xd, zd, phid = y
        _, _, xf, zf = hip_positions(x, z, phi, D)
        _, _, xdf, zdf = hip_velocities(xd, zd, phi, phid, D)
        u = servo(xf, zf, xdf, zdf, t)
        F_x, F_z, M = fsh_wrench(*u, phi, phid, m_b=M_B, i_b=I_B, d=D,
                                 p_stance=(toe[0] - x, toe[1] - z))
        return np.array([xd, zd, phid, F_x / M_B, F_z / M_B - G, M / I_B])

    y = np.array([0.0, 0.22, 0.0, 0.0, 0.0, 0.0])
    _, _, xf0, zf0 = hip_positions(*y[:3], D)
    e0 = np.array([xf0 - t.x_f, zf0 - t.z_f])
    for i in range(1, 151):  # 0.15 s at 1 ms
        y = rk4(f, y, 1e-3)
        if i % 30 == 0:
            tt = i * 1e-3
            _, _, xf, zf = hip_positions(*y[:3], D)
            expected = e0 * (1 + w * tt) * math.exp(-w * tt)  # from rest, critically damped
            np.testing.assert_allclose([xf - t.x_f, zf - t.z_f], expected, atol=1e-7)
    assert abs(xf - t.x_f) + abs(zf - t.z_f) < 0.4 * np.abs(e0).sum()


# ---- PH ---------------------------------------------------------------------------------------


def test_ph_dynamics_is_eq3():
    for phi in (-0.5, 0.0, 0.3, 1.2):
        assert ph_dynamics(phi, 0.7, D) == pytest.approx(-G / (2 * D) * math.cos(phi) + 0.7)
    # the gravity compensation holds the pendulum still
    ctl = PinnedHipController(d=D)
    assert ph_dynamics(0.4, ctl.gravity_compensation(0.4), D) == pytest.approx(0.0, abs=1e-12)


def test_ph_energy_is_conserved_without_input():
    y = np.array([0.1, 0.0])
    f = lambda y: np.array([y[1], ph_dynamics(y[0], 0.0, D)])  # noqa: E731
    e0 = ph_energy(*y, D)
    for _ in range(500):
        y = rk4(f, y, 1e-3)
    assert ph_energy(*y, D) == pytest.approx(e0, abs=1e-9)


def test_ph_output_at_target_is_the_gravity_compensation():
    ctl = PinnedHipController(d=D)
    for phi_t in (-0.2, 0.0, 0.35):
        assert ctl.pd(phi_t, 0.0, phi_t) == pytest.approx(G / (2 * D) * math.cos(phi_t))
        assert ctl.rate(phi_t, 0.8, 0.8) == pytest.approx(G / (2 * D) * math.cos(phi_t))


def test_ph_pd_closed_loop_converges_and_energy_error_never_grows():
    ctl = PinnedHipController(d=D)
    k = ctl.gains
    phi_t = 0.35
    f = lambda y: np.array([y[1], ph_dynamics(y[0], ctl.pd(y[0], y[1], phi_t), D)])  # noqa: E731
    y = np.array([0.0, 0.0])
    e0 = abs(y[0] - phi_t)
    V = lambda y: 0.5 * k.kp * (y[0] - phi_t) ** 2 + 0.5 * y[1] ** 2  # noqa: E731
    v_prev = V(y)
    for _ in range(1000):  # 1 s at 1 ms, RK4
        y = rk4(f, y, 1e-3)
        assert V(y) <= v_prev * (1 + 1e-9)
        v_prev = V(y)
    assert abs(y[0] - phi_t) < 1e-3 * e0


def test_ph_rate_mode_injects_energy_to_a_target_rate():
    ctl = PinnedHipController(d=D)
    f = lambda y: np.array([y[1], ph_dynamics(y[0], ctl.rate(y[0], y[1], 1.5), D)])  # noqa: E731
    y = np.array([0.0, 0.0])
    energies = [ph_energy(*y, D)]
    for _ in range(300):
        y = rk4(f, y, 1e-3)
        energies.append(ph_energy(*y, D))
    assert y[1] == pytest.approx(1.5, rel=1e-2)
    assert np.all(np.diff(energies) > 0)


def test_ph_saturation():
    ctl = PinnedHipController(PinnedHipGains(kp=1e4), d=D, u_max=50.0)
    assert ctl.pd(0.0, 0.0, 1.0) == 50.0
    assert ctl.pd(1.0, 0.0, 0.0) == -50.0


@pytest.mark.parametrize("direction", ["normal", "vertical"])
def test_front_hip_force_gives_the_moment(direction):
    i_rh = inertia_about_rear_hip(I_B, M_B, D)
    assert i_rh == pytest.approx(I_B + M_B * D * D)
    for phi in (-0.3, 0.0, 0.25):
        F_x, F_z = front_hip_force(12.0, phi, i_rh, D, direction)
        lever = (2 * D * math.cos(phi), 2 * D * math.sin(phi))
        assert lever[0] * F_z - lever[1] * F_x == pytest.approx(i_rh * 12.0)
        if direction == "vertical":
            assert F_x == 0.0
        else:  # perpendicular to the body
            assert F_x * math.cos(phi) + F_z * math.sin(phi) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError):
        front_hip_force(1.0, 0.0, i_rh, D, "sideways")


def test_ph_anchored_on_a_real_body_with_for_body():
    """A rigid body pinned at its rear hip (real inertia and gravity torque), driven by the
    front-hip force of for_body's controller, settles at the target."""
    ctl = PinnedHipController.for_body(M_B, I_B, D)
    i_rh = inertia_about_rear_hip(I_B, M_B, D)
    phi_t = 0.3

    def f(y):
        u = ctl.pd(y[0], y[1], phi_t)
        F_x, F_z = front_hip_force(u, y[0], i_rh, D, "vertical")
        tau = 2 * D * (math.cos(y[0]) * F_z - math.sin(y[0]) * F_x)
        return np.array([y[1], (tau - M_B * G * D * math.cos(y[0])) / i_rh])

    y = np.array([0.0, 0.0])
    for _ in range(1000):
        y = rk4(f, y, 1e-3)
    assert abs(y[0] - phi_t) < 1e-3 * phi_t
    # eq. 3's kappa = 1 compensation would leave a steady error on this body
    plain = PinnedHipController(d=D)
    u_hold = plain.pd(phi_t, 0.0, phi_t)
    assert u_hold * i_rh < M_B * G * D * math.cos(phi_t)
