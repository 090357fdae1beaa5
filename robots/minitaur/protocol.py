"""pedictl's robot link: versioned binary UDP packets between the host and a robot-side bridge.

The specification is ``docs/hardware-protocol.md``; this module is its reference
implementation (the host driver and the emulator both use it, a lab's robot-side bridge can
port it). Every packet is

    header (20 bytes) | payload | CRC32 (4 bytes, zlib.crc32 of header + payload)

little-endian throughout. The header carries the magic, the protocol version, the message
type, the session ID (from the HELLO / HELLO_ACK handshake; 0 in a HELLO), a u32 sequence
number (per sender and stream, starting at 1 in each session) and the sender's monotonic
clock [ns]. Nothing here does I/O or keeps time: packing, unpacking, validation and the
sequence rule are pure functions, unit-tested on their own.

Units: SI (rad, rad/s, N*m, A, degC, V, m, m/s, m/s^2); joint angles and torques in pedictl's
sign convention and motor order (:data:`robots.minitaur.constants.MOTOR_NAMES`).
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import struct
import zlib
from typing import Any, Sequence

MAGIC = 0x5044  # b"DP" on the wire (little-endian "PD")
VERSION = 1
N_JOINTS = 8
N_LEGS = 4
MAX_PACKET_BYTES = 65000

HEADER = struct.Struct("<HBBIIQ")  # magic, version, type, session, seq, sender t [ns]
CRC = struct.Struct("<I")
OVERHEAD = HEADER.size + CRC.size


class MsgType(enum.IntEnum):
    """Message types. Host -> robot below 0x40; robot -> host 0x40..0x7f; tooling 0x80+."""

    HELLO = 0x01        # host: open a session (session field 0); payload: nonce
    ARM = 0x02          # host: enable servo from the measured posture
    DISARM = 0x03       # host: damp, then motors off (not latched)
    COMMAND = 0x04      # host: 1 kHz per-joint command
    RESET_SCENE = 0x10  # host -> emulator only: rebuild the simulated world (JSON Scene)
    HELLO_ACK = 0x41    # robot: session granted; payload: nonce echo, session, capabilities
    ACK = 0x42          # robot: reply to ARM / DISARM / RESET_SCENE: status and text
    STATE = 0x43        # robot: 1 kHz state
    META = 0x44         # robot: JSON metadata (limits, injected faults, model mismatch)
    MOCAP = 0x50        # motion capture: body and object pose and twist (+ emulator truth)
    SET_FAULTS = 0x80   # tooling -> emulator: change injected faults at run time (JSON)
    MONITOR = 0x81      # tooling -> emulator: ask for a status snapshot
    MONITOR_REPLY = 0xC1  # emulator -> tooling: JSON status snapshot
    STEP = 0x82         # tooling or host -> emulator in lockstep: run N robot ticks now
    TICK = 0xC2         # emulator in lockstep -> host / tooling: a tick (or a STEP) is done


class JointMode(enum.IntEnum):
    """Per-joint command mode."""

    OFF = 0    # no torque
    DAMP = 1   # tau = -kd_damp * dq (the robot's own damping gain)
    SERVO = 2  # tau = kp (q_des - q) + kd (dq_des - dq) + tau_ff


class Safety(enum.IntEnum):
    """The robot's safety state, reported in every STATE packet."""

    OFF = 0     # motors off (after HELLO, DISARM's end, or a latched trip)
    DAMP = 1    # damping (watchdog, fault or DISARM), then OFF
    ARMED = 2   # servo commands are applied


class Fault(enum.IntFlag):
    """Robot fault / event bits (STATE.fault_bits). LATCHED: only a new session clears it."""

    NONE = 0
    WATCHDOG_DAMP = 1 << 0   # no valid command for the watchdog time (20 ms): damping
    WATCHDOG_OFF = 1 << 1    # still none after the off time (200 ms): motors off
    TILT = 1 << 2            # |roll| or |pitch| reached the tilt limit
    JOINT_LIMIT = 1 << 3     # a joint left its allowed range
    LATCHED = 1 << 4         # motors off until a new session
    DISARMED = 1 << 5        # the host asked to disarm
    OVERTEMP = 1 << 6
    LOW_BATTERY = 1 << 7
    FROZEN = 1 << 8          # emulator only: world held at its reset pose until the first servo command
    ESTOP = 1 << 9           # the operator's e-stop on the robot side: damping, then off (latched)


class Capability(enum.IntFlag):
    """HELLO_ACK capability bits."""

    NONE = 0
    EMULATOR = 1 << 0    # accepts RESET_SCENE, SET_FAULTS, MONITOR
    SIM_TRUTH = 1 << 1   # MOCAP packets carry the simulator's contact truth extension
    LOCKSTEP = 1 << 2    # robot time advances one tick per COMMAND (or STEP), not on the wall clock


class ProtocolError(ValueError):
    """A packet that cannot be accepted; ``kind`` names the counter it goes to."""

    kind = "malformed"


class BadMagic(ProtocolError):
    kind = "bad_magic"


class BadCRC(ProtocolError):
    kind = "bad_crc"


class BadVersion(ProtocolError):
    kind = "bad_version"


class BadLength(ProtocolError):
    kind = "malformed"


class UnknownType(ProtocolError):
    kind = "malformed"


@dataclasses.dataclass
class Packet:
    """A decoded packet: header fields and the raw payload."""

    type: MsgType
    session: int
    seq: int
    t_ns: int
    payload: bytes


def encode(msg_type: int, session: int, seq: int, t_ns: int, payload: bytes = b"") -> bytes:
    """One packet: header, payload, CRC32 over both."""
    body = HEADER.pack(MAGIC, VERSION, int(msg_type), session & 0xFFFFFFFF, seq & 0xFFFFFFFF,
                       t_ns & 0xFFFFFFFFFFFFFFFF) + payload
    return body + CRC.pack(zlib.crc32(body) & 0xFFFFFFFF)


def decode(buf: bytes) -> Packet:
    """Validate and split a datagram; raise a :class:`ProtocolError` subclass if it is not a
    well-formed packet of this version (the CRC is checked before anything else is trusted)."""
    if len(buf) < OVERHEAD:
        raise BadLength(f"{len(buf)} bytes is shorter than a header and CRC")
    body, (crc,) = buf[:-CRC.size], CRC.unpack_from(buf, len(buf) - CRC.size)
    if zlib.crc32(body) & 0xFFFFFFFF != crc:
        raise BadCRC("CRC32 mismatch")
    magic, version, mtype, session, seq, t_ns = HEADER.unpack_from(body)
    if magic != MAGIC:
        raise BadMagic(f"magic 0x{magic:04x}")
    if version != VERSION:
        raise BadVersion(f"protocol version {version} (this end speaks {VERSION})")
    try:
        mt = MsgType(mtype)
    except ValueError:
        raise UnknownType(f"message type 0x{mtype:02x}") from None
    payload = body[HEADER.size:]
    need = _FIXED_SIZE.get(mt)
    if need is not None and len(payload) < need:
        raise BadLength(f"{mt.name} payload {len(payload)} bytes, needs {need}")
    return Packet(mt, session, seq, t_ns, payload)


# -- sequence numbers -------------------------------------------------------------------
class SeqVerdict(enum.Enum):
    NEW = "new"              # newer than anything seen: accept
    DUPLICATE = "duplicate"  # the same number again: drop
    REORDERED = "reordered"  # older, within the reorder window: arrived late, drop
    STALE = "stale"          # much older (or from before a restart): drop


REORDER_WINDOW = 1024


def classify_seq(last: int | None, seq: int) -> tuple[SeqVerdict, int]:
    """Compare a packet's u32 sequence number with the newest accepted so far (``None``: none
    yet) by serial-number arithmetic (RFC 1982, so it survives the 2^32 wrap). Returns the
    verdict and, for a NEW packet, how many numbers were skipped (lost so far)."""
    seq &= 0xFFFFFFFF
    if last is None:
        return SeqVerdict.NEW, 0
    d = (seq - last) & 0xFFFFFFFF
    if d == 0:
        return SeqVerdict.DUPLICATE, 0
    if d < 0x80000000:
        return SeqVerdict.NEW, d - 1
    behind = 0x100000000 - d
    return (SeqVerdict.REORDERED if behind <= REORDER_WINDOW else SeqVerdict.STALE), 0


# -- payloads ---------------------------------------------------------------------------
HELLO = struct.Struct("<IH")           # nonce, client flags
HELLO_ACK = struct.Struct("<IIIH")     # nonce echo, session, capabilities, control rate [Hz]
ACK = struct.Struct("<BIB")            # request type, request seq, status (0 ok); + utf-8 text
JOINT_CMD = struct.Struct("<Bfffff")   # mode, q_des, dq_des, kp, kd, tau_ff
COMMAND_HEAD = struct.Struct("<I")     # newest STATE seq the host had seen
STATE_HEAD = struct.Struct("<QIQBIIIIIIIIH")
# robot time since scene reset [ns], last applied command seq, its sender t [ns], safety,
# fault bits, meta id, counters: commands received, lost, bad CRC, rejected (session, version,
# stale, duplicate), invalid (NaN / out of range), ignored (servo while not armed), watchdog trips
JOINT_STATE = struct.Struct("<fffffB")  # q, dq, tau_est, current, temperature, fault bits
STATE_TAIL = struct.Struct("<9ff B 6f 12f B")
# IMU roll, pitch (about +y), yaw [rad], gyro x y z (body axes) [rad/s], acc x y z (body axes,
# specific force) [m/s^2]; battery [V]; toe contact bits (bit i: leg i); estimate: body x y z
# [m], xd yd zd [m/s] (world); toe positions 4 x (x y z) world [m]; estimate flags (bit 0 valid)
MOCAP_HEAD = struct.Struct("<QB")       # capture time (sender clock) [ns], flags
MOCAP_BODY = struct.Struct("<13d")      # pos 3, quat (x y z w) 4, lin vel 3, ang vel 3 (world)
MOCAP_SIM = struct.Struct("<6d12dBB4f4fII")
# emulator extension: com x y z, com xd yd zd; toe tips 4 x 3; tip-ground bits, tip-object bits;
# tip-ground normal forces 4, tip-object normal forces 4 [N]; ground-link mask, object-link mask

STEP = struct.Struct("<I")              # ticks to run
TICK = struct.Struct("<QBII")
# lockstep marker: robot tick count, what triggered it (COMMAND or STEP), that packet's seq, the
# newest STATE seq of this session the robot put on the wire uncorrupted (0: none yet)

MOCAP_BODY_VALID, MOCAP_OBJECT_VALID, MOCAP_SIM_TRUTH = 1, 2, 4

_FIXED_SIZE = {
    MsgType.HELLO: HELLO.size,
    MsgType.HELLO_ACK: HELLO_ACK.size,
    MsgType.ACK: ACK.size,
    MsgType.COMMAND: COMMAND_HEAD.size + N_JOINTS * JOINT_CMD.size,
    MsgType.STATE: STATE_HEAD.size + N_JOINTS * JOINT_STATE.size + STATE_TAIL.size,
    MsgType.MOCAP: MOCAP_HEAD.size,
    MsgType.STEP: STEP.size,
    MsgType.TICK: TICK.size,
}


@dataclasses.dataclass
class JointCommand:
    """One joint's command. Units: rad, rad/s, N*m/rad, N*m*s/rad, N*m."""

    mode: int = JointMode.OFF
    q_des: float = 0.0
    dq_des: float = 0.0
    kp: float = 0.0
    kd: float = 0.0
    tau_ff: float = 0.0


@dataclasses.dataclass
class Command:
    """A COMMAND payload: 8 joints and the newest STATE sequence the host had seen."""

    joints: list[JointCommand] = dataclasses.field(
        default_factory=lambda: [JointCommand() for _ in range(N_JOINTS)])
    last_state_seq: int = 0


def pack_command(cmd: Command) -> bytes:
    out = [COMMAND_HEAD.pack(cmd.last_state_seq & 0xFFFFFFFF)]
    for j in cmd.joints:
        out.append(JOINT_CMD.pack(int(j.mode), j.q_des, j.dq_des, j.kp, j.kd, j.tau_ff))
    return b"".join(out)


def pack_torque_command(tau: Sequence[float], last_state_seq: int) -> bytes:
    """The driver's usual command, packed without building objects: every joint SERVO with
    kp = kd = 0 and tau_ff = tau[k] [N*m] (the 1 kHz hot path)."""
    return COMMAND_HEAD.pack(last_state_seq & 0xFFFFFFFF) + b"".join(
        JOINT_CMD.pack(JointMode.SERVO, 0.0, 0.0, 0.0, 0.0, t) for t in tau)


def unpack_command(payload: bytes) -> Command:
    (last,) = COMMAND_HEAD.unpack_from(payload)
    joints = [JointCommand(*JOINT_CMD.unpack_from(payload, COMMAND_HEAD.size + k * JOINT_CMD.size))
              for k in range(N_JOINTS)]
    return Command(joints, last)


# -- safety limits: the ranges a robot may use (both ends check them) ------------------------
SAFETY_LIMIT_RANGES: dict[str, tuple[float, float]] = {
    "watchdog_s": (0.001, 1.0),      # no valid command this long: damping
    "off_after_s": (0.001, 10.0),    # none this long: motors off, latched (must exceed watchdog_s)
    "tilt_limit_rad": (0.05, 1.5),   # |roll| or |pitch| trip
}
COMMAND_LIMIT_RANGES: dict[str, tuple[float, float]] = {
    "q_min_rad": (-7.0, 7.0),
    "q_max_rad": (-7.0, 7.0),        # and q_min_rad < q_max_rad
    "dq_max_radps": (0.1, 1000.0),
    "kp_max": (0.0, 1000.0),
    "kd_max": (0.0, 100.0),
    "tau_ff_max_nm": (0.01, 10.0),
}


def check_range(name: str, value: Any, lo: float, hi: float) -> str | None:
    """Why ``value`` is not a finite number in [lo, hi] (NaN compares false with everything, so
    a NaN limit would silently disable its trip), or None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"{name} = {value!r} is not a number"
    if not math.isfinite(value):
        return f"{name} = {value!r} is not finite"
    if not lo <= value <= hi:
        return f"{name} = {value!r} outside [{lo:g}, {hi:g}]"
    return None


def check_command_limits(lim: dict[str, Any]) -> str | None:
    """Why a robot's command limits (keys of :class:`CommandLimits`) are unusable, or None."""
    for k, (lo, hi) in COMMAND_LIMIT_RANGES.items():
        if k in lim:
            why = check_range(k, lim[k], lo, hi)
            if why:
                return why
    if "q_min_rad" in lim and "q_max_rad" in lim and not lim["q_min_rad"] < lim["q_max_rad"]:
        return f"q_min_rad {lim['q_min_rad']!r} must be below q_max_rad {lim['q_max_rad']!r}"
    return None


def check_safety_limits(s: dict[str, Any]) -> str | None:
    """Why a robot's safety settings (``watchdog_s``, ``off_after_s``, ``tilt_limit_rad``) are
    unusable, or None. Missing keys are not judged."""
    for k, (lo, hi) in SAFETY_LIMIT_RANGES.items():
        if k in s:
            why = check_range(k, s[k], lo, hi)
            if why:
                return why
    if "watchdog_s" in s and "off_after_s" in s and not s["off_after_s"] > s["watchdog_s"]:
        return f"off_after_s {s['off_after_s']!r} must be longer than watchdog_s {s['watchdog_s']!r}"
    return None


def check_robot_meta(meta: dict[str, Any]) -> str | None:
    """The host's check of a robot's META: its reported safety and command limits."""
    s = meta.get("safety")
    why = check_safety_limits(s) if isinstance(s, dict) else None
    if why is None:
        cl = meta.get("command_limits")
        why = check_command_limits(cl) if isinstance(cl, dict) else None
    return why


@dataclasses.dataclass
class CommandLimits:
    """What a robot accepts in a COMMAND (a joint outside them rejects the whole packet).
    The constructor refuses a non-finite or out-of-range limit (:data:`COMMAND_LIMIT_RANGES`)."""

    q_min_rad: float = -0.6
    q_max_rad: float = 3.7
    dq_max_radps: float = 100.0
    kp_max: float = 50.0       # [N*m/rad]
    kd_max: float = 2.0        # [N*m*s/rad]
    tau_ff_max_nm: float = 3.5

    def __post_init__(self) -> None:
        why = check_command_limits(dataclasses.asdict(self))
        if why:
            raise ValueError(why)


def validate_command(cmd: Command, lim: CommandLimits) -> str | None:
    """Why the robot must reject ``cmd`` (a NaN, an unknown mode, a value out of range), or
    None if it is acceptable. Pure; the robot counts rejections as ``invalid``."""
    for k, j in enumerate(cmd.joints):
        vals = (j.q_des, j.dq_des, j.kp, j.kd, j.tau_ff)
        if not all(math.isfinite(v) for v in vals):
            return f"joint {k}: non-finite value"
        if j.mode not in (0, 1, 2):
            return f"joint {k}: unknown mode {j.mode}"
        if j.mode != JointMode.SERVO:
            continue
        if j.kp < 0.0 or j.kp > lim.kp_max:
            return f"joint {k}: kp {j.kp:g} outside [0, {lim.kp_max:g}]"
        if j.kd < 0.0 or j.kd > lim.kd_max:
            return f"joint {k}: kd {j.kd:g} outside [0, {lim.kd_max:g}]"
        if abs(j.tau_ff) > lim.tau_ff_max_nm:
            return f"joint {k}: |tau_ff| {abs(j.tau_ff):g} > {lim.tau_ff_max_nm:g} N*m"
        if j.kp > 0.0 and not (lim.q_min_rad <= j.q_des <= lim.q_max_rad):
            return f"joint {k}: q_des {j.q_des:g} outside [{lim.q_min_rad:g}, {lim.q_max_rad:g}] rad"
        if abs(j.dq_des) > lim.dq_max_radps:
            return f"joint {k}: |dq_des| {abs(j.dq_des):g} > {lim.dq_max_radps:g} rad/s"
    return None


@dataclasses.dataclass
class RobotState:
    """A STATE payload. Joint arrays in motor order; see the module docstring for units."""

    robot_t_ns: int = 0
    last_cmd_seq: int = 0
    last_cmd_t_ns: int = 0
    safety: int = Safety.OFF
    fault_bits: int = 0
    meta_id: int = 0
    cmd_received: int = 0
    cmd_lost: int = 0
    cmd_bad_crc: int = 0
    cmd_rejected: int = 0
    cmd_invalid: int = 0
    cmd_ignored: int = 0
    watchdog_trips: int = 0
    q: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_JOINTS)
    dq: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_JOINTS)
    tau_est: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_JOINTS)
    current: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_JOINTS)
    temperature: list[float] = dataclasses.field(default_factory=lambda: [25.0] * N_JOINTS)
    joint_fault: list[int] = dataclasses.field(default_factory=lambda: [0] * N_JOINTS)
    rpy: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 3)
    gyro: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 3)
    acc: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 3)
    battery_v: float = 16.0
    contact_bits: int = 0
    est_pos: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 3)
    est_vel: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 3)
    toe_pos: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 12)
    est_flags: int = 0


def pack_state(s: RobotState) -> bytes:
    out = [STATE_HEAD.pack(s.robot_t_ns, s.last_cmd_seq, s.last_cmd_t_ns, int(s.safety), int(s.fault_bits),
                           s.meta_id, s.cmd_received, s.cmd_lost, s.cmd_bad_crc, s.cmd_rejected,
                           s.cmd_invalid, s.cmd_ignored, s.watchdog_trips & 0xFFFF)]
    for k in range(N_JOINTS):
        out.append(JOINT_STATE.pack(s.q[k], s.dq[k], s.tau_est[k], s.current[k], s.temperature[k],
                                    s.joint_fault[k]))
    out.append(STATE_TAIL.pack(*s.rpy, *s.gyro, *s.acc, s.battery_v, s.contact_bits, *s.est_pos,
                               *s.est_vel, *s.toe_pos, s.est_flags))
    return b"".join(out)


def unpack_state(payload: bytes, into: RobotState | None = None) -> RobotState:
    """Decode a STATE payload (into ``into`` if given, to avoid allocation in the loop)."""
    s = into if into is not None else RobotState()
    (s.robot_t_ns, s.last_cmd_seq, s.last_cmd_t_ns, s.safety, s.fault_bits, s.meta_id, s.cmd_received,
     s.cmd_lost, s.cmd_bad_crc, s.cmd_rejected, s.cmd_invalid, s.cmd_ignored,
     s.watchdog_trips) = STATE_HEAD.unpack_from(payload)
    off = STATE_HEAD.size
    for k in range(N_JOINTS):
        (s.q[k], s.dq[k], s.tau_est[k], s.current[k], s.temperature[k],
         s.joint_fault[k]) = JOINT_STATE.unpack_from(payload, off)
        off += JOINT_STATE.size
    v = STATE_TAIL.unpack_from(payload, off)
    s.rpy[:] = v[0:3]
    s.gyro[:] = v[3:6]
    s.acc[:] = v[6:9]
    s.battery_v = v[9]
    s.contact_bits = v[10]
    s.est_pos[:] = v[11:14]
    s.est_vel[:] = v[14:17]
    s.toe_pos[:] = v[17:29]
    s.est_flags = v[29]
    return s


@dataclasses.dataclass
class SimTruth:
    """The emulator's contact truth (MOCAP extension; a real robot has none of it)."""

    com: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 6)  # x y z xd yd zd
    toe_pos: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 12)
    tip_ground_bits: int = 0
    tip_object_bits: int = 0
    tip_ground_fn: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_LEGS)
    tip_object_fn: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_LEGS)
    ground_links: int = 0
    object_links: int = 0


@dataclasses.dataclass
class Mocap:
    """A MOCAP payload: capture time, body and object pose (position, quaternion x y z w) and
    twist (world linear [m/s] and angular [rad/s] velocity), and optionally :class:`SimTruth`."""

    capture_t_ns: int = 0
    flags: int = 0
    body: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 13)
    obj: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 13)
    sim: SimTruth | None = None


def pack_mocap(m: Mocap) -> bytes:
    flags = m.flags | (MOCAP_SIM_TRUTH if m.sim is not None else 0)
    out = [MOCAP_HEAD.pack(m.capture_t_ns, flags), MOCAP_BODY.pack(*m.body), MOCAP_BODY.pack(*m.obj)]
    if m.sim is not None:
        s = m.sim
        out.append(MOCAP_SIM.pack(*s.com, *s.toe_pos, s.tip_ground_bits, s.tip_object_bits,
                                  *s.tip_ground_fn, *s.tip_object_fn, s.ground_links & 0xFFFFFFFF,
                                  s.object_links & 0xFFFFFFFF))
    return b"".join(out)


def unpack_mocap(payload: bytes) -> Mocap:
    t, flags = MOCAP_HEAD.unpack_from(payload)
    need = MOCAP_HEAD.size + 2 * MOCAP_BODY.size + (MOCAP_SIM.size if flags & MOCAP_SIM_TRUTH else 0)
    if len(payload) < need:
        raise BadLength(f"MOCAP payload {len(payload)} bytes, needs {need}")
    off = MOCAP_HEAD.size
    m = Mocap(t, flags, list(MOCAP_BODY.unpack_from(payload, off)),
              list(MOCAP_BODY.unpack_from(payload, off + MOCAP_BODY.size)))
    if flags & MOCAP_SIM_TRUTH:
        v = MOCAP_SIM.unpack_from(payload, off + 2 * MOCAP_BODY.size)
        m.sim = SimTruth(list(v[0:6]), list(v[6:18]), v[18], v[19], list(v[20:24]), list(v[24:28]), v[28], v[29])
    return m


def pack_json(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()


def unpack_json(payload: bytes) -> Any:
    try:
        return json.loads(payload.decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProtocolError(f"bad JSON payload: {exc}") from None


def pack_ack(request_type: int, request_seq: int, status: int, text: str = "") -> bytes:
    return ACK.pack(int(request_type), request_seq & 0xFFFFFFFF, status) + text.encode()[:1000]


def unpack_ack(payload: bytes) -> tuple[int, int, int, str]:
    rt, rs, st = ACK.unpack_from(payload)
    return rt, rs, st, payload[ACK.size:].decode(errors="replace")


# -- attitude helpers (pure math; no pybullet on the host) -----------------------------
def quat_from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of the extrinsic X-Y-Z (roll, pitch about +y, yaw) rotation,
    the convention of pybullet's getQuaternionFromEuler."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def rpy_from_quat(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """Inverse of :func:`quat_from_rpy` (pybullet's getEulerFromQuaternion)."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    s = 2 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    """Row-major 3x3 body-to-world rotation R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr)


def rotate(r: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """R v for a row-major 3x3 R."""
    return (r[0] * v[0] + r[1] * v[1] + r[2] * v[2], r[3] * v[0] + r[4] * v[1] + r[5] * v[2],
            r[6] * v[0] + r[7] * v[1] + r[8] * v[2])


def rotate_t(r: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """R^T v (world -> body) for a row-major 3x3 R."""
    return (r[0] * v[0] + r[3] * v[1] + r[6] * v[2], r[1] * v[0] + r[4] * v[1] + r[7] * v[2],
            r[2] * v[0] + r[5] * v[1] + r[8] * v[2])


# -- link statistics -----------------------------------------------------------------------
class LossWindow:
    """Fraction of the last ``window`` sequence numbers (up to the newest seen) that never
    arrived. A packet that arrives late (reordered) is dropped by the receiver but was not
    lost: it is marked arrived. O(gap) per packet."""

    def __init__(self, window: int = 250) -> None:
        self.window = window
        self._got = bytearray(window)  # slot seq % window: 1 arrived
        self._newest: int | None = None
        self._filled = 0
        self._arrived = 0

    def add(self, seq: int) -> None:
        """Sequence number ``seq`` arrived (in order or late)."""
        w = self.window
        if self._newest is None:
            self._newest = seq
            self._got[seq % w] = 1
            self._filled = self._arrived = 1
            return
        d = (seq - self._newest) & 0xFFFFFFFF
        if d == 0:
            return
        if d < 0x80000000:  # newer: the skipped numbers are missing until they show up
            for k in range(1, min(d, w) + 1):
                slot = ((self._newest + k) & 0xFFFFFFFF) % w
                if self._filled >= w:
                    self._arrived -= self._got[slot]
                else:
                    self._filled += 1
                self._got[slot] = 0
            self._newest = seq
            self._got[seq % w] = 1
            self._arrived += 1
            return
        behind = 0x100000000 - d
        if behind < min(self._filled, w) and not self._got[seq % w]:
            self._got[seq % w] = 1
            self._arrived += 1

    @property
    def fraction(self) -> float:
        return 1.0 - self._arrived / self._filled if self._filled else 0.0

    @property
    def full(self) -> bool:
        return self._filled >= self.window


# -- RESET_SCENE (emulator only) -------------------------------------------------------
def scene_to_json(scene: Any) -> dict[str, Any]:
    """A :class:`robots.backend.Scene` as plain JSON data (objects as their full spec)."""
    out = {k: getattr(scene, k) for k in ("ground_friction", "start_x_m", "start_pitch_rad", "start_yaw_rad",
                                          "start_extension_m", "start_leg_angle_rad", "noise_seed")}
    out["objects"] = [{"spec": so.spec.to_dict(), "x_m": so.x_m, "y_m": so.y_m, "yaw_rad": so.yaw_rad,
                       "mass_scale": so.mass_scale, "lateral_friction": so.lateral_friction}
                      for so in scene.objects]
    return out


def scene_from_json(data: dict[str, Any]) -> Any:
    """Inverse of :func:`scene_to_json` (the spec's parameters were validated by the host)."""
    from pathlib import Path

    from objects.model import ObjectSpec
    from robots.backend import Scene, SceneObject

    objs = []
    for o in data.get("objects", []):
        s = o["spec"]
        spec = ObjectSpec(s["kind"], s["name"], s["params"], Path(s["source"]) if s.get("source") else None)
        objs.append(SceneObject(spec, float(o["x_m"]), float(o["y_m"]), float(o["yaw_rad"]),
                                float(o["mass_scale"]), o["lateral_friction"]))
    keys = ("ground_friction", "start_x_m", "start_pitch_rad", "start_yaw_rad", "start_extension_m",
            "start_leg_angle_rad")
    scene = Scene(**{k: float(data[k]) for k in keys if k in data}, objects=objs)
    scene.noise_seed = int(data.get("noise_seed", 0))
    return scene
