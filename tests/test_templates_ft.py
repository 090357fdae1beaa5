"""Layer 1: the floating-torso template (eq. 1 with eq. 4's signs) and guard (5)'s margin."""

from __future__ import annotations

import pytest

from controllers.guards import basin_margin
from controllers.templates.floating_torso import FTGains, ft_pitch_dynamics, ft_wrench
from robots.minitaur.constants import GRAVITY_MPS2, MASS_KG


def test_at_the_target_only_gravity_and_the_constant_acceleration_remain() -> None:
    fx, fz, m = ft_wrench(0.2, 0.0, 0.65, 0.2, 0.65, 13.0, FTGains())
    assert fx == 0.0 and m == 0.0
    assert fz == pytest.approx(MASS_KG * (GRAVITY_MPS2 + 13.0))


def test_pitch_and_velocity_errors_shrink_in_closed_loop() -> None:
    g = FTGains()
    phi, phid, xd, dt = 0.0, 0.0, 0.0, 1e-4
    for _ in range(int(0.1 / dt)):  # 100 ms, about a DSG stance
        phidd = ft_pitch_dynamics(phi, phid, 0.2, g.kp_phi, g.kd_phi)
        fx, _, _ = ft_wrench(phi, phid, xd, 0.2, 0.65, 13.0, g)
        phid += phidd * dt
        phi += phid * dt
        xd += fx / MASS_KG * dt
    assert abs(0.2 - phi) < 0.01 and abs(phid) < 0.5
    assert abs(0.65 - xd) < 0.02  # e^{-60 * 0.1}: ~0.2 % left


def test_basin_margin_is_positive_only_inside_every_band() -> None:
    args = (0.2, 0.65, 1.5, 0.05, 0.1, 0.1)
    assert basin_margin(0.2, 0.65, 1.5, *args) == pytest.approx(0.05)
    assert basin_margin(0.2, 0.65, 1.41, *args) > 0
    assert basin_margin(0.2, 0.65, 1.39, *args) < 0
    assert basin_margin(0.26, 0.65, 1.5, *args) < 0
    assert basin_margin(0.2, 0.5, 1.5, *args) < 0


# -- the take-off's margin options (each off by default) --------------------------------------------

def _tick(t: float = 0.0, **state: float):
    from controllers.hybrid import Tick
    from robots.backend import Observation
    from robots.sagittal import SagittalState

    s = SagittalState()
    for k, v in state.items():
        setattr(s, k, v)
    return Tick(o=Observation(), s=s, t=t)


def test_the_options_off_give_eq4_and_a_stance_without_a_torque_margin() -> None:
    from controllers.templates.floating_torso import FloatingTorso

    ft = FloatingTorso(lambda k: (0.0, 0.65, 13.0), FTGains())
    k = _tick(0.4, com_xd=0.1, com_zd=0.3, phi=0.01, phid=0.2)
    ft.reset(_tick(0.3, com_zd=0.0))
    st = ft.command(k).stance
    assert st.wrench == ft_wrench(0.01, 0.2, 0.1, 0.0, 0.65, 13.0, FTGains())
    assert st.mu is None and st.f_min is None


def test_fx_cone_clamps_the_forward_force_to_the_friction_bound_times_fz() -> None:
    from controllers.templates.floating_torso import FloatingTorso

    ft = FloatingTorso(lambda k: (0.0, 0.65, 13.0), FTGains(), mu=0.3, fx_cone=0.3)
    st = ft.command(_tick(com_xd=0.0)).stance  # eq. 4 asks 60 * 0.65 * m = 234 N forward
    fz = MASS_KG * (GRAVITY_MPS2 + 13.0)
    assert st.wrench[1] == pytest.approx(fz) and st.wrench[0] == pytest.approx(0.3 * fz)
    assert ft.command(_tick(com_xd=2.0)).stance.wrench[0] == pytest.approx(-0.3 * fz)
    assert ft.command(_tick(com_xd=0.64)).stance.wrench[0] == pytest.approx(60.0 * 0.01 * MASS_KG)
    assert st.mu == 0.3


def test_kz_closes_the_constant_acceleration_on_the_vertical_speed_from_the_mode_entry() -> None:
    from controllers.templates.floating_torso import FloatingTorso

    ft = FloatingTorso(lambda k: (0.0, 0.65, 13.0), FTGains(), kz=30.0)
    ft.reset(_tick(0.4, com_zd=0.05))
    on_ref = ft.command(_tick(0.5, com_xd=0.65, com_zd=0.05 + 1.3)).stance.wrench
    assert on_ref[1] == pytest.approx(MASS_KG * (GRAVITY_MPS2 + 13.0))
    lagging = ft.command(_tick(0.5, com_xd=0.65, com_zd=1.25)).stance.wrench  # 0.1 m/s behind
    assert lagging[1] == pytest.approx(MASS_KG * (GRAVITY_MPS2 + 13.0 + 30.0 * 0.1))


def _standing_obs(r: float = 0.13):
    from robots.backend import Observation
    from robots.minitaur import constants as C
    from robots.minitaur import kinematics as K

    o = Observation(z=r)
    for li in range(4):
        o.q[2 * li], o.q[2 * li + 1] = K.motor_angles(r, 0.0, C.LEG_SIDE[li])
        x = C.HIP_X_M if C.LEG_IS_FRONT[li] else -C.HIP_X_M
        o.toe_pos[li][:] = [x, C.LEG_SIDE[li] * C.HIP_Y_M, 0.0]
    return o


def test_the_drivers_qp_keeps_the_stance_torques_within_the_cap() -> None:
    """A wrench beyond what the motors give: the QP's torques reach the cap and no more."""
    from controllers.anchor import LegDriver
    from controllers.commands import Command, Stance
    from robots.minitaur import motor as M

    o = _standing_obs()
    tau = LegDriver().execute(Command(stance=Stance((0.0, 900.0, 0.0))), o)
    peak = max(abs(t) for t in tau)
    assert peak == pytest.approx(M.MAX_TORQUE_NM, rel=0.02)  # roll/yaw shifts are zero: the body is level
    assert peak <= M.MAX_TORQUE_NM * (1 + 1e-6)


def _dsg_template(case: str):
    from pedictl.execution.catalog import CASES

    (ft,) = CASES[case].make().system.modes["DSG"].templates
    return ft


@pytest.mark.parametrize("case, mu", [("hop-level", 0.3), ("hop-pitch", 0.3), ("hop-high", 0.4)])
def test_the_hops_declare_the_take_off_margin(case: str, mu: float) -> None:
    ft = _dsg_template(case)
    assert (ft.mu, ft.fx_cone, ft.kz) == (mu, mu, 30.0)


@pytest.mark.parametrize("case, mu, kz", [("mount-stool-pitch", 0.4, 30.0), ("mount-cart", 0.34, 40.0)])
def test_the_pitched_mounts_declare_a_margin_without_the_fx_clamp(case: str, mu: float, kz: float) -> None:
    """Their own friction bound and z_ddot* feedback (pedictl tune under lab); F_x not clamped to
    the cone (with the clamp their front shins touched the object)."""
    ft = _dsg_template(case)
    assert (ft.mu, ft.fx_cone, ft.kz) == (mu, None, kz)


def test_the_level_mount_declares_the_hops_margin() -> None:
    ft = _dsg_template("mount-stool-level")
    assert (ft.mu, ft.fx_cone, ft.kz) == (0.3, 0.3, 30.0)
