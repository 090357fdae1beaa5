"""Layer 1: the robot link's packets as pure functions (no sockets, no physics)."""

from __future__ import annotations

import math
import struct
import zlib

import pytest

from robots.minitaur import protocol as P


def test_command_round_trip_and_header():
    cmd = P.Command([P.JointCommand(P.JointMode.SERVO, 0.1 * k, -0.2, 3.0, 0.05, 0.5 - 0.1 * k)
                     for k in range(8)], last_state_seq=77)
    buf = P.encode(P.MsgType.COMMAND, 0xDEADBEEF, 12, 123456789012, P.pack_command(cmd))
    pkt = P.decode(buf)
    assert (pkt.type, pkt.session, pkt.seq, pkt.t_ns) == (P.MsgType.COMMAND, 0xDEADBEEF, 12, 123456789012)
    back = P.unpack_command(pkt.payload)
    assert back.last_state_seq == 77
    for a, b in zip(cmd.joints, back.joints):
        assert a.mode == b.mode
        for f in ("q_des", "dq_des", "kp", "kd", "tau_ff"):
            assert getattr(b, f) == pytest.approx(getattr(a, f), abs=1e-6)


def test_torque_command_fast_path_equals_generic_packing():
    tau = [0.5, -1.0, 3.5, -3.5, 0.0, 1e-3, 2.0, -2.0]
    generic = P.pack_command(P.Command([P.JointCommand(P.JointMode.SERVO, tau_ff=t) for t in tau], 9))
    assert P.pack_torque_command(tau, 9) == generic


def test_state_round_trip():
    s = P.RobotState(robot_t_ns=5_000_000, last_cmd_seq=41, last_cmd_t_ns=99, safety=P.Safety.ARMED,
                     fault_bits=int(P.Fault.WATCHDOG_DAMP), meta_id=7, cmd_received=40, cmd_lost=1,
                     cmd_bad_crc=2, cmd_rejected=3, cmd_invalid=4, cmd_ignored=5, watchdog_trips=6)
    s.q = [0.1 * k for k in range(8)]
    s.dq = [-1.0 * k for k in range(8)]
    s.rpy = [0.01, -0.2, 0.3]
    s.gyro = [1.0, 2.0, 3.0]
    s.contact_bits = 0b1010
    s.est_pos = [0.1, 0.0, 0.2]
    s.toe_pos = [float(i) for i in range(12)]
    s.est_flags = 1
    pkt = P.decode(P.encode(P.MsgType.STATE, 1, 2, 3, P.pack_state(s)))
    back = P.unpack_state(pkt.payload)
    for f in ("robot_t_ns", "last_cmd_seq", "last_cmd_t_ns", "safety", "fault_bits", "meta_id", "cmd_received",
              "cmd_lost", "cmd_bad_crc", "cmd_rejected", "cmd_invalid", "cmd_ignored", "watchdog_trips",
              "contact_bits", "est_flags"):
        assert getattr(back, f) == getattr(s, f), f
    assert back.q == pytest.approx(s.q, abs=1e-6)
    assert back.dq == pytest.approx(s.dq)
    assert back.rpy == pytest.approx(s.rpy, abs=1e-7)
    assert back.toe_pos == pytest.approx(s.toe_pos)


def test_mocap_round_trip_with_and_without_sim_truth():
    m = P.Mocap(capture_t_ns=10, flags=P.MOCAP_BODY_VALID | P.MOCAP_OBJECT_VALID,
                body=[float(i) for i in range(13)], obj=[-float(i) for i in range(13)])
    back = P.unpack_mocap(P.decode(P.encode(P.MsgType.MOCAP, 0, 1, 0, P.pack_mocap(m))).payload)
    assert back.sim is None and back.body == m.body and back.obj == m.obj
    m.sim = P.SimTruth(com=[1, 2, 3, 4, 5, 6], tip_ground_bits=5, tip_object_bits=2, ground_links=1 << 31,
                       object_links=3, tip_ground_fn=[10.0, 0, 0, 20.0])
    back = P.unpack_mocap(P.pack_mocap(m))
    assert back.sim is not None and back.sim.ground_links == 1 << 31 and back.sim.tip_ground_bits == 5
    assert back.sim.tip_ground_fn == [10.0, 0.0, 0.0, 20.0]


def test_one_flipped_bit_anywhere_is_a_crc_error():
    buf = bytearray(P.encode(P.MsgType.COMMAND, 1, 1, 1, P.pack_torque_command([0.0] * 8, 0)))
    for i in (0, 5, 20, len(buf) // 2, len(buf) - 1):
        bad = bytearray(buf)
        bad[i] ^= 0x10
        with pytest.raises(P.BadCRC):
            P.decode(bytes(bad))


def _reseal(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


def test_wrong_version_magic_length_type_are_rejected_by_kind():
    good = P.encode(P.MsgType.HELLO, 0, 1, 0, P.HELLO.pack(5, 0))[:-4]
    wrong_version = bytearray(good)
    wrong_version[2] = P.VERSION + 1
    with pytest.raises(P.BadVersion) as e:
        P.decode(_reseal(bytes(wrong_version)))
    assert e.value.kind == "bad_version"
    wrong_magic = bytearray(good)
    wrong_magic[0] ^= 0xFF
    with pytest.raises(P.BadMagic):
        P.decode(_reseal(bytes(wrong_magic)))
    with pytest.raises(P.BadLength):
        P.decode(b"\x00" * 10)
    short_state = P.encode(P.MsgType.STATE, 1, 1, 1, b"\x00" * 20)
    with pytest.raises(P.BadLength):
        P.decode(short_state)
    unknown = bytearray(good)
    unknown[3] = 0x3F
    with pytest.raises(P.UnknownType):
        P.decode(_reseal(bytes(unknown)))


def test_sequence_rule_new_duplicate_reordered_stale_and_wrap():
    V = P.SeqVerdict
    assert P.classify_seq(None, 5) == (V.NEW, 0)
    assert P.classify_seq(5, 6) == (V.NEW, 0)
    assert P.classify_seq(5, 9) == (V.NEW, 3)  # 6, 7, 8 lost
    assert P.classify_seq(5, 5) == (V.DUPLICATE, 0)
    assert P.classify_seq(9, 7) == (V.REORDERED, 0)
    assert P.classify_seq(100_000, 10) == (V.STALE, 0)
    assert P.classify_seq(0xFFFFFFFF, 0) == (V.NEW, 0)  # wrap-around
    assert P.classify_seq(0xFFFFFFFE, 1) == (V.NEW, 2)
    assert P.classify_seq(1, 0xFFFFFFFF) == (V.REORDERED, 0)


def test_stream_filter_drops_and_counts_like_a_receiver():
    """A receiver fed a shuffled stream keeps only strictly newer packets."""
    arrivals = [1, 2, 2, 4, 3, 5, 9, 8, 10, 10, 1]
    last, accepted, counts = None, [], {v: 0 for v in P.SeqVerdict}
    lost = 0
    for s in arrivals:
        v, gap = P.classify_seq(last, s)
        counts[v] += 1
        if v is P.SeqVerdict.NEW:
            accepted.append(s)
            lost += gap
            last = s
    assert accepted == [1, 2, 4, 5, 9, 10]
    assert counts[P.SeqVerdict.DUPLICATE] == 2 and counts[P.SeqVerdict.REORDERED] == 3
    assert lost == 1 + 3  # 3, then 6-8 (3 and 8 arrived late and were dropped)


def test_validate_command_rejects_nan_and_out_of_range():
    lim = P.CommandLimits()
    ok = P.Command([P.JointCommand(P.JointMode.SERVO, tau_ff=1.0) for _ in range(8)])
    assert P.validate_command(ok, lim) is None
    for field, value in (("tau_ff", math.nan), ("kp", math.inf), ("tau_ff", 5.0), ("kp", 100.0),
                         ("kd", -1.0), ("mode", 7)):
        bad = P.Command([P.JointCommand(P.JointMode.SERVO, tau_ff=1.0) for _ in range(8)])
        setattr(bad.joints[3], field, value)
        why = P.validate_command(bad, lim)
        assert why is not None and why.startswith("joint 3"), (field, why)
    high_q = P.Command([P.JointCommand(P.JointMode.SERVO, q_des=10.0, kp=5.0) for _ in range(8)])
    assert "q_des" in P.validate_command(high_q, lim)


def test_loss_window_counts_missing_numbers_and_forgives_late_ones():
    w = P.LossWindow(100)
    for seq in range(1, 51):
        w.add(seq)
    assert w.fraction == 0.0 and not w.full
    seq = 50
    for _ in range(25):
        seq += 2  # one number skipped each time
        w.add(seq)
    assert w.full and w.fraction == pytest.approx(0.25)
    for late in range(51, 100, 2)[:10]:  # ten of the skipped ones arrive late
        w.add(late)
    assert w.fraction == pytest.approx(0.15)
    for _ in range(100):
        seq += 1
        w.add(seq)
    assert w.fraction == 0.0
    w2 = P.LossWindow(10)
    w2.add(0xFFFFFFFE)
    w2.add(1)  # across the wrap: 0xFFFFFFFF and 0 missing
    assert w2.fraction == pytest.approx(2 / 4)


def test_attitude_helpers_match_pybullet():
    pybullet = pytest.importorskip("pybullet")
    for rpy in ((0.1, -0.3, 0.7), (-0.4, 0.2, -2.5), (0.0, 0.0, 0.0)):
        q = P.quat_from_rpy(*rpy)
        assert q == pytest.approx(pybullet.getQuaternionFromEuler(rpy), abs=1e-12)
        assert P.rpy_from_quat(*q) == pytest.approx(rpy, abs=1e-12)
        m = pybullet.getMatrixFromQuaternion(q)
        assert P.rotation_from_rpy(*rpy) == pytest.approx(m, abs=1e-12)
        v = (0.3, -1.0, 2.0)
        assert P.rotate_t(m, P.rotate(m, v)) == pytest.approx(v, abs=1e-12)


def test_lockstep_step_and_tick_round_trip():
    pkt = P.decode(P.encode(P.MsgType.TICK, 7, 3, 0, P.TICK.pack(12345, P.MsgType.COMMAND, 99, 98)))
    assert pkt.type == P.MsgType.TICK and P.TICK.unpack_from(pkt.payload) == (12345, P.MsgType.COMMAND, 99, 98)
    assert P.STEP.unpack_from(P.decode(P.encode(P.MsgType.STEP, 0, 1, 0, P.STEP.pack(250))).payload) == (250,)
    with pytest.raises(P.BadLength):
        P.decode(P.encode(P.MsgType.TICK, 7, 3, 0, b"\x00" * 4))
    assert P.Capability.LOCKSTEP not in (P.Capability.EMULATOR | P.Capability.SIM_TRUTH)


@pytest.mark.parametrize("meta, bad", [
    ({"safety": {"watchdog_s": 0.02, "off_after_s": 0.2, "tilt_limit_rad": 0.5}}, None),
    ({"safety": {"tilt_limit_rad": math.nan}}, "tilt_limit_rad"),
    ({"safety": {"watchdog_s": 0.2, "off_after_s": 0.1}}, "off_after_s"),
    ({"safety": {"watchdog_s": True}}, "watchdog_s"),
    ({"command_limits": {"q_min_rad": 1.0, "q_max_rad": 0.5}}, "q_min_rad"),
    ({"command_limits": {"kd_max": math.inf}}, "kd_max"),
    ({}, None),  # a robot that reports nothing is not judged here (the host requires a META)
])
def test_check_robot_meta_names_the_unusable_limit(meta, bad):
    why = P.check_robot_meta(meta)
    assert (why is None) if bad is None else (why is not None and why.startswith(bad)), why
