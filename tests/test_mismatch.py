"""Model mismatch (robots/mismatch.py) in the pybullet backend, and its parameter block on every case."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from pedictl.cli.main import cli
from pedictl.execution.catalog import CASES, get_case
from pedictl.execution.validate import BadParameterValue, check_params
from pedictl.store.writer import Store
from robots.backend import Scene
from robots.minitaur import motor as M
from robots.minitaur.pybullet_backend import PybulletBackend
from robots.mismatch import FIELDS, Mismatch, from_faults

# One xdist worker runs the module (pyproject.toml: --dist loadgroup): its module-scoped world once.
pytestmark = pytest.mark.xdist_group("mismatch")


@pytest.fixture(scope="module")
def backend():
    b = PybulletBackend(solver_iterations=10)
    yield b
    b.close()


def _scene(**mm) -> Scene:
    return Scene(noise_seed=1234, mismatch=Mismatch(**mm))


# -- motors -------------------------------------------------------------------------------------------

def test_motor_strength_scales_the_torque_and_its_cap(backend) -> None:
    backend.reset(_scene(motor_strength=0.8))
    got = list(backend.apply([1.0, -2.0, 3.4, 10.0, -10.0, 0.0, 0.5, 3.0]))
    # At rest the nominal motor gives what is asked up to 3.5 N*m: 0.8 of that, capped at 2.8.
    assert got == pytest.approx([0.8, -1.6, 2.72, 2.8, -2.8, 0.0, 0.4, 2.4], abs=1e-9)
    assert max(abs(t) for t in got) == pytest.approx(0.8 * M.MAX_TORQUE_NM)
    backend.reset(_scene())
    assert list(backend.apply([10.0] * 8)) == pytest.approx([M.MAX_TORQUE_NM] * 8)


def test_motor_strength_holds_in_the_physics_substeps() -> None:
    b = PybulletBackend(physics_hz=2000, solver_iterations=10)
    try:
        b.reset(_scene(motor_strength=0.5))
        b.apply([10.0] * 8)
        b.step()  # the second substep re-evaluates the model at the new shaft speed
        assert max(abs(t) for t in b._tau) <= 0.5 * M.MAX_TORQUE_NM + 1e-12
    finally:
        b.close()


# -- masses -------------------------------------------------------------------------------------------

def test_robot_mass_scale_is_in_pybullets_dynamics_info(backend) -> None:
    eng, rob = backend.client(), None
    backend.reset(_scene())
    rob = backend.robot_id()
    links = range(-1, eng.getNumJoints(rob))
    nominal = [eng.getDynamicsInfo(rob, i) for i in links]
    backend.reset(_scene(robot_mass_scale=1.3))
    scaled = [eng.getDynamicsInfo(rob, i) for i in links]
    for n, s in zip(nominal, scaled):
        assert s[0] == pytest.approx(1.3 * n[0])
        assert s[2] == pytest.approx([1.3 * v for v in n[2]])
    assert sum(s[0] for s in scaled) == pytest.approx(1.3 * sum(n[0] for n in nominal))


def test_object_mass_scale_multiplies_the_objects_own(backend) -> None:
    from objects import load_object
    from robots.backend import SceneObject

    spec = load_object("stool")
    masses = []
    for own, mm in ((1.0, 1.0), (1.2, 1.0), (1.2, 1.5)):
        backend.reset(Scene(objects=[SceneObject(spec, 0.6, mass_scale=own)], mismatch=Mismatch(object_mass_scale=mm)))
        masses.append(backend.placed[0].total_mass_kg())
    assert masses[1] == pytest.approx(1.2 * masses[0])
    assert masses[2] == pytest.approx(1.8 * masses[0])


# -- latency ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("ticks", [0, 1, 3])
def test_latency_delays_the_applied_torque_by_exactly_n_ticks(backend, ticks) -> None:
    backend.reset(_scene(latency_ticks=ticks))
    applied = []
    for n in range(8):
        cmd = [0.1 * (n + 1)] * 8  # a different request every tick
        applied.append(backend.apply(cmd)[0])
    # Before the first command arrives the motors give nothing; then the request of n - ticks.
    want = [0.0] * ticks + [0.1 * (n + 1) for n in range(8 - ticks)]
    assert applied == pytest.approx(want, abs=1e-12)


# -- sensor noise and bias ----------------------------------------------------------------------------

def _observed(backend, ticks: int, **mm) -> tuple[np.ndarray, np.ndarray]:
    """(observation - truth) over ``ticks`` reads of a world at rest: q, qd, phi, phid, x, xd."""
    backend.reset(_scene(**mm))
    rows, truth = [], []
    for _ in range(ticks):
        o = backend.read()
        tr = backend.truth()
        rows.append([o.q[0], o.qd[3], o.phi, o.roll, o.phid, o.yaw_rate, o.x, o.z, o.xd, o.zd, o.toe_pos[2][0]])
        truth.append([backend._obs_clean_q0, backend._qd_true[3], tr.phi, tr.roll, tr.phid, tr.yaw_rate,
                      tr.x, tr.z, tr.xd, tr.zd, tr.toe_pos[2][0]])
    return np.array(rows), np.array(truth)


SDS = dict(noise_joint_rad=0.002, noise_joint_radps=0.3, noise_imu_rad=0.004, noise_gyro_radps=0.05,
           noise_est_m=0.003, noise_est_mps=0.02)
#: Column of _observed -> the sd that applies to it.
COLUMN_SD = [0.002, 0.3, 0.004, 0.004, 0.05, 0.05, 0.003, 0.003, 0.02, 0.02, 0.003]


@pytest.fixture
def clean_q0(backend, monkeypatch):
    """Record the true encoder angle of motor 0 at each read (the truth has no joint angles)."""
    orig = backend._estimate

    def spy() -> None:
        backend._obs_clean_q0 = backend._obs.q[0]  # set by read() before the noise is added
        orig()

    monkeypatch.setattr(backend, "_estimate", spy)
    yield


def test_noise_has_the_set_sd_per_group(backend, clean_q0) -> None:
    obs, tru = _observed(backend, 3000, **SDS)
    err = obs - tru
    sd = err.std(axis=0)
    assert sd == pytest.approx(COLUMN_SD, rel=0.08)  # 3000 samples: the sd's error is ~1.3 %
    assert np.all(np.abs(err.mean(axis=0)) < 0.1 * np.array(COLUMN_SD))  # zero-mean: 5 sigma of the mean
    # The toes are forward kinematics of the estimate: they carry the body's position error.
    assert err[:, 10] == pytest.approx(err[:, 6])


def test_no_noise_when_off_and_the_same_noise_from_the_same_seed(backend, clean_q0) -> None:
    obs, tru = _observed(backend, 50)
    assert np.array_equal(obs, tru)
    a, _ = _observed(backend, 50, **SDS)
    b, _ = _observed(backend, 50, **SDS)
    assert np.array_equal(a, b)
    backend.reset(Scene(noise_seed=99, mismatch=Mismatch(**SDS)))
    assert backend.read().q[0] != a[0, 0]
    # A group whose sd is zero draws nothing: IMU noise alone leaves every other channel exact.
    imu_only, tru = _observed(backend, 20, noise_imu_rad=0.004)
    assert np.array_equal(imu_only[:, [0, 1, 4, 5, 6, 7, 8, 9]], tru[:, [0, 1, 4, 5, 6, 7, 8, 9]])
    assert np.all(imu_only[:, 2] != tru[:, 2])


def test_pitch_bias_is_added_to_the_observed_pitch_only(backend, clean_q0) -> None:
    obs, tru = _observed(backend, 20, imu_pitch_bias_rad=0.05)
    assert obs[:, 2] - tru[:, 2] == pytest.approx([0.05] * 20, abs=1e-12)
    other = [0, 1, 3, 4, 5, 6, 7, 8, 9, 10]
    assert np.array_equal(obs[:, other], tru[:, other])
    assert backend.truth().phi == pytest.approx(tru[-1, 2])


def test_the_motor_model_runs_on_the_true_shaft_speed(backend) -> None:
    """Encoder speed noise is what the controller reads; the motor's back-EMF follows the shaft."""
    backend.reset(_scene(noise_joint_radps=1.0))
    backend.read()
    got = list(backend.apply([3.0] * 8))
    want = [M.torque_from_pwm(M.pwm_for_torque(3.0, w), w) for w in backend._qd_true]
    assert got == pytest.approx(want, abs=1e-12)


def test_a_bad_mismatch_is_refused_in_one_line() -> None:
    with pytest.raises(ValueError, match="latency_ticks"):
        Mismatch(latency_ticks=1.5)
    with pytest.raises(ValueError, match="motor_strength"):
        Mismatch(motor_strength=float("nan"))


def test_the_emulators_fault_settings_map_onto_the_same_mismatch() -> None:
    from robots.minitaur.emulator import FaultConfig

    f = FaultConfig(motor_strength=0.9, mass_scale=1.1, object_mass_scale=0.8, noise_imu_rad=0.01, latency_ms=3.0)
    m = from_faults(f)
    assert (m.motor_strength, m.robot_mass_scale, m.object_mass_scale, m.noise_imu_rad) == (0.9, 1.1, 0.8, 0.01)
    assert m.latency_ticks == 0  # the emulator's latency is its link's
    assert from_faults(FaultConfig()).nominal


# -- the parameter block on every case ----------------------------------------------------------------

@pytest.mark.parametrize("case", sorted(CASES))
def test_set_motor_strength_is_accepted_by_every_case_and_reaches_the_scene(case) -> None:
    c = get_case(case)
    assert set(FIELDS) <= set(c.params), f"{case} lacks mismatch parameters"
    over = {"motor_strength": "0.9", "latency_ticks": "3", "noise_joint_rad": "0.001", "robot_mass_scale": "1.1"}
    resolved = c.resolve(over)
    check_params(resolved, over)
    b = c.make({k: resolved[k] for k in over})
    scene, _ = b.scene(np.random.default_rng(0))
    assert scene.mismatch == Mismatch(motor_strength=0.9, latency_ticks=3, noise_joint_rad=0.001, robot_mass_scale=1.1)
    params = b.params()
    groups = [params[n] for n in params.get("behaviors", [])] or [params]
    for g in groups:  # a task: every behavior records the task's mismatch
        assert g["mismatch"]["motor_strength"] == 0.9 and g["mismatch"]["latency_ticks"] == 3


@pytest.mark.parametrize("key,text", [("motor_strength", "0.2"), ("robot_mass_scale", "2.5"),
                                      ("latency_ticks", "51"), ("noise_est_m", "-0.01"),
                                      ("imu_pitch_bias_rad", "0.25"), ("noise_gyro_radps", "nan")])
def test_bad_mismatch_values_are_refused_naming_the_key(key, text) -> None:
    c = get_case("hop-level")
    resolved = c.resolve({key: text})
    with pytest.raises(BadParameterValue) as e:
        check_params(resolved, [key], c.bounds)
    assert str(e.value).startswith(key) and "\n" not in str(e.value)


def test_cli_records_the_mismatch_and_refuses_a_bad_value(tmp_path) -> None:
    db = tmp_path / "t.db"
    run = CliRunner().invoke(cli, ["run", "hop-level", "--trials", "1", "--max-time", "0.3", "--db", str(db),
                                   "--set", "motor_strength=0.9", "--set", "latency_ticks=2", "--json"],
                             catch_exceptions=False)
    assert run.exit_code in (0, 1), run.output
    json.loads(run.stdout)
    with Store.open(db, create=False) as store:
        r = store.list_runs()[0]
        detail = store.get_trial(store.list_trials(run_id=r.id)[0].id)
        assert detail.params["mismatch"]["motor_strength"] == 0.9
        assert detail.params["mismatch"]["latency_ticks"] == 2
    bad = CliRunner().invoke(cli, ["run", "mount-cart", "--trials", "1", "--db", str(tmp_path / "b.db"),
                                   "--set", "latency_ticks=2.5"])
    assert bad.exit_code == 2
    lines = [ln for ln in bad.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "latency_ticks" in lines[0]
    assert not (tmp_path / "b.db").exists()


def test_a_mismatch_on_the_hardware_backend_is_refused_before_connecting(tmp_path) -> None:
    db = tmp_path / "h.db"
    res = CliRunner().invoke(cli, ["run", "hop-level", "--backend", "hardware", "--robot", "udp://127.0.0.1:9", "--yes",
                                   "--db", str(db), "--set", "motor_strength=0.9"])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "motor_strength" in lines[0] and "simulator setting" in lines[0]
    assert not db.exists()


def test_the_hardware_backend_itself_refuses_a_non_nominal_scene() -> None:
    from robots.backend import BackendError
    from robots.minitaur.hardware_backend import HardwareBackend

    b = HardwareBackend.__new__(HardwareBackend)  # no link: the check comes before any packet
    with pytest.raises(BackendError, match="latency_ticks=2"):
        b.reset(Scene(mismatch=Mismatch(latency_ticks=2)))


def test_the_emulator_hands_its_mismatch_to_the_world_and_updates_it_at_run_time() -> None:
    import threading

    from robots.minitaur.emulator import FaultConfig, RobotEmulator, set_faults

    emu = RobotEmulator(faults=FaultConfig(motor_strength=0.7, mass_scale=1.2, imu_pitch_bias_rad=0.03),
                        backend_factory=lambda: PybulletBackend(solver_iterations=10), lockstep=True)
    try:
        pb = emu.pb
        assert pb._mismatch == Mismatch(motor_strength=0.7, robot_mass_scale=1.2, imu_pitch_bias_rad=0.03)
        assert emu.obs.phi - emu.truth.phi == pytest.approx(0.03)
        assert max(abs(t) for t in pb.apply([10.0] * 8)) == pytest.approx(0.7 * M.MAX_TORQUE_NM)
        # SET_FAULTS: the motors at once (masses at the next scene reset).
        stop: list[int] = []
        server = threading.Thread(target=emu.serve, args=(lambda: bool(stop),), daemon=True)
        server.start()
        try:
            set_faults(("127.0.0.1", emu.port), timeout_s=5.0, motor_strength=0.9)
        finally:
            stop.append(1)
            server.join(5.0)
        assert pb._mismatch.motor_strength == 0.9 and pb._mismatch.robot_mass_scale == 1.2
        assert max(abs(t) for t in pb.apply([10.0] * 8)) == pytest.approx(0.9 * M.MAX_TORQUE_NM)
    finally:
        emu.close()
