"""The fault matrix of the hardware link against an emulator the tests start themselves.

One emulator subprocess serves the module; each test sets its faults (the emulator-only
SET_FAULTS message, the same settings as the command-line options) and asserts what was
counted, by the host driver and by the robot. No wall-clock time is asserted: only counts,
states and reasons.
"""

from __future__ import annotations

import math
import os
import signal
import struct
import subprocess
import sys
import time
import zlib

import pytest

from robots.backend import Scene
from robots.minitaur import protocol as P
from robots.minitaur.hardware_backend import HardwareBackend

from hw_helpers import ROOT, EmulatorProcess, RawHost, hold


@pytest.fixture(scope="module")
def emu():
    e = EmulatorProcess()
    yield e
    e.close()


@pytest.fixture
def robot(emu):
    emu.clear_faults()
    backends: list[HardwareBackend] = []

    def connect(**kw) -> HardwareBackend:
        b = HardwareBackend(emu.url, yes=True, **kw)
        b.reset(Scene())
        backends.append(b)
        return b

    yield connect
    for b in backends:
        b.close()
    emu.clear_faults()


def events(emu, name: str) -> list[list]:
    return [e for e in emu.monitor()["events"] if e[1].startswith(name)]


@pytest.mark.parametrize("latency_ms", [2.0, 5.0, 10.0])
def test_latency_and_jitter_are_recorded_without_a_trip(emu, robot, latency_ms):
    emu.set_faults(latency_ms=latency_ms, jitter_ms=2.0)
    b = robot()
    # Soft gains: a 20 ms round trip destabilises the default hold (a joint-limit trip).
    assert hold(b, 0.4, kp=1.0, kd=0.01) is None
    m = b.trial_metrics()
    # The round trip includes both injected one-way delays (it cannot be shorter).
    assert m["link_rtt_p50_us"] >= 2 * latency_ms * 1e3 * 0.9
    assert m["robot_watchdog_trips"] == 0 and m["link_state_rx"] > 200
    assert m["link_reordered"] > 0  # 2 ms of jitter on a 1 ms stream reorders packets
    meta = b.engine_info()["robot_meta"]
    assert meta["faults"]["latency_ms"] == latency_ms and meta["faults"]["jitter_ms"] == 2.0


@pytest.mark.parametrize("loss", [0.01, 0.05])
def test_moderate_loss_runs_and_is_counted(emu, robot, loss):
    emu.set_faults(loss=loss)
    b = robot()
    assert hold(b, 0.6) is None
    m = b.trial_metrics()
    assert m["link_state_lost"] > 0 and m["robot_cmd_lost"] > 0
    assert m["link_state_loss_frac"] < 0.10


def test_heavy_loss_raises_the_loss_alarm(emu, robot):
    b = robot()
    emu.set_faults(loss=0.20)
    why = hold(b, 1.5)
    assert why is not None and "loss alarm" in why
    assert b.lifecycle == "error"


def test_short_burst_holds_the_last_command(emu, robot):
    b = robot()
    fired = []
    why = hold(b, 0.4, during=lambda t: t == 100 and (emu.set_faults(burst_now_ms=10.0), fired.append(1)))
    assert fired and why is None
    assert b.trial_metrics()["robot_watchdog_trips"] == 0
    assert b.trial_metrics()["link_state_lost"] >= 5  # the outage was real


def test_25ms_burst_damps_the_robot_and_ends_the_trial(emu, robot):
    b = robot()
    why = hold(b, 0.5, during=lambda t: t == 100 and emu.set_faults(burst_now_ms=25.0))
    assert why is not None and "robot stopped" in why and "watchdog_damp" in why
    damp = events(emu, "damp")
    assert damp and "watchdog" in damp[-1][2]
    st = emu.monitor()
    assert st["counters"]["watchdog_trips"] >= 1


def test_500ms_burst_turns_motors_off_and_the_host_timeout_latches(emu, robot):
    b = robot()
    why = hold(b, 1.0, during=lambda t: t == 100 and emu.set_faults(burst_now_ms=500.0))
    assert why is not None and why.startswith("link timeout")
    # Latched: every later read fails the same way, until a new session.
    with pytest.raises(Exception) as again:
        b.read()
    assert str(again.value) == why
    time.sleep(0.6)  # let the outage end and the robot's off timer run
    st = emu.monitor()
    assert st["safety"] == "OFF" and st["latched"]
    assert "WATCHDOG_OFF" in st["faults_named"]
    # The next trial's new session clears the latch: the robot arms again.
    b.reset(Scene())
    assert hold(b, 0.1) is None


def test_host_paused_robot_damps_and_stays_latched(emu):
    emu.clear_faults()
    host = subprocess.Popen([sys.executable, os.path.join(ROOT, "tests", "hw_helpers.py"), str(emu.addr[1])],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=ROOT)
    try:
        assert host.stdout.readline().strip() == "armed"
        time.sleep(0.2)
        assert emu.monitor()["safety"] == "ARMED"
        host.send_signal(signal.SIGSTOP)
        time.sleep(0.5)
        st = emu.monitor()
        assert st["safety"] == "OFF" and st["latched"], st
        names = [e[1] for e in st["events"]]
        assert names.index("damp") < names.index("off latched")
        host.send_signal(signal.SIGCONT)
        line = host.stdout.readline()
        assert line.startswith("error: robot stopped"), line
        assert emu.monitor()["latched"]  # the host's return does not un-latch the robot
        assert host.wait(10) == 3
    finally:
        host.kill()
        host.wait()


def test_corrupt_wrong_session_and_wrong_version_are_rejected_and_counted(emu, robot):
    b = robot()
    c0 = emu.monitor()["counters"]
    raw = RawHost(emu.addr)
    good = P.encode(P.MsgType.COMMAND, b.session, 10**6, 0, P.pack_torque_command([3.0] * 8, 0))
    bad_crc = bytearray(good)
    bad_crc[30] ^= 0x01
    raw.sock.sendto(bytes(bad_crc), emu.addr)
    raw.sock.sendto(P.encode(P.MsgType.COMMAND, b.session ^ 0x5A5A, 10**6, 0, P.pack_torque_command([3.0] * 8, 0)),
                    emu.addr)
    body = bytearray(good[:-4])
    body[2] = P.VERSION + 1
    raw.sock.sendto(bytes(body) + struct.pack("<I", zlib.crc32(bytes(body))), emu.addr)
    raw.sock.sendto(b"not a packet", emu.addr)
    # And towards the host: a STATE from another session, one of another version.
    host_addr = b.sock.getsockname()
    st = P.pack_state(P.RobotState(safety=P.Safety.OFF))
    raw.sock.sendto(P.encode(P.MsgType.STATE, b.session ^ 1, 10**6, 0, st), host_addr)
    body = bytearray(P.encode(P.MsgType.STATE, b.session, 10**6, 0, st)[:-4])
    body[2] = 9
    raw.sock.sendto(bytes(body) + struct.pack("<I", zlib.crc32(bytes(body))), host_addr)
    assert hold(b, 0.2) is None  # none of them reached the robot's outputs or the host's state
    c1 = emu.monitor()["counters"]
    assert c1["cmd_bad_crc"] - c0["cmd_bad_crc"] == 1
    assert c1["wrong_session"] - c0["wrong_session"] == 1
    assert c1["bad_version"] - c0["bad_version"] == 1
    assert c1["malformed"] - c0["malformed"] == 1
    m = b.trial_metrics()
    assert m["link_wrong_session"] == 1 and m["link_bad_version"] == 1
    raw.close()


def test_corruption_on_the_link_is_counted_both_ways_and_the_trial_runs(emu, robot):
    b = robot()
    c0 = emu.monitor()["counters"]["cmd_bad_crc"]
    emu.set_faults(corrupt=0.05)
    assert hold(b, 0.5) is None
    assert b.trial_metrics()["link_bad_crc"] > 0
    assert emu.monitor()["counters"]["cmd_bad_crc"] > c0


def test_nan_and_out_of_range_commands_are_rejected(emu):
    emu.clear_faults()
    raw = RawHost(emu.addr)
    raw.hello()
    raw.reset_scene()
    assert raw.request(P.MsgType.ARM)[0] == 0
    raw.pump(0.05, tau=[0.5] * 8)
    n0 = emu.monitor()["counters"]["cmd_invalid"]
    bad = [
        [P.JointCommand(P.JointMode.SERVO, tau_ff=math.nan)] * 8,
        [P.JointCommand(P.JointMode.SERVO, tau_ff=10.0)] * 8,
        [P.JointCommand(P.JointMode.SERVO, kp=1e3, q_des=1.0)] * 8,
        [P.JointCommand(P.JointMode.SERVO, kd=math.inf)] * 8,
    ]
    for joints in bad:
        raw.command(joints=joints)
    raw.pump(0.02, tau=[0.5] * 8)
    st = emu.monitor()
    assert st["counters"]["cmd_invalid"] - n0 == len(bad)
    assert all(math.isfinite(t) and abs(t) <= 3.5 for t in st["last_tau"])
    assert st["safety"] == "ARMED"
    raw.close()


def test_reordered_commands_at_a_session_start_are_dropped_and_never_make_a_counter_negative(emu):
    emu.clear_faults()
    raw = RawHost(emu.addr)
    raw.hello()
    for seq in (5, 3, 3, 9, 9, 7):  # 3 (twice) and 7 arrive late, 9 twice
        raw.cmd_seq = seq - 1
        raw.command([0.0] * 8)
    raw.pump(0.02)
    emu.monitor()  # the robot is alive and answering
    last = raw.states[-1]  # this session's counts: 6, 7, 8 skipped, 7 then came late
    assert last.cmd_received == 2 and last.cmd_lost == 2 and last.cmd_rejected == 4
    raw.close()


def test_servo_before_arming_is_ignored(emu):
    emu.clear_faults()
    raw = RawHost(emu.addr)
    raw.hello()
    raw.reset_scene()
    n0 = emu.monitor()["counters"]["cmd_ignored"]
    raw.pump(0.05, tau=[2.0] * 8)
    st = emu.monitor()
    assert st["counters"]["cmd_ignored"] - n0 >= 20
    assert st["safety"] == "OFF" and st["frozen"]
    assert all(s.safety == P.Safety.OFF and s.tau_est == [0.0] * 8 for s in raw.states[-10:])
    raw.close()


def test_rearm_only_on_request_from_the_measured_posture_without_a_torque_jump(emu):
    emu.clear_faults()
    raw = RawHost(emu.addr)
    raw.hello()
    raw.reset_scene()
    assert raw.request(P.MsgType.ARM)[0] == 0
    raw.pump(0.1, tau=[1.5] * 8)
    raw.pump(0.06)  # silence: the watchdog damps
    raw.pump(0.05, tau=[1.5] * 8)  # commands again, but nobody asked to re-arm
    st = emu.monitor()
    assert st["safety"] == "DAMP" and not st["latched"]
    assert all(abs(t) < 1.0 for t in st["last_tau"])  # damping, not the servo torque
    raw.states.clear()
    assert raw.request(P.MsgType.ARM)[0] == 0
    raw.pump(0.1, tau=[1.5] * 8)
    armed = [s for s in raw.states if s.safety == P.Safety.ARMED]
    assert len(armed) > 50
    taus = [s.tau_est[0] for s in armed]
    steps = [abs(b - a) for a, b in zip(taus, taus[1:])]
    # Ramped in over 20 ms from damping: no jump to 1.5 N*m, yet it gets there.
    assert abs(taus[0]) < 0.3 and max(steps) < 0.3
    assert taus[-1] == pytest.approx(1.5, abs=0.05)
    raw.close()


def test_emulator_options_reach_the_meta_stream():
    e = EmulatorProcess("--latency-ms", "3", "--loss", "0.02", "--burst", "5:30", "--motor-strength", "0.9",
                        "--ground-friction", "0.45", "--mocap-latency-ms", "4")
    try:
        b = HardwareBackend(e.url, yes=True)
        b.reset(Scene())
        assert hold(b, 0.05) is None
        f = b.engine_info()["robot_meta"]["faults"]
        assert (f["latency_ms"], f["loss"], f["bursts"], f["motor_strength"], f["ground_friction"],
                f["mocap_latency_ms"]) == (3.0, 0.02, [[5.0, 30.0]], 0.9, 0.45, 4.0)
        b.close()
    finally:
        e.close()


def test_no_robot_at_the_url_is_a_backend_error():
    with pytest.raises(Exception) as exc:
        HardwareBackend("udp://127.0.0.1:9", yes=True, connect_timeout_s=0.3)
    assert "no answer" in str(exc.value)


def test_arming_needs_a_confirmation(emu):
    emu.clear_faults()
    from robots.backend import OperatorStop

    asked = []
    b = HardwareBackend(emu.url, confirm=lambda prompt: asked.append(prompt) or False)
    with pytest.raises(OperatorStop):
        b.reset(Scene())
    assert asked and "Arm" in asked[-1]
    assert emu.monitor()["safety"] == "OFF"
    b.close()


def test_close_after_an_interrupt_damps_then_turns_the_motors_off(emu, robot):
    """Ctrl-C in the loop propagates; the campaign's close() disarms: damping, then off,
    not latched (the next session may arm at once)."""
    b = robot()

    def interrupt(tick: int) -> None:
        if tick == 50:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        hold(b, 1.0, during=interrupt)
    b.close()
    time.sleep(0.05)
    assert emu.monitor()["safety"] == "DAMP"
    time.sleep(0.2)
    st = emu.monitor()
    assert st["safety"] == "OFF" and not st["latched"] and "DISARMED" in st["faults_named"]
    names = [e[1] for e in st["events"]]
    assert names[-2:] == ["damp", "off"]


def test_the_robots_e_stop_is_an_operator_stop(emu, robot):
    """The runner records an OperatorStop as a truncated trial, not a harness error."""
    from robots.backend import OperatorStop

    b = robot()
    with pytest.raises(OperatorStop):
        hold(b, 1.0, during=lambda t: t == 50 and emu.set_faults(estop_now=True))
    st = emu.monitor()
    assert st["safety"] == "DAMP" and "ESTOP" in st["faults_named"]


def test_a_joint_driven_past_its_range_is_a_safety_stop_not_a_link_error(emu, robot):
    """Legs servoed past the joints' upper limit (3.7 rad): the robot damps with JOINT_LIMIT and
    the driver raises SafetyStop (the runner records a failure of the behavior); a watchdog trip
    stays a plain BackendError (test above)."""
    from robots.backend import SafetyStop

    b = robot()
    with pytest.raises(SafetyStop, match="joint_limit"):
        obs = b.read()
        for tick in range(2000):
            if tick:
                obs = b.read()
            b.truth()
            b.apply([max(-3.0, min(3.0, 8.0 * (4.2 - q) - 0.1 * v)) for q, v in zip(obs.q, obs.qd)])
            b.step()
    assert "JOINT_LIMIT" in emu.monitor()["faults_named"]
