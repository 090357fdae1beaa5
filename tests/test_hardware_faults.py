"""The fault matrix of the hardware link against a lockstep emulator the tests start themselves.

One ``pedictl emulate-robot --lockstep`` subprocess serves the module: robot time advances one
tick (1 ms) per command the host sends (or per STEP request, as if the host were silent), and
latency, loss, bursts, the watchdog and the off timer are counted in those ticks. Each host
read waits for the robot's tick to finish, so what the host sees does not depend on how busy
the machine is: the tests assert exact counts (packets received and lost, held ticks, the tick
a trip fires on) for the fixed fault seed (0). The fault RNG is reseeded at each new session,
so a trial's counts do not depend on the tests before it. The wall-clock figures (period,
round trip, jitter) are measured by benchmarks/bench_hardware.py, not asserted here.

In ``hold(b, s)`` the host's tick t reads the STATE of robot tick A + t (A: the last tick of
the arming handshake) and its command runs robot tick A + t + 1; ``during(t)`` runs after that
command is sent, so a fault set there starts at robot tick A + t + 2 (host tick t + 2).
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

from robots.backend import OperatorStop, SafetyStop, Scene
from robots.minitaur import protocol as P
from robots.minitaur.hardware_backend import HardwareBackend

from hw_helpers import ROOT, EmulatorProcess, RawHost, hold

# One xdist worker runs the module (pyproject.toml: --dist loadgroup): its module-scoped world once.
pytestmark = pytest.mark.xdist_group("hardware_faults")


@pytest.fixture(scope="module")
def emu():
    e = EmulatorProcess("--lockstep")
    yield e
    e.close()


@pytest.fixture
def robot(emu):
    emu.clear_faults()
    backends: list[HardwareBackend] = []

    def connect(**kw) -> HardwareBackend:
        b = HardwareBackend(emu.url, yes=True, **kw)
        b.reset(Scene())
        assert b.lockstep
        backends.append(b)
        return b

    yield connect
    for b in backends:
        b.close()
    emu.clear_faults()


# The counts of the fixed fault seed (0) under random faults: the fault RNG restarts from it at
# each session and draws once per packet (loss, then corruption, then jitter) in tick order.
JITTER_REORDERED, JITTER_HELD = 20, 129
LOSS_COUNTS = {0.01: (6, 10), 0.05: (41, 45)}  # STATE packets lost (host), COMMANDs lost (robot)
HEAVY_LOSS_ALARM_TICK = 250  # the loss window (250 STATE seqs) is full: 20 % > 15 %
CORRUPT_COUNTS = (36, 23)  # bad CRC at the host, at the robot


def events(st: dict, name: str) -> list[list]:
    """Events (time [s], name, detail, robot tick) whose name starts with ``name``."""
    return [e for e in st["events"] if e[1].startswith(name)]


def counts(b: HardwareBackend) -> dict[str, int]:
    m = b.trial_metrics()
    keys = ("link_state_rx", "link_state_lost", "link_reordered", "link_duplicate", "link_stale", "link_bad_crc",
            "link_held_ticks", "link_ticks", "robot_cmd_received", "robot_cmd_lost", "robot_cmd_bad_crc",
            "robot_watchdog_trips")
    return {k: int(m[k]) for k in keys}


@pytest.mark.parametrize("latency_ms", [2, 5, 10])
def test_latency_is_counted_in_ticks_and_recorded_without_a_trip(emu, robot, latency_ms):
    emu.set_faults(latency_ms=float(latency_ms))
    b = robot()
    assert hold(b, 0.4, kp=1.0, kd=0.01) is None
    m = b.trial_metrics()
    # A command reaches the robot latency ticks after it is sent, and the STATE echoing it
    # reaches the host latency ticks later: every STATE echoes the command of 2 x latency ago.
    assert m["link_echo_lag_p50_ticks"] == m["link_echo_lag_max_ticks"] == 2 * latency_ms
    c = counts(b)
    # The arming handshake left latency STATE packets in flight: no tick ran on a held state.
    assert c["link_held_ticks"] == 0 and c["link_state_lost"] == 0 and c["link_reordered"] == 0
    assert c["link_state_rx"] == 400 and c["link_ticks"] == 400
    assert c["robot_watchdog_trips"] == 0
    assert b.engine_info()["robot_meta"]["faults"]["latency_ms"] == latency_ms


def test_jitter_reorders_and_the_same_seed_gives_the_same_counts(emu, robot):
    emu.set_faults(latency_ms=5.0, jitter_ms=2.0)
    runs = []
    for _ in range(2):  # two sessions: the fault RNG restarts from the seed in each
        b = robot()
        assert hold(b, 0.4, kp=1.0, kd=0.01) is None
        runs.append(counts(b))
        b.close()
    assert runs[0] == runs[1]
    c = runs[0]
    # 2 ms of jitter on a 1 ms stream: delays of 5, 6 or 7 ticks, so later packets overtake.
    assert c["link_reordered"] == JITTER_REORDERED and c["link_held_ticks"] == JITTER_HELD
    # Nothing is lost: every one of the trial's 400 STATE packets came, in order or late.
    assert c["link_state_rx"] + c["link_reordered"] == 400
    assert c["link_state_lost"] == 0 and c["robot_watchdog_trips"] == 0


@pytest.mark.parametrize("loss", [0.01, 0.05])
def test_moderate_loss_runs_and_is_counted_exactly(emu, robot, loss):
    emu.set_faults(loss=loss)
    b = robot()
    assert hold(b, 0.6) is None
    c = counts(b)
    assert (c["link_state_lost"], c["robot_cmd_lost"]) == LOSS_COUNTS[loss]
    # Every robot tick of the trial sent one STATE, received or lost; each lost one is a tick
    # the host ran on the held state.
    assert c["link_state_rx"] + c["link_state_lost"] == 600
    assert c["link_held_ticks"] == c["link_state_lost"]
    assert c["robot_watchdog_trips"] == 0


def test_heavy_loss_raises_the_loss_alarm_on_a_fixed_tick(emu, robot):
    b = robot()
    emu.set_faults(loss=0.20)
    why = hold(b, 1.5)
    assert why is not None and "loss alarm" in why
    assert b.lifecycle == "error"
    assert counts(b)["link_ticks"] == HEAVY_LOSS_ALARM_TICK


def test_short_burst_holds_the_last_command(emu, robot):
    b = robot()
    fired = []
    why = hold(b, 0.4, during=lambda t: t == 100 and (emu.set_faults(burst_now_ms=10.0), fired.append(1)))
    assert fired and why is None
    c = counts(b)
    # Robot ticks A+102 .. A+111: their 10 STATEs and the 10 commands sent for them are lost.
    assert c["link_held_ticks"] == 10 and c["link_state_lost"] == 10 and c["robot_cmd_lost"] == 10
    assert c["robot_watchdog_trips"] == 0 and c["link_state_rx"] == 400 - 10


def test_25ms_burst_damps_the_robot_on_the_21st_silent_tick_and_ends_the_trial(emu, robot):
    b = robot()
    why = hold(b, 0.5, during=lambda t: t == 100 and emu.set_faults(burst_now_ms=25.0))
    assert why is not None and "robot stopped" in why and "watchdog_damp" in why
    st = emu.monitor()
    damp = events(st, "damp")[-1]
    assert "watchdog: no valid command for 21.0 ms" in damp[2]
    # The last command came on robot tick A+101; 20 silent ticks are allowed, the 21st damps.
    assert damp[3] - st["last_cmd_tick"] == 21
    assert st["counters"]["watchdog_trips"] >= 1
    # The host held ticks 102..126 (the burst) and read the DAMP state on tick 127.
    c = counts(b)
    assert c["link_held_ticks"] == 25 and c["link_state_lost"] == 25 and c["link_ticks"] == 127


def test_500ms_burst_host_times_out_after_51_ticks_and_the_robot_latches_off(emu, robot):
    b = robot()
    why = hold(b, 1.0, during=lambda t: t == 100 and emu.set_faults(burst_now_ms=500.0))
    assert why == "link timeout: no valid state packet for 51 robot ticks (limit 50 ticks)"
    assert counts(b)["link_ticks"] == 152 and counts(b)["link_held_ticks"] == 51
    # Latched: every later read fails the same way, until a new session.
    with pytest.raises(Exception) as again:
        b.read()
    assert str(again.value) == why
    # The host has stopped sending; the robot's time runs on only with STEP (a silent host).
    st = emu.monitor()
    last = st["last_cmd_tick"]
    assert st["safety"] == "DAMP" and events(st, "damp")[-1][3] - last == 21
    emu.step(last + 199 - st["tick"])  # up to the 199th tick without a command: still damping
    assert emu.monitor()["safety"] == "DAMP"
    emu.step(1)  # the 200th: motors off, latched
    st = emu.monitor()
    assert st["safety"] == "OFF" and st["latched"] and "WATCHDOG_OFF" in st["faults_named"]
    assert events(st, "off latched")[-1][3] - last == 200
    # The next trial's new session clears the latch: the robot arms again (after the outage).
    b.reset(Scene())
    assert hold(b, 0.1) is None


def _stopped(pid: int) -> bool:
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0] in ("T", "t")


def test_host_paused_robot_damps_and_stays_latched(emu):
    emu.clear_faults()
    n0 = emu.monitor()["counters"]["cmd_received"]
    host = subprocess.Popen([sys.executable, os.path.join(ROOT, "tests", "hw_helpers.py"), str(emu.addr[1])],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=ROOT)
    try:
        assert host.stdout.readline().strip() == "armed"
        end = time.monotonic() + 30.0
        while emu.monitor()["counters"]["cmd_received"] - n0 < 100:  # the host's loop is running
            assert time.monotonic() < end, "the host sent no commands"
            time.sleep(0.01)
        host.send_signal(signal.SIGSTOP)
        end = time.monotonic() + 10.0
        while not _stopped(host.pid):  # synchronisation only: nothing timed is asserted
            assert time.monotonic() < end, "the host did not stop"
            time.sleep(0.01)
        # Every command the host sent is in the robot's socket before this request.
        st = emu.monitor()
        assert st["safety"] == "ARMED"
        last = st["last_cmd_tick"]
        assert st["tick"] == last  # each command ran its own tick
        emu.step(20)
        assert emu.monitor()["safety"] == "ARMED"  # 20 silent ticks: the last command holds
        emu.step(1)
        st = emu.monitor()
        assert st["safety"] == "DAMP" and events(st, "damp")[-1][3] == last + 21
        emu.step(178)
        assert emu.monitor()["safety"] == "DAMP"
        emu.step(1)
        st = emu.monitor()
        assert st["safety"] == "OFF" and st["latched"], st
        assert events(st, "off latched")[-1][3] == last + 200
        names = [e[1] for e in st["events"]]
        assert names.index("damp") < names.index("off latched")
        host.send_signal(signal.SIGCONT)
        line = host.stdout.readline()
        assert line.startswith("error: robot stopped"), line
        assert emu.monitor()["latched"]  # the host's return does not un-latch the robot
        assert host.wait(30) == 3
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
    assert c1["ticks"] - c0["ticks"] == 200  # none of them ran a tick
    m = b.trial_metrics()
    assert m["link_wrong_session"] == 1 and m["link_bad_version"] == 1
    raw.close()


def test_corruption_on_the_link_is_counted_both_ways_and_the_trial_runs(emu, robot):
    b = robot()
    st0 = emu.monitor()
    emu.set_faults(corrupt=0.05)
    assert hold(b, 0.5) is None
    st = emu.monitor()
    host_bad, robot_bad = b.trial_metrics()["link_bad_crc"], st["counters"]["cmd_bad_crc"] - st0["counters"]["cmd_bad_crc"]
    assert (host_bad, robot_bad) == CORRUPT_COUNTS
    # Each packet the link corrupted was caught by the other end's CRC check, none slipped by.
    assert st["link"]["down_corrupted"] - st0["link"]["down_corrupted"] == host_bad
    assert st["link"]["up_corrupted"] - st0["link"]["up_corrupted"] == robot_bad


def test_nan_and_out_of_range_commands_are_rejected(emu):
    emu.clear_faults()
    raw = RawHost(emu.addr)
    raw.hello()
    raw.reset_scene()
    assert raw.request(P.MsgType.ARM)[0] == 0
    raw.ticks(50, tau=[0.5] * 8)
    n0 = emu.monitor()["counters"]["cmd_invalid"]
    bad = [
        [P.JointCommand(P.JointMode.SERVO, tau_ff=math.nan)] * 8,
        [P.JointCommand(P.JointMode.SERVO, tau_ff=10.0)] * 8,
        [P.JointCommand(P.JointMode.SERVO, kp=1e3, q_des=1.0)] * 8,
        [P.JointCommand(P.JointMode.SERVO, kd=math.inf)] * 8,
    ]
    for joints in bad:
        raw.tick(joints=joints)
    assert raw.states[-1].cmd_invalid - raw.states[-5].cmd_invalid == len(bad)
    raw.ticks(20, tau=[0.5] * 8)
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
        raw.tick([0.0] * 8)
    last = raw.states[-1]  # this session's counts: 6, 7, 8 skipped, 7 then came late
    assert last.cmd_received == 2 and last.cmd_lost == 2 and last.cmd_rejected == 4
    assert len(raw.states) == 6  # one tick, one STATE per command
    raw.close()


def test_servo_before_arming_is_ignored(emu):
    emu.clear_faults()
    raw = RawHost(emu.addr)
    raw.hello()
    raw.reset_scene()
    n0 = emu.monitor()["counters"]["cmd_ignored"]
    raw.ticks(50, tau=[2.0] * 8)
    st = emu.monitor()
    assert st["counters"]["cmd_ignored"] - n0 == 50
    assert st["safety"] == "OFF" and st["frozen"]
    assert all(s.safety == P.Safety.OFF and s.tau_est == [0.0] * 8 for s in raw.states[-10:])
    raw.close()


def test_rearm_only_on_request_from_the_measured_posture_without_a_torque_jump(emu):
    emu.clear_faults()
    raw = RawHost(emu.addr)
    raw.hello()
    raw.reset_scene()
    assert raw.request(P.MsgType.ARM)[0] == 0
    raw.ticks(100, tau=[1.5] * 8)
    raw.step(60)  # silence: the watchdog damps on the 21st tick
    assert sum(s.safety == P.Safety.DAMP for s in raw.states[-60:]) == 60 - 20
    raw.ticks(50, tau=[1.5] * 8)  # commands again, but nobody asked to re-arm
    st = emu.monitor()
    assert st["safety"] == "DAMP" and not st["latched"]
    assert all(abs(t) < 1.0 for t in st["last_tau"])  # damping, not the servo torque
    raw.states.clear()
    assert raw.request(P.MsgType.ARM)[0] == 0
    raw.ticks(100, tau=[1.5] * 8)
    armed = [s for s in raw.states if s.safety == P.Safety.ARMED]
    assert len(armed) >= 50  # (1.5 N*m on every joint drives a leg to its joint limit later)
    taus = [s.tau_est[0] for s in armed]
    steps = [abs(b - a) for a, b in zip(taus, taus[1:])]
    # Ramped in over 20 ticks from damping: no jump to 1.5 N*m, yet it gets there.
    assert abs(taus[0]) < 0.3 and max(steps) < 0.3
    assert taus[19] == pytest.approx(1.5, abs=0.05) and taus[-1] == pytest.approx(1.5, abs=0.05)
    raw.close()


def test_emulator_options_reach_the_meta_stream():
    e = EmulatorProcess("--lockstep", "--latency-ms", "3", "--loss", "0.02", "--burst", "5:30",
                        "--motor-strength", "0.9", "--ground-friction", "0.45", "--mocap-latency-ms", "4")
    try:
        b = HardwareBackend(e.url, yes=True)
        b.reset(Scene())
        assert hold(b, 0.05) is None
        meta = b.engine_info()["robot_meta"]
        f = meta["faults"]
        assert (f["latency_ms"], f["loss"], f["bursts"], f["motor_strength"], f["ground_friction"],
                f["mocap_latency_ms"]) == (3.0, 0.02, [[5.0, 30.0]], 0.9, 0.45, 4.0)
        assert meta["lockstep"] is True and meta["realtime"] is False
        b.close()
    finally:
        e.close()


def test_no_robot_at_the_url_is_a_backend_error():
    with pytest.raises(Exception) as exc:
        HardwareBackend("udp://127.0.0.1:9", yes=True, connect_timeout_s=0.3)
    assert "no answer" in str(exc.value)


def test_an_unresolvable_robot_host_says_so():
    from robots.backend import BackendError

    with pytest.raises(BackendError, match="'no-such-host.invalid' cannot be resolved"):
        HardwareBackend("udp://no-such-host.invalid:1", yes=True, connect_timeout_s=0.3)


def test_arming_needs_a_confirmation(emu):
    emu.clear_faults()
    asked = []
    b = HardwareBackend(emu.url, confirm=lambda prompt: asked.append(prompt) or False)
    with pytest.raises(OperatorStop):
        b.reset(Scene())
    assert asked and "Arm" in asked[-1]
    assert emu.monitor()["safety"] == "OFF"
    b.close()


def test_close_after_an_interrupt_damps_then_turns_the_motors_off_after_100_ticks(emu, robot):
    """Ctrl-C in the loop propagates; the campaign's close() disarms: damping for the disarm
    time (100 ticks), then off, not latched (the next session may arm at once)."""
    b = robot()

    def interrupt(tick: int) -> None:
        if tick == 50:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        hold(b, 1.0, during=interrupt)
    b.close()
    assert emu.monitor()["safety"] == "DAMP"
    emu.step(100)  # damping on the DISARM's tick and the 99 after it
    assert emu.monitor()["safety"] == "DAMP"
    emu.step(1)
    st = emu.monitor()
    assert st["safety"] == "OFF" and not st["latched"] and "DISARMED" in st["faults_named"]
    names = [e[1] for e in st["events"]]
    assert names[-2:] == ["damp", "off"]
    assert st["events"][-1][3] - st["events"][-2][3] == 100


def test_the_robots_e_stop_is_an_operator_stop(emu, robot):
    """The runner records an OperatorStop as a truncated trial, not a harness error."""
    b = robot()
    with pytest.raises(OperatorStop):
        hold(b, 1.0, during=lambda t: t == 50 and emu.set_faults(estop_now=True))
    assert b.counts["ticks"] == 52  # the e-stop came before robot tick A+52, read on host tick 52
    st = emu.monitor()
    assert st["safety"] == "DAMP" and "ESTOP" in st["faults_named"]


def test_a_joint_driven_past_its_range_is_a_safety_stop_not_a_link_error(emu, robot):
    """Legs servoed past the joints' upper limit (3.7 rad): the robot damps with JOINT_LIMIT and
    the driver raises SafetyStop (the runner records a failure of the behavior); a watchdog trip
    stays a plain BackendError (test above)."""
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
