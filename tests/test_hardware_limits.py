"""Robot-side safety limits cannot be disabled: NaN (which compares false with everything, so a
trip guarded by it never fires), infinities and out-of-range values are refused by the robot's
own configuration, by ``emulate-robot``'s options and, when a robot reports them, by the host
driver. And the trips fire with the limits at the extremes of their allowed ranges (lockstep:
on an exact tick)."""

from __future__ import annotations

import math
import socket
import threading

import pytest
from click.testing import CliRunner

from pedictl.cli.main import cli
from robots.backend import BackendError, Scene
from robots.minitaur import protocol as P
from robots.minitaur.emulator import FaultConfig, SafetyConfig, set_faults
from robots.minitaur.hardware_backend import HardwareBackend

from hw_helpers import EmulatorProcess, RawHost

# One xdist worker runs the module (pyproject.toml: --dist loadgroup): its module-scoped world once.
pytestmark = pytest.mark.xdist_group("hardware_limits")

NAN, INF = math.nan, math.inf


# -- the robot side's own configuration ------------------------------------------------------
@pytest.mark.parametrize("field, value", [
    ("tilt_limit_rad", NAN), ("tilt_limit_rad", INF), ("tilt_limit_rad", 0.0), ("tilt_limit_rad", 2.0),
    ("watchdog_s", NAN), ("watchdog_s", 0.0), ("watchdog_s", 5.0),
    ("off_after_s", NAN), ("off_after_s", INF), ("off_after_s", 0.010),  # not above watchdog_s
    ("disarm_damp_s", NAN), ("arm_ramp_s", NAN), ("damp_kd", NAN), ("hold_kp", -1.0), ("hold_kd", NAN),
    ("idle_s", NAN), ("idle_s", 0.0),
])
def test_safety_config_refuses_non_finite_and_out_of_range_limits(field, value):
    with pytest.raises(ValueError, match=field):
        SafetyConfig(**{field: value})


@pytest.mark.parametrize("field, value", [
    ("q_min_rad", NAN), ("q_max_rad", INF), ("q_max_rad", -1.0), ("dq_max_radps", NAN), ("kp_max", NAN),
    ("kd_max", -1.0), ("tau_ff_max_nm", NAN), ("tau_ff_max_nm", 0.0),
])
def test_command_limits_refuse_non_finite_and_out_of_range_values(field, value):
    with pytest.raises(ValueError, match="q_min_rad|" + field):
        P.CommandLimits(**{field: value})


@pytest.mark.parametrize("kw", [
    {"bursts": [[NAN, 10.0]]}, {"bursts": [[1.0, NAN]]}, {"bursts": [[INF, 10.0]]}, {"bursts": [[1.0, INF]]},
    {"latency_ms": NAN}, {"jitter_ms": NAN}, {"loss": NAN}, {"corrupt": NAN}, {"noise_imu_rad": NAN},
    {"mocap_hz": NAN}, {"ground_friction": NAN}, {"mass_scale": NAN}, {"motor_strength": INF},
])
def test_fault_config_refuses_non_finite_values(kw):
    with pytest.raises(ValueError):
        FaultConfig(**kw)


@pytest.fixture(scope="module")
def lockstep_emu():
    e = EmulatorProcess("--lockstep")
    yield e
    e.close()


@pytest.mark.parametrize("kw", [{"burst_now_ms": NAN}, {"burst_now_ms": -5.0}, {"bursts": [[NAN, 10.0]]},
                                {"latency_ms": NAN}, {"loss": NAN}])
def test_set_faults_refuses_non_finite_values_at_run_time(lockstep_emu, kw):
    with pytest.raises(ValueError):
        set_faults(lockstep_emu.addr, **kw)
    assert lockstep_emu.monitor()["meta"]["faults"]["bursts"] == []  # nothing changed


# -- emulate-robot's options -------------------------------------------------------------------
FLOAT_OPTIONS = ["--latency-ms", "--jitter-ms", "--loss", "--corrupt", "--noise-joint-rad", "--noise-joint-radps",
                 "--noise-imu-rad", "--noise-gyro-radps", "--noise-est-m", "--noise-est-mps", "--mocap-latency-ms",
                 "--mocap-noise-m", "--mocap-noise-rad", "--mocap-hz", "--ground-friction", "--mass-scale",
                 "--motor-strength", "--object-mass-scale", "--tilt-limit-rad", "--watchdog-ms", "--off-after-ms",
                 "--rate-hz"]


@pytest.mark.parametrize("value", ["nan", "NaN", "inf", "-inf"])
@pytest.mark.parametrize("option", FLOAT_OPTIONS)
def test_emulate_robot_refuses_a_non_finite_float_option_exit_2(option, value):
    res = CliRunner().invoke(cli, ["emulate-robot", "--port", "0", option, value])
    assert res.exit_code == 2, res.output
    err = res.output.strip().splitlines()[-1]
    assert err.startswith("Error:") and option in err, res.output


@pytest.mark.parametrize("burst", ["nan:10", "1:nan", "inf:10", "1:inf", "-inf:5"])
def test_emulate_robot_refuses_a_non_finite_burst_exit_2(burst):
    res = CliRunner().invoke(cli, ["emulate-robot", "--port", "0", "--burst", burst])
    assert res.exit_code == 2 and "--burst" in res.output and "finite" in res.output, res.output


def test_emulate_robot_lockstep_has_no_rate():
    res = CliRunner().invoke(cli, ["emulate-robot", "--port", "0", "--lockstep", "--rate-hz", "100"])
    assert res.exit_code == 2 and "--rate-hz" in res.output, res.output


# -- the host refuses a robot that reports unusable limits ---------------------------------------
class FakeBridge:
    """A minimal robot-side bridge (no emulator capability): HELLO_ACK, then a stream of STATE
    (motors off) and the given META; it never answers ARM."""

    def __init__(self, meta: dict) -> None:
        self.meta = meta
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.002)
        self.url = f"udp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.session = 0x1234
        self.seq = 0
        self.done = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _send(self, addr, mtype, payload, session=None) -> None:
        self.seq += 1
        self.sock.sendto(P.encode(mtype, self.session if session is None else session, self.seq, 0, payload), addr)

    def _run(self) -> None:
        host = None
        while not self.done:
            try:
                data, addr = self.sock.recvfrom(P.MAX_PACKET_BYTES)
                pkt = P.decode(data)
                if pkt.type == P.MsgType.HELLO:
                    nonce = P.HELLO.unpack_from(pkt.payload)[0]
                    self._send(addr, P.MsgType.HELLO_ACK, P.HELLO_ACK.pack(nonce, self.session, 0, 1000))
                    host = addr
            except OSError:
                pass
            if host is not None:  # stream (about every few ms: this is not a timing test)
                self._send(host, P.MsgType.STATE, P.pack_state(P.RobotState()))
                self._send(host, P.MsgType.META, P.pack_json(self.meta))

    def close(self) -> None:
        self.done = True
        self.thread.join()
        self.sock.close()


GOOD_META = {"meta_id": 1, "safety": {"watchdog_s": 0.02, "off_after_s": 0.2, "tilt_limit_rad": 0.5},
             "command_limits": {"q_min_rad": -0.6, "q_max_rad": 3.7, "dq_max_radps": 100.0, "kp_max": 50.0,
                                "kd_max": 2.0, "tau_ff_max_nm": 3.5}}


def _meta_with(section: str, key: str, value) -> dict:
    meta = {k: dict(v) if isinstance(v, dict) else v for k, v in GOOD_META.items()}
    meta[section][key] = value
    return meta


@pytest.mark.parametrize("section, key, value", [
    ("safety", "tilt_limit_rad", NAN), ("safety", "tilt_limit_rad", 3.0), ("safety", "watchdog_s", NAN),
    ("safety", "watchdog_s", INF), ("safety", "off_after_s", NAN), ("safety", "off_after_s", 0.01),
    ("command_limits", "q_max_rad", NAN), ("command_limits", "tau_ff_max_nm", INF),
    ("command_limits", "kp_max", "lots"),
])
def test_the_host_refuses_a_robot_reporting_an_unusable_limit(section, key, value):
    bridge = FakeBridge(_meta_with(section, key, value))
    try:
        # Configure (before any trial) already refuses it: the run ends with exit 3.
        with pytest.raises(BackendError, match=f"unusable limit in its META: {key}"):
            HardwareBackend(bridge.url, yes=True)
    finally:
        bridge.close()


def test_the_host_accepts_a_robot_reporting_sane_limits():
    bridge = FakeBridge(GOOD_META)
    try:
        b = HardwareBackend(bridge.url, yes=True)
        with pytest.raises(BackendError, match="arm: no answer"):  # a fake: it never ACKs the ARM
            b.reset(Scene())
        b.close()
    finally:
        bridge.close()


def test_run_against_a_robot_reporting_a_nan_limit_exits_3(tmp_path):
    bridge = FakeBridge(_meta_with("safety", "watchdog_s", NAN))
    try:
        res = CliRunner().invoke(cli, ["run", "hop-level", "--trials", "1", "--backend", "hardware", "--robot",
                                       bridge.url, "--yes", "--db", str(tmp_path / "t.db")])
        assert res.exit_code == 3 and "watchdog_s" in res.output, res.output
    finally:
        bridge.close()


def test_run_with_an_unresolvable_robot_host_says_so_exit_3(tmp_path):
    res = CliRunner().invoke(cli, ["run", "hop-level", "--backend", "hardware", "--robot",
                                   "udp://no-such-host.invalid:1", "--yes", "--db", str(tmp_path / "t.db")])
    assert res.exit_code == 3 and "cannot be resolved" in res.output and "no answer" not in res.output, res.output


# -- the trips fire with the limits at their allowed extremes (lockstep) ------------------------
EXTREMES = {"low": ("--tilt-limit-rad", "0.05", "--watchdog-ms", "1", "--off-after-ms", "2"),
            "high": ("--tilt-limit-rad", "1.5", "--watchdog-ms", "1000", "--off-after-ms", "10000")}


@pytest.fixture(scope="module", params=sorted(EXTREMES))
def extreme_emu(request):
    e = EmulatorProcess("--lockstep", *EXTREMES[request.param])
    e.kind = request.param
    yield e
    e.close()


def _armed_raw(emu, scene: Scene | None = None) -> RawHost:
    raw = RawHost(emu.addr)
    raw.hello()
    raw.reset_scene(scene)
    assert raw.request(P.MsgType.ARM)[0] == 0
    return raw


def test_watchdog_trips_at_an_extreme_limit_on_the_exact_tick(extreme_emu):
    watchdog_ticks = {"low": 1, "high": 1000}[extreme_emu.kind]
    raw = _armed_raw(extreme_emu)
    try:
        raw.tick([0.0] * 8)
        q0 = list(raw.states[-1].q)
        # A P-D hold of the posture (the robot keeps applying it through the silence), sent every
        # tick: that keeps even the 1 ms watchdog quiet.
        hold = [P.JointCommand(P.JointMode.SERVO, q_des=q, kp=4.0, kd=0.05) for q in q0]
        for _ in range(30):
            raw.tick(joints=hold)
        assert raw.states[-1].safety == P.Safety.ARMED
        raw.step(watchdog_ticks)  # that many silent ticks: the last command still holds
        assert raw.states[-1].safety == P.Safety.ARMED
        raw.step(1)  # one more: damping
        assert raw.states[-1].safety == P.Safety.DAMP and raw.states[-1].fault_bits & P.Fault.WATCHDOG_DAMP
        assert extreme_emu.monitor()["counters"]["watchdog_trips"] >= 1
    finally:
        raw.close()


@pytest.mark.parametrize("side, trips", [(-0.02, False), (+0.02, True)])
def test_tilt_trips_at_an_extreme_limit(extreme_emu, side, trips):
    limit = {"low": 0.05, "high": 1.5}[extreme_emu.kind]
    # The world is held at its reset pose until the first servo command: the pitch stays put.
    raw = _armed_raw(extreme_emu, Scene(start_pitch_rad=limit + side))
    try:
        raw.step(1)
        s = raw.states[-1]
        assert (s.safety == P.Safety.DAMP and bool(s.fault_bits & P.Fault.TILT)) is trips, s
        if not trips:
            assert s.safety == P.Safety.ARMED
    finally:
        raw.close()


def test_joint_limit_trips_with_the_other_limits_at_an_extreme(extreme_emu):
    raw = _armed_raw(extreme_emu)
    try:
        for _ in range(3000):  # servo every joint towards 4.2 rad, past its 3.7 rad limit
            s = raw.states[-1] if raw.states else None
            if s is not None and s.safety != P.Safety.ARMED:
                break
            q, dq = (s.q, s.dq) if s is not None else ([0.0] * 8, [0.0] * 8)
            raw.tick([max(-3.0, min(3.0, 8.0 * (4.2 - a) - 0.1 * v)) for a, v in zip(q, dq)])
        s = raw.states[-1]
        assert s.safety == P.Safety.DAMP and s.fault_bits & P.Fault.JOINT_LIMIT, s
        assert not s.fault_bits & (P.Fault.TILT | P.Fault.WATCHDOG_DAMP)
    finally:
        raw.close()
