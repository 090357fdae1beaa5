"""A robot emulator: the robot side of pedictl's link (docs/hardware-protocol.md) over pybullet.

It plays the part a lab's robot-side bridge plays on a real Minitaur: a UDP server that streams
STATE at 1 kHz on absolute deadlines, applies the host's COMMANDs through the robot's safety
rules, and sends a motion-capture stream from a second socket. The world is a
:class:`robots.minitaur.pybullet_backend.PybulletBackend`, used by composition (reset, read,
apply, step), so the physics is exactly the stepped backend's.

Robot-side safety (the rules a bridge must implement, see the protocol document):

* no torque until ARM; ARM holds the measured posture, servo torque is ramped in over
  ``arm_ramp_s`` from what the motors gave before (no torque jump);
* COMMANDs with a NaN or out-of-range value are rejected whole; torques clamped to 3.5 N*m;
* tilt (|roll| or |pitch| >= ``tilt_limit_rad``) or a joint outside its range: damping, then
  motors off, latched until a new session;
* watchdog: no valid command for ``watchdog_s`` (20 ms) -> damping (ARM may re-arm); none for
  ``off_after_s`` (200 ms) -> motors off, latched until a new session (HELLO).

Lockstep (``lockstep=True``, ``pedictl emulate-robot --lockstep``): robot time is a tick count,
not the wall clock. Each COMMAND of the session's host that reaches the socket runs exactly one
tick (the command enters the emulated link at that tick), a STEP request runs N ticks, and
after each tick a TICK marker tells the host that everything the tick sent is on the wire.
Latency, jitter, bursts, the watchdog, the off time, the disarm time and the host-silence idle
time are all counted in ticks (1 ms each, rounded), so a fault fires on the same tick however
busy the machine is. The link faults apply to the 1 kHz streams (COMMAND up; STATE, META and
MOCAP down); control requests and their replies are handled when they arrive, unfaulted, and the
fault RNG is reseeded at each new session, so a trial's faults are a function of the seed.

Injected faults (each a command-line option of ``pedictl emulate-robot``, recorded in the META
stream and changeable at run time by the emulator-only SET_FAULTS message): one-way latency
and jitter, loss, bursts (outages), corruption (both directions), sensor noise, model mismatch
(ground friction, robot mass scale, motor strength, object mass scale, IMU pitch bias),
motion-capture latency and noise. The sensor noise, the bias and the mass and motor mismatch are
the world's (:mod:`robots.mismatch`, the pybullet backend's ``Scene.mismatch``): the same physics
as ``pedictl run --set motor_strength=...`` on pybullet, the noise drawn from the scene's noise
seed (sent by the host with RESET_SCENE). Emulator-only: RESET_SCENE rebuilds the world (a real robot is placed by the
operator); the world is then held at its reset pose until the first servo command after ARM.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import os
import random
import select
import socket
import time
from typing import Any, Callable

from robots import mismatch as MM
from robots.minitaur import constants as C
from robots.minitaur import motor as M
from robots.minitaur import protocol as P
from robots.minitaur.protocol import Fault, JointMode, MsgType, Safety

DT_S = 0.001


@dataclasses.dataclass
class FaultConfig:
    """Injected link faults, sensor noise and model mismatch. Times in ms unless named _s."""

    latency_ms: float = 0.0          # one-way delay, each direction
    jitter_ms: float = 0.0           # + uniform [0, jitter] per packet (reorders when > 1 ms)
    loss: float = 0.0                # drop probability per packet, each direction
    corrupt: float = 0.0             # probability a packet gets one byte flipped, each direction
    bursts: list[list[float]] = dataclasses.field(default_factory=list)  # [start s after ARM, ms]
    noise_joint_rad: float = 0.0     # encoder noise sd
    noise_joint_radps: float = 0.0
    noise_imu_rad: float = 0.0       # attitude noise sd
    noise_gyro_radps: float = 0.0
    noise_est_m: float = 0.0         # state-estimate position / velocity noise sd
    noise_est_mps: float = 0.0
    imu_pitch_bias_rad: float = 0.0  # constant offset of the IMU's pitch (nose-up positive) [rad]
    mocap_latency_ms: float = 0.0
    mocap_noise_m: float = 0.0
    mocap_noise_rad: float = 0.0
    mocap_hz: float = 1000.0
    ground_friction: float | None = None   # replaces the scene's toe-ground friction
    # Model mismatch, applied by the world's backend (robots.mismatch, the same physics as
    # pybullet's Scene.mismatch): sensor noise above, and these three.
    mass_scale: float = 1.0                # robot link masses and inertias
    motor_strength: float = 1.0            # motor torque scale (saturation included)
    object_mass_scale: float = 1.0

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Raise ValueError with a one-line reason for a value out of range."""
        for name in ("latency_ms", "jitter_ms", "mocap_latency_ms", "noise_joint_rad", "noise_joint_radps",
                     "noise_imu_rad", "noise_gyro_radps", "noise_est_m", "noise_est_mps", "mocap_noise_m",
                     "mocap_noise_rad"):
            v = getattr(self, name)
            if not (0.0 <= v < 10_000.0):
                raise ValueError(f"{name} = {v!r} must be in [0, 10000)")
        for name in ("loss", "corrupt"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1.0):
                raise ValueError(f"{name} = {v!r} must be a probability in [0, 1]")
        for name in ("mass_scale", "motor_strength", "object_mass_scale"):
            v = getattr(self, name)
            if not (0.1 <= v <= 10.0):
                raise ValueError(f"{name} = {v!r} must be in [0.1, 10]")
        if not (math.isfinite(self.imu_pitch_bias_rad) and abs(self.imu_pitch_bias_rad) <= 1.0):
            raise ValueError(f"imu_pitch_bias_rad = {self.imu_pitch_bias_rad!r} must be in [-1, 1]")
        if self.ground_friction is not None and not (0.01 <= self.ground_friction <= 5.0):
            raise ValueError(f"ground_friction = {self.ground_friction!r} must be in [0.01, 5]")
        if not (1.0 <= self.mocap_hz <= 1000.0):
            raise ValueError(f"mocap_hz = {self.mocap_hz!r} must be in [1, 1000]")
        for b in self.bursts:
            ok = len(b) == 2 and all(isinstance(v, (int, float)) and math.isfinite(v) for v in b)
            if not ok or not (0.0 <= b[0] < 1e6 and 0.0 < b[1] <= 1e7):
                raise ValueError(f"burst {b!r} must be [start s in [0, 1e6), duration ms in (0, 1e7]]")


@dataclasses.dataclass
class SafetyConfig:
    """The robot's own safety rules (times [s], angles [rad], gains in SI)."""

    watchdog_s: float = 0.020
    off_after_s: float = 0.200
    tilt_limit_rad: float = 0.5
    disarm_damp_s: float = 0.1
    arm_ramp_s: float = 0.02
    damp_kd: float = 0.1           # [N*m*s/rad]
    hold_kp: float = 0.0           # ARMED before the first servo command: hold the measured q
    hold_kd: float = 0.05
    idle_s: float = 2.0            # no packet from the host: stop streaming and stepping
    limits: P.CommandLimits = dataclasses.field(default_factory=P.CommandLimits)

    _RANGES = {"disarm_damp_s": (0.0, 10.0), "arm_ramp_s": (0.0, 1.0), "damp_kd": (0.0, 2.0),
               "hold_kp": (0.0, 50.0), "hold_kd": (0.0, 2.0), "idle_s": (0.01, 3600.0)}

    def __post_init__(self) -> None:
        """Refuse a limit that would disable its own trip (NaN compares false with everything)
        or lies outside :data:`protocol.SAFETY_LIMIT_RANGES`: ValueError, one line."""
        why = P.check_safety_limits(dataclasses.asdict(self))
        for k, (lo, hi) in self._RANGES.items():
            why = why or P.check_range(k, getattr(self, k), lo, hi)
        if why is None and isinstance(self.limits, P.CommandLimits):
            why = P.check_command_limits(dataclasses.asdict(self.limits))
        elif why is None:
            why = f"limits = {self.limits!r} is not CommandLimits"
        if why:
            raise ValueError(why)


class _Link:
    """One direction of the emulated network: delay, jitter, loss, outages, corruption."""

    def __init__(self, emu: "RobotEmulator", name: str) -> None:
        self.emu, self.name = emu, name
        self.queue: list[tuple[float, int, bytes, Any, bool]] = []
        self.n = 0
        self.dropped = self.corrupted = self.burst_dropped = 0

    def push(self, now: float, data: bytes, meta: Any) -> None:
        f, rnd = self.emu.faults, self.emu.rng
        if self.emu.in_burst(now):
            self.burst_dropped += 1
            return
        if f.loss and rnd.random() < f.loss:
            self.dropped += 1
            return
        bad = False
        if f.corrupt and rnd.random() < f.corrupt:
            b = bytearray(data)
            b[rnd.randrange(len(b))] ^= 1 << rnd.randrange(8)
            data = bytes(b)
            self.corrupted += 1
            bad = True
        delay = self.emu.ms_span(f.latency_ms + (rnd.random() * f.jitter_ms if f.jitter_ms else 0.0))
        self.n += 1
        heapq.heappush(self.queue, (now + delay, self.n, data, meta, bad))

    def due(self, now: float) -> list[tuple[bytes, Any, bool]]:
        """The packets due by ``now``: (data, meta, corrupted on the way)."""
        out = []
        q = self.queue
        while q and q[0][0] <= now:
            _, _, data, meta, bad = heapq.heappop(q)
            out.append((data, meta, bad))
        return out

    def next_time(self) -> float:
        return self.queue[0][0] if self.queue else math.inf


class RobotEmulator:
    """The emulated robot. ``serve(stop)`` runs the 1 kHz loop until ``stop()`` is true.

    Its clock, ``now`` in every method: the wall clock [s] in real time; in lockstep the robot
    tick number (an int, 1 ms of robot time each). Durations go through :meth:`span` and
    :meth:`ms_span`, which give them in the clock's unit (whole ticks in lockstep)."""

    def __init__(self, port: int = 0, host: str = "127.0.0.1", faults: FaultConfig | None = None,
                 safety: SafetyConfig | None = None, seed: int = 0,
                 backend_factory: Callable[[], Any] | None = None, log: Callable[[str], None] | None = None,
                 rate_hz: float = 1000.0, lockstep: bool = False) -> None:
        """``rate_hz``: ticks per wall-clock second, each 1 ms of robot time (1000: real time;
        lower runs the world slower than real time where the machine cannot step it at 1 kHz).
        ``lockstep``: ticks are driven by the host's COMMANDs and STEP requests, not the wall
        clock (``rate_hz`` must then be 1000)."""
        if not (10.0 <= rate_hz <= 1000.0):
            raise ValueError(f"rate_hz = {rate_hz!r} must be in [10, 1000]")
        if lockstep and rate_hz != 1000.0:
            raise ValueError("rate_hz has no meaning in lockstep (ticks follow the host's commands)")
        self.lockstep = lockstep
        self.tick_n = 0  # ticks run (lockstep: the clock itself)
        self.rate_hz = rate_hz
        self.period_s = 1.0 / rate_hz
        self._tick_span = 1 if lockstep else self.period_s
        self.faults = faults or FaultConfig()
        self.faults.check()
        self.safety_cfg = safety or SafetyConfig()
        self._session_rng = random.Random(seed)  # session IDs (never reused within a run)
        self.rng = random.Random(seed)  # faults and sensor noise (reseeded per session in lockstep)
        self.seed = seed
        self.log = log or (lambda msg: None)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.port = self.sock.getsockname()[1]
        self.mocap_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.mocap_sock.bind((host, 0))
        self.mocap_sock.setblocking(False)
        if backend_factory is None:
            from robots.minitaur.pybullet_backend import PybulletBackend

            backend_factory = PybulletBackend
        self.pb = backend_factory()
        from robots.backend import Scene

        self.scene = Scene()
        self._reset_world(self.scene)
        self.uplink = _Link(self, "host->robot")
        self.downlink = _Link(self, "robot->host")
        self.mocap_q: list[tuple[float, int, bytes]] = []
        self._mocap_n = 0
        self.host_addr: tuple[str, int] | None = None
        self.session = 0
        self.counters = {k: 0 for k in ("cmd_received", "cmd_lost", "cmd_bad_crc", "cmd_rejected", "cmd_invalid",
                                        "cmd_ignored", "watchdog_trips", "bad_version", "wrong_session", "stale",
                                        "duplicate", "reordered", "bad_magic", "malformed", "ticks", "late_ticks",
                                        "slips", "state_sent", "mocap_sent")}
        self.events: list[tuple[float, str, str]] = []
        self._session_base: dict[str, int] = dict(self.counters)
        self.invalid_reasons: list[str] = []
        self._new_session_state()
        self.meta_id = 0
        self._meta_json: dict[str, Any] = {}
        self._update_meta()
        self._seq_out = 0
        self._state_seq = 0
        self._mocap_seq = 0
        self._next_meta = 0.0
        self._meta_repeat = 0
        self._last_host_rx = -math.inf
        self._next_mocap = 0.0
        self._late_us: list[float] = []
        self._t0 = 0 if lockstep else time.monotonic()
        self._wire_state_seq = 0  # newest STATE of this session sent uncorrupted (lockstep marker)
        self._state = P.RobotState()
        self._prev_vel = (0.0, 0.0, 0.0)
        self._reset_pending: tuple[int, Any] | None = None
        self._burst_until = -math.inf
        self._temp = [25.0] * 8

    # -- the clock ------------------------------------------------------------------------------
    def span(self, seconds: float) -> float:
        """A duration [s] in the clock's unit: seconds, or in lockstep whole ticks (rounded)."""
        return math.floor(seconds * 1000.0 + 0.5) if self.lockstep else seconds

    def ms_span(self, ms: float) -> float:
        """A duration [ms] in the clock's unit."""
        return math.floor(ms + 0.5) if self.lockstep else ms * 1e-3

    def seconds(self, span: float) -> float:
        """A span of the clock [its unit] in seconds (of robot time in lockstep)."""
        return span * DT_S if self.lockstep else span

    # -- session and safety state ----------------------------------------------------------
    def _new_session_state(self) -> None:
        self.safety = Safety.OFF
        self.fault_bits = 0
        self.latched = False
        self.last_cmd_seq: int | None = None
        self.last_cmd_t_ns = 0
        self.cmd: P.Command | None = None
        self.last_cmd_time = -math.inf
        self.last_valid_rx = -math.inf  # any valid command, applied or not (the off rule)
        self.last_ack: bytes | None = None
        self.damp_since = -math.inf
        self.damp_reason = ""
        self.arm_time = -math.inf
        self.arm_from_damp = False
        self.q_arm = [0.0] * 8
        self.last_ctl_seq: int | None = None  # ARM / DISARM / RESET_SCENE sequence (dedupe retries)
        self.frozen = True
        self._wire_state_seq = 0

    def _event(self, now: float, name: str, detail: str = "") -> None:
        # (time [s] since start: robot time in lockstep, name, detail, robot tick)
        self.events.append((self.seconds(now - self._t0), name, detail, now if self.lockstep else self.tick_n))
        if name in ("damp", "off", "off latched"):
            # The host learns why from META, sent at once (before this tick's STATE).
            self._meta_json["last_safety_event"] = f"{name}: {detail}" if detail else name
            self._send(now, MsgType.META, P.pack_json(self._meta_json))
            self._meta_repeat = 5
        if len(self.events) > 200:
            del self.events[:100]
        self.log(f"{name} {detail}".strip())

    def _damp(self, now: float, reason: str, bit: int) -> None:
        if self.safety != Safety.DAMP:
            self.damp_since = now
        self.safety = Safety.DAMP
        self.fault_bits |= bit
        self.damp_reason = reason
        self._event(now, "damp", reason)

    def _motors_off(self, now: float, latch: bool, reason: str) -> None:
        self.safety = Safety.OFF
        if latch:
            self.latched = True
            self.fault_bits |= Fault.LATCHED
        self._event(now, "off" + (" latched" if latch else ""), reason)

    def in_burst(self, now: float) -> bool:
        if now < self._burst_until:
            return True
        if self.arm_time == -math.inf or not self.faults.bursts:
            return False
        t = now - self.arm_time
        return any(self.span(s) <= t < self.span(s) + self.ms_span(ms) for s, ms in self.faults.bursts)

    # -- world --------------------------------------------------------------------------
    def _reset_world(self, scene: Any) -> None:
        # The emulator's mismatch settings are the scene's model mismatch (robots.mismatch): the
        # backend scales the robot's and the objects' masses and the motors, and adds the noise.
        f = self.faults
        self.pb.reset(dataclasses.replace(scene, mismatch=MM.from_faults(f)))
        if f.ground_friction is not None:
            self.pb.set_ground_friction(f.ground_friction)
        self.obs = self.pb.read()
        self.truth = self.pb.truth()
        self.robot_t_ns = 0
        self.frozen = True

    def _update_meta(self) -> None:
        self.meta_id += 1
        s = self.safety_cfg
        self._meta_json = {
            "meta_id": self.meta_id,
            "robot": "pedictl robot emulator (pybullet world)",
            "emulator": True,
            "control_hz": 1000,
            "stream_hz": self.rate_hz,
            "realtime": self.rate_hz == 1000.0 and not self.lockstep,
            "lockstep": self.lockstep,
            "faults": dataclasses.asdict(self.faults),
            "safety": {k: v for k, v in dataclasses.asdict(s).items() if k != "limits"},
            "command_limits": dataclasses.asdict(s.limits),
            "engine": self.pb.engine_info(),
            "contact_link_bits": {str(k): v for k, v in self.pb.link_names().items()},
            "seed": self.seed,
        }

    # -- sending --------------------------------------------------------------------------
    def _send(self, now: float, mtype: int, payload: bytes) -> None:
        if self.host_addr is None:
            return
        # Each stream numbers its own packets: STATE apart from META / ACK (loss is per stream).
        if mtype == MsgType.STATE:
            self._state_seq += 1
            seq = self._state_seq
        else:
            self._seq_out += 1
            seq = self._seq_out
        pkt = P.encode(mtype, self.session, seq, time.monotonic_ns(), payload)
        self.downlink.push(now, pkt, (self.host_addr, self.session, seq if mtype == MsgType.STATE else 0))

    def _reply(self, addr: tuple[str, int], mtype: int, payload: bytes, session: int | None = None) -> None:
        """Direct reply (tooling, HELLO_ACK): through the link model only for the host."""
        self._seq_out += 1
        pkt = P.encode(mtype, self.session if session is None else session, self._seq_out, time.monotonic_ns(),
                       payload)
        try:
            self.sock.sendto(pkt, addr)
        except OSError:
            pass

    def _flush(self, now: float) -> None:
        for data, (addr, session, state_seq), bad in self.downlink.due(now):
            try:
                self.sock.sendto(data, addr)
            except OSError:
                continue
            if state_seq and not bad and session == self.session:
                self._wire_state_seq = state_seq
        q = self.mocap_q
        while q and q[0][0] <= now:
            _, _, data = heapq.heappop(q)
            if self.host_addr is not None:
                try:
                    self.mocap_sock.sendto(data, self.host_addr)
                    self.counters["mocap_sent"] += 1
                except OSError:
                    pass

    # -- receiving --------------------------------------------------------------------------
    def _receive(self, now: float) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(P.MAX_PACKET_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            # Tooling packets (monitor, fault changes) bypass the emulated network.
            if len(data) >= P.HEADER.size and data[3] >= 0x80:
                self._handle(now, data, addr)
            else:
                self.uplink.push(now, data, addr)
        self._deliver(now)

    def _deliver(self, now: float) -> None:
        """Act on the host packets the emulated uplink delivers by ``now``."""
        for data, addr, _ in self.uplink.due(now):
            self._handle(now, data, addr)

    def _handle(self, now: float, data: bytes, addr: tuple[str, int]) -> None:
        c = self.counters
        try:
            pkt = P.decode(data)
        except P.BadCRC:
            c["cmd_bad_crc"] += 1
            return
        except P.ProtocolError as exc:
            c[exc.kind] = c.get(exc.kind, 0) + 1
            c["cmd_rejected"] += 1
            return
        t = pkt.type
        if t == MsgType.MONITOR:
            self._reply(addr, MsgType.MONITOR_REPLY, P.pack_json(self.status(now)), session=0)
            return
        if t == MsgType.SET_FAULTS:
            self._set_faults(now, pkt, addr)
            return
        if t == MsgType.STEP:
            self._step_request(pkt, addr)
            return
        if t >= 0x80:  # robot -> host / tooling replies are not requests
            c["malformed"] += 1
            return
        if t == MsgType.HELLO:
            self._hello(now, pkt, addr)
            return
        if pkt.session != self.session or self.session == 0:
            c["wrong_session"] += 1
            c["cmd_rejected"] += 1
            return
        self._last_host_rx = now
        if t == MsgType.COMMAND:
            self._command(now, pkt)
        elif t in (MsgType.ARM, MsgType.DISARM, MsgType.RESET_SCENE):
            self._control_request(now, pkt, addr)

    def _hello(self, now: float, pkt: P.Packet, addr: tuple[str, int]) -> None:
        (nonce, _flags) = P.HELLO.unpack_from(pkt.payload)
        if self.host_addr == addr and getattr(self, "_hello_nonce", None) == nonce and self.session:
            session = self.session  # a retried HELLO: the same grant again
        else:
            session = self._session_rng.randrange(1, 1 << 32)
            if self.safety != Safety.OFF:
                self._event(now, "session replaced while motors on", "")
            self.session = session
            self._hello_nonce = nonce
            self.host_addr = addr
            self._new_session_state()
            self._session_base = dict(self.counters)
            self._meta_json.pop("last_safety_event", None)
            self._seq_out = 0
            self._state_seq = 0
            self._next_meta = now + self.span(1.0)  # META: the 5 repeats now, then each second
            if self.lockstep:  # a trial's faults and noise are a function of the seed alone
                self.rng = random.Random(self.seed)
            self._event(now, "session", f"{session:08x} from {addr[0]}:{addr[1]}")
        self._last_host_rx = now
        caps = P.Capability.EMULATOR | P.Capability.SIM_TRUTH | (P.Capability.LOCKSTEP if self.lockstep else 0)
        self._reply(addr, MsgType.HELLO_ACK, P.HELLO_ACK.pack(nonce, session, int(caps), round(self.rate_hz)),
                    session=session)
        self._meta_repeat = 5

    def _command(self, now: float, pkt: P.Packet) -> None:
        c = self.counters
        verdict, gap = P.classify_seq(self.last_cmd_seq, pkt.seq)
        if verdict is not P.SeqVerdict.NEW:
            c[verdict.value] += 1
            c["cmd_rejected"] += 1
            if verdict is P.SeqVerdict.REORDERED and c["cmd_lost"] > self._session_base.get("cmd_lost", 0):
                c["cmd_lost"] -= 1  # late, so dropped, but not lost (if its gap was counted)
            return
        try:
            cmd = P.unpack_command(pkt.payload)
        except Exception:  # a short payload was caught by decode; be defensive anyway
            c["malformed"] += 1
            c["cmd_rejected"] += 1
            return
        why = P.validate_command(cmd, self.safety_cfg.limits)
        if why is not None:
            c["cmd_invalid"] += 1
            self.invalid_reasons = (self.invalid_reasons + [why])[-10:]
            return
        self.last_cmd_seq = pkt.seq
        c["cmd_lost"] += gap
        c["cmd_received"] += 1
        self.last_valid_rx = now
        if self.safety != Safety.ARMED:
            # Servo before arming (or after a trip) is ignored; a keep-alive it is not.
            if any(j.mode == JointMode.SERVO for j in cmd.joints):
                c["cmd_ignored"] += 1
            return
        if self.cmd is None:
            self._armed_ticks = 0  # the ramp starts at the first servo command, not at the ARM
        self.cmd = cmd
        self.last_cmd_t_ns = pkt.t_ns
        self.last_cmd_time = now
        if self.frozen:
            self.frozen = False
            self.fault_bits &= ~Fault.FROZEN

    def _control_request(self, now: float, pkt: P.Packet, addr: tuple[str, int]) -> None:
        verdict, _ = P.classify_seq(self.last_ctl_seq, pkt.seq)
        if verdict is not P.SeqVerdict.NEW and self.last_ctl_seq is not None:
            # A retry of a request already answered (its ACK was lost): answer it again.
            if verdict is P.SeqVerdict.DUPLICATE and self.last_ack is not None:
                self._reply(addr, MsgType.ACK, self.last_ack)
            return
        self.last_ctl_seq = pkt.seq
        t = pkt.type
        if t == MsgType.ARM:
            status, text = self._arm(now)
        elif t == MsgType.DISARM:
            if self.safety == Safety.ARMED:
                self._damp(now, "disarm requested", Fault.DISARMED)
            status, text = 0, "disarmed"
        else:
            status, text = self._reset_scene(now, pkt)
        self.last_ack = P.pack_ack(t, pkt.seq, status, text)
        self._reply(addr, MsgType.ACK, self.last_ack)

    def _arm(self, now: float) -> tuple[int, str]:
        if self.latched:
            return 1, "latched: motors off until a new session"
        if self.fault_bits & (Fault.TILT | Fault.JOINT_LIMIT | Fault.ESTOP):
            return 2, "fault present: " + self.damp_reason
        if self.safety == Safety.ARMED:
            return 0, "already armed"
        self.arm_from_damp = self.safety == Safety.DAMP
        self.safety = Safety.ARMED
        self.fault_bits &= ~(Fault.WATCHDOG_DAMP | Fault.DISARMED)
        self.arm_time = now
        self._armed_ticks = 0
        self.last_cmd_time = now
        self.cmd = None  # never resume a command from before the arm
        self.q_arm = list(self.obs.q)
        self._event(now, "armed", "from damping" if self.arm_from_damp else "")
        return 0, "armed"

    def _reset_scene(self, now: float, pkt: P.Packet) -> tuple[int, str]:
        if self.safety == Safety.ARMED:
            return 3, "refused: disarm before a scene reset"
        try:
            scene = P.scene_from_json(P.unpack_json(pkt.payload))
            self.scene = scene
            self._reset_world(scene)
        except Exception as exc:  # a bad scene must not kill the robot
            return 4, f"scene reset failed: {type(exc).__name__}: {exc}"
        self.safety = Safety.OFF
        self.fault_bits = Fault.FROZEN
        self.latched = False
        self.arm_time = -math.inf
        self._event(now, "scene reset", "")
        return 0, "scene reset (emulator only)"

    def _set_faults(self, now: float, pkt: P.Packet, addr: tuple[str, int]) -> None:
        try:
            req = P.unpack_json(pkt.payload)
            burst_ms = float(req.pop("burst_now_ms", 0.0))
            if not (math.isfinite(burst_ms) and 0.0 <= burst_ms <= 1e7):
                raise ValueError(f"burst_now_ms = {burst_ms!r} must be in [0, 1e7]")
            estop = bool(req.pop("estop_now", False))
            new = dataclasses.replace(self.faults, **req)
            new.check()
        except (TypeError, ValueError, P.ProtocolError) as exc:
            self._reply(addr, MsgType.ACK, P.pack_ack(pkt.type, pkt.seq, 5, str(exc)), session=0)
            return
        self.faults = new
        self.pb.set_mismatch(MM.from_faults(new))  # motor strength and noise now; masses at the next reset
        if burst_ms > 0:  # in lockstep: the next burst_ms ticks (now is the next tick's number)
            self._burst_until = now + self.ms_span(burst_ms)
            self._event(now, "burst", f"{burst_ms:g} ms")
        if estop and self.safety == Safety.ARMED:  # as if the operator hit the robot's e-stop
            self._damp(now, "e-stop pressed", Fault.ESTOP)
        self._update_meta()
        self._meta_repeat = 5
        self._reply(addr, MsgType.ACK, P.pack_ack(pkt.type, pkt.seq, 0, "faults set"), session=0)

    # -- one tick -----------------------------------------------------------------------------
    def _safety_checks(self, now: float) -> None:
        s, cfg = self.safety, self.safety_cfg
        if s == Safety.ARMED:
            tr = self.truth
            if abs(tr.roll) >= cfg.tilt_limit_rad or abs(tr.phi) >= cfg.tilt_limit_rad:
                self._damp(now, f"tilt trip (roll {tr.roll:+.2f}, pitch {tr.phi:+.2f} rad)", Fault.TILT)
            else:
                lim = cfg.limits
                for k, q in enumerate(self.obs.q):
                    if not (lim.q_min_rad <= q <= lim.q_max_rad):
                        self._damp(now, f"joint-limit trip: {C.MOTOR_NAMES[k]} at {q:+.2f} rad", Fault.JOINT_LIMIT)
                        break
            # Until the first servo command after ARM the robot holds its posture and allows a
            # round trip or two (ACK out, command back) up to off_after_s; then watchdog_s.
            limit = self.span(cfg.watchdog_s if self.cmd is not None else cfg.off_after_s)
            if self.safety == Safety.ARMED and now - self.last_cmd_time > limit:
                self.counters["watchdog_trips"] += 1
                gap_ms = self.seconds(now - self.last_cmd_time) * 1e3
                self._damp(now, f"watchdog: no valid command for {gap_ms:.1f} ms", Fault.WATCHDOG_DAMP)
        elif s == Safety.DAMP:
            silent = now - max(self.last_cmd_time, self.last_valid_rx)
            off_after = self.span(cfg.off_after_s)
            if self.fault_bits & Fault.WATCHDOG_DAMP and silent >= off_after:
                self.fault_bits |= Fault.WATCHDOG_OFF
                self._motors_off(now, True, f"watchdog: no valid command for {cfg.off_after_s * 1e3:.0f} ms")
            elif self.fault_bits & (Fault.TILT | Fault.JOINT_LIMIT | Fault.ESTOP) and now - self.damp_since >= off_after:
                self._motors_off(now, True, self.damp_reason)
            elif self.fault_bits & Fault.DISARMED and now - self.damp_since >= self.span(cfg.disarm_damp_s):
                self._motors_off(now, False, "disarm")

    def _torques(self, now: float) -> list[float]:
        cfg, o = self.safety_cfg, self.obs
        q, dq = o.q, o.qd
        if self.safety == Safety.OFF:
            return [0.0] * 8
        if self.safety == Safety.DAMP:
            return [-cfg.damp_kd * dq[k] for k in range(8)]
        tau = [0.0] * 8
        cmd = self.cmd
        for k in range(8):
            if cmd is None:
                tau[k] = cfg.hold_kp * (self.q_arm[k] - q[k]) - cfg.hold_kd * dq[k]
                continue
            j = cmd.joints[k]
            if j.mode == JointMode.SERVO:
                tau[k] = j.kp * (j.q_des - q[k]) + j.kd * (j.dq_des - dq[k]) + j.tau_ff
            elif j.mode == JointMode.DAMP:
                tau[k] = -cfg.damp_kd * dq[k]
        # The ramp counts robot ticks, not wall time: a late tick must not jump the torque.
        self._armed_ticks += 1
        ramp = self._armed_ticks * DT_S / cfg.arm_ramp_s if cfg.arm_ramp_s > 0 else 1.0
        if ramp < 1.0:
            base = [-cfg.damp_kd * dq[k] for k in range(8)] if self.arm_from_damp else [0.0] * 8
            tau = [base[k] + ramp * (tau[k] - base[k]) for k in range(8)]
        return tau

    def tick(self, now: float, read_socket: bool = True) -> None:
        """One 1 kHz tick: network in, sensors, safety, STATE out, torques, physics.
        ``read_socket`` False (lockstep): only the emulated uplink's due packets come in."""
        if read_socket:
            self._receive(now)
        else:
            self._deliver(now)
        if self.host_addr is None or now - self._last_host_rx > self.span(self.safety_cfg.idle_s):
            if self.safety != Safety.OFF:
                self._motors_off(now, True, "host silent: idle")
            self._flush(now)
            return
        self.counters["ticks"] += 1
        self._safety_checks(now)
        tau = self._torques(now)
        lim = C.MOTOR_MAX_TORQUE_NM
        # Clamped to the nominal cap; a motor strength scales what the shaft gives (the backend).
        out = [lim if t > lim else (-lim if t < -lim else t) for t in tau]
        applied = self.pb.apply(out)
        self._publish(now, applied)
        if not self.frozen:
            self.pb.step()
            self.robot_t_ns += 1_000_000
        self.obs = self.pb.read()
        self.truth = self.pb.truth()
        self._flush(now)

    def _publish(self, now: float, applied: Any) -> None:
        """STATE (and META every second, MOCAP at its rate) for the current sensor reading."""
        # The sensor noise is the backend's (robots.mismatch.SensorNoise, from the scene's noise
        # seed): self.obs already carries it; the truth does not.
        o, tr, f, s = self.obs, self.truth, self.faults, self._state
        s.robot_t_ns = self.robot_t_ns
        s.last_cmd_seq = self.last_cmd_seq or 0
        s.last_cmd_t_ns = self.last_cmd_t_ns
        s.safety = int(self.safety)
        s.fault_bits = int(self.fault_bits) | (Fault.FROZEN if self.frozen else 0)
        s.meta_id = self.meta_id
        c, b = self.counters, self._session_base  # STATE carries this session's counts
        (s.cmd_received, s.cmd_lost, s.cmd_bad_crc, s.cmd_rejected, s.cmd_invalid, s.cmd_ignored,
         s.watchdog_trips) = (c[k] - b.get(k, 0) for k in ("cmd_received", "cmd_lost", "cmd_bad_crc", "cmd_rejected",
                                                           "cmd_invalid", "cmd_ignored", "watchdog_trips"))
        for k in range(8):
            s.q[k] = o.q[k]
            s.dq[k] = o.qd[k]
            tau = applied[k]
            s.tau_est[k] = tau
            pwm = M.pwm_for_torque(tau, o.qd[k])
            cur = (pwm * C.MOTOR_VOLTAGE_V - C.MOTOR_TORQUE_CONSTANT_NM_PER_A * o.qd[k]) / C.MOTOR_RESISTANCE_OHM
            cur = max(-60.0, min(60.0, cur))
            s.current[k] = cur
            # First-order winding temperature: 20 J/K, 2 K/W to ambient (a rough figure).
            self._temp[k] += DT_S * (cur * cur * C.MOTOR_RESISTANCE_OHM - (self._temp[k] - 25.0) / 2.0) / 20.0
            s.temperature[k] = self._temp[k]
        roll, pitch, yaw = o.roll, -o.phi, o.yaw  # pitch about +y (nose-down positive) on the wire
        s.rpy[0], s.rpy[1], s.rpy[2] = roll, pitch, yaw
        rot = P.rotation_from_rpy(roll, pitch, yaw)
        s.gyro[:] = P.rotate_t(rot, (o.roll_rate, -o.phid, o.yaw_rate))
        # The accelerometer from the true velocity (the estimate's noise, differenced, would be
        # 1000 times larger than any accelerometer's).
        pv = self._prev_vel
        acc = ((tr.xd - pv[0]) / DT_S, (tr.yd - pv[1]) / DT_S, (tr.zd - pv[2]) / DT_S + C.GRAVITY_MPS2)
        self._prev_vel = (tr.xd, tr.yd, tr.zd)
        s.acc[:] = P.rotate_t(rot, acc)
        s.contact_bits = sum(1 << i for i in range(4) if o.toe_contact[i])
        s.est_pos[0], s.est_pos[1], s.est_pos[2] = o.x, o.y, o.z
        s.est_vel[0], s.est_vel[1], s.est_vel[2] = o.xd, o.yd, o.zd
        for i in range(4):
            tp = o.toe_pos[i]
            s.toe_pos[3 * i], s.toe_pos[3 * i + 1], s.toe_pos[3 * i + 2] = tp[0], tp[1], tp[2]
        s.est_flags = 1
        self._send(now, MsgType.STATE, P.pack_state(s))
        c["state_sent"] += 1
        if now >= self._next_meta or self._meta_repeat > 0:
            # Every second, and on each of the 5 ticks after a change (a lossy link may drop one).
            if now >= self._next_meta:
                self._next_meta = now + self.span(1.0)
            self._meta_repeat = max(0, self._meta_repeat - 1)
            self._send(now, MsgType.META, P.pack_json(self._meta_json))
        if now >= self._next_mocap:
            self._next_mocap = max(now, self._next_mocap + self._tick_span * (1000.0 / f.mocap_hz - 0.5))
            self._mocap(now, tr)

    def _mocap(self, now: float, tr: Any) -> None:
        f, g = self.faults, self.rng.gauss
        nm, na = f.mocap_noise_m, f.mocap_noise_rad

        def n(sd: float) -> float:
            return g(0.0, sd) if sd else 0.0

        quat = P.quat_from_rpy(tr.roll + n(na), -tr.phi + n(na), tr.yaw + n(na))
        body = [tr.x + n(nm), tr.y + n(nm), tr.z + n(nm), *quat, tr.xd, tr.yd, tr.zd,
                tr.roll_rate, -tr.phid, tr.yaw_rate]
        flags = P.MOCAP_BODY_VALID
        obj = [0.0] * 13
        if self.pb.placed:
            flags |= P.MOCAP_OBJECT_VALID
            oq = P.quat_from_rpy(0.0, 0.0, tr.obj_yaw + n(na))
            obj = [tr.obj_x + n(nm), tr.obj_y + n(nm), tr.obj_z + n(nm), *oq, tr.obj_xd, tr.obj_yd, 0.0,
                   0.0, 0.0, tr.obj_yaw_rate]
        sim = P.SimTruth(
            com=[tr.com_x, tr.com_y, tr.com_z, tr.com_xd, tr.com_yd, tr.com_zd],
            toe_pos=[v for tp in tr.toe_pos for v in tp],
            tip_ground_bits=sum(1 << i for i in range(4) if tr.tip_ground[i]),
            tip_object_bits=sum(1 << i for i in range(4) if tr.tip_object[i]),
            tip_ground_fn=list(tr.tip_ground_fn), tip_object_fn=list(tr.tip_object_fn),
            ground_links=tr.ground_links, object_links=tr.object_links)
        # Capture time on the robot's clock (STATE.robot_t_ns): a lab synchronises its
        # motion-capture server to the robot, so the host can pair the two streams tick by tick.
        payload = P.pack_mocap(P.Mocap(self.robot_t_ns, flags, body, obj, sim))
        self._mocap_seq += 1
        pkt = P.encode(MsgType.MOCAP, 0, self._mocap_seq, time.monotonic_ns(), payload)
        self._mocap_n += 1
        heapq.heappush(self.mocap_q, (now + self.ms_span(f.mocap_latency_ms), self._mocap_n, pkt))

    # -- status (MONITOR) ---------------------------------------------------------------------
    def status(self, now: float) -> dict[str, Any]:
        late = sorted(self._late_us[-5000:])
        pct = (lambda p: late[min(len(late) - 1, int(p * len(late)))] if late else 0.0)
        return {
            "session": self.session, "safety": Safety(self.safety).name, "latched": self.latched,
            "fault_bits": int(self.fault_bits), "faults_named": [f.name for f in Fault if f and self.fault_bits & f],
            "damp_reason": self.damp_reason, "frozen": self.frozen, "robot_t_s": self.robot_t_ns * 1e-9,
            "counters": dict(self.counters),
            "link": {"up_dropped": self.uplink.dropped, "up_corrupted": self.uplink.corrupted,
                     "up_burst_dropped": self.uplink.burst_dropped, "down_dropped": self.downlink.dropped,
                     "down_corrupted": self.downlink.corrupted, "down_burst_dropped": self.downlink.burst_dropped},
            "events": [list(e) for e in self.events[-50:]], "invalid_reasons": self.invalid_reasons,
            "tick_late_p50_us": pct(0.5), "tick_late_p99_us": pct(0.99), "meta": self._meta_json,
            "last_tau": list(self._state.tau_est), "now_s": self.seconds(now - self._t0),
            "lockstep": self.lockstep, "tick": self.tick_n,
            "last_cmd_tick": (self.last_cmd_time if self.lockstep and self.last_cmd_time != -math.inf else None),
        }

    # -- the loop -----------------------------------------------------------------------------
    def serve(self, stop: Callable[[], bool] = lambda: False, max_late_s: float = 0.005) -> None:
        """Tick at 1 kHz on absolute deadlines until ``stop()``. Late ticks catch up, but a
        tick more than ``max_late_s`` late (a world rebuild, the machine stalled) re-bases the
        deadline and counts a slip: a burst of catch-up STATE packets helps no host.
        In lockstep the loop only waits for packets: each one is acted on as it comes."""
        if self.lockstep:
            self._serve_lockstep(stop)
            return
        next_t = time.monotonic()
        c = self.counters
        late = self._late_us
        while not stop():
            now = time.monotonic()
            if (self.host_addr is None or now - self._last_host_rx > self.safety_cfg.idle_s) and not self.downlink.queue:
                # No host: no stream, no physics; wake for packets only (a cheap idle).
                self.tick_n += 1
                self.tick(now)
                select.select([self.sock], [], [], 0.02)
                next_t = time.monotonic()
                continue
            lateness = now - next_t
            if lateness > max_late_s:
                c["slips"] += 1
                next_t = now
                lateness = 0.0
            if lateness > 0.3 * self.period_s:
                c["late_ticks"] += 1
            if self.host_addr is not None and now - self._last_host_rx <= self.safety_cfg.idle_s:
                late.append(lateness * 1e6)
                if len(late) > 20000:
                    del late[:10000]
            self.tick_n += 1
            self.tick(now)
            next_t += self.period_s
            # Wait for the next deadline, waking for packets and delayed sends on the way.
            while True:
                now = time.monotonic()
                wake = min(next_t, self.downlink.next_time(), self.uplink.next_time(),
                           self.mocap_q[0][0] if self.mocap_q else math.inf)
                if wake <= now:
                    if next_t <= now:
                        break
                    self._receive(now)
                    self._flush(now)
                    continue
                r, _, _ = select.select([self.sock], [], [], wake - now)
                if r:
                    self._receive(time.monotonic())

    # -- lockstep -------------------------------------------------------------------------------
    def _serve_lockstep(self, stop: Callable[[], bool]) -> None:
        while not stop():
            try:
                r, _, _ = select.select([self.sock], [], [], 0.05)
            except InterruptedError:
                continue
            while r:
                try:
                    data, addr = self.sock.recvfrom(P.MAX_PACKET_BYTES)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                self.lockstep_datagram(data, addr)

    def lockstep_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        """Act on one datagram in lockstep. Arriving between ticks, it belongs to the next one
        (``now`` = tick_n + 1). A COMMAND of this session from its host enters the emulated
        uplink and runs that tick; anything else is handled at once without a tick."""
        now = self.tick_n + 1
        if (self.session and addr == self.host_addr and len(data) >= P.OVERHEAD
                and data[3] == MsgType.COMMAND):
            try:
                pkt: P.Packet | None = P.decode(data)
            except P.ProtocolError:
                pkt = None
            if pkt is not None and pkt.session == self.session:
                self.uplink.push(now, data, addr)
                self._lockstep_tick()
                self._send_tick(addr, MsgType.COMMAND, pkt.seq)
                return
        self._handle(now, data, addr)

    def _lockstep_tick(self) -> None:
        self.tick_n += 1
        self.tick(self.tick_n, read_socket=False)

    def _send_tick(self, addr: tuple[str, int], trigger: int, seq: int) -> None:
        """The TICK marker, straight to ``addr`` after everything the tick sent (loopback keeps
        one sender's datagrams in order): the host then knows the tick is complete."""
        payload = P.TICK.pack(self.tick_n, int(trigger), seq & 0xFFFFFFFF, self._wire_state_seq)
        try:
            self.sock.sendto(P.encode(MsgType.TICK, self.session, self.tick_n, time.monotonic_ns(), payload), addr)
        except OSError:
            pass

    def _step_request(self, pkt: P.Packet, addr: tuple[str, int]) -> None:
        """STEP N: run N ticks now (no command arrives with them: the watchdog sees silence),
        then one TICK marker to the requester. Real time refuses it (ACK status 6)."""
        (n,) = P.STEP.unpack_from(pkt.payload)
        if not self.lockstep:
            self._reply(addr, MsgType.ACK, P.pack_ack(pkt.type, pkt.seq, 6, "STEP needs --lockstep"), session=0)
            return
        for _ in range(min(n, 1_000_000)):
            self._lockstep_tick()
        self._send_tick(addr, MsgType.STEP, pkt.seq)

    def close(self) -> None:
        self.sock.close()
        self.mocap_sock.close()
        self.pb.close()


def request(addr: tuple[str, int], mtype: int, payload: bytes = b"", timeout_s: float = 1.0,
            want: tuple[int, ...] = (MsgType.MONITOR_REPLY, MsgType.ACK)) -> P.Packet:
    """Send one tooling packet (MONITOR, SET_FAULTS, STEP) and wait for its reply."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.settimeout(timeout_s)
        s.sendto(P.encode(mtype, 0, 1, time.monotonic_ns(), payload), addr)
        while True:
            data, _ = s.recvfrom(P.MAX_PACKET_BYTES)
            pkt = P.decode(data)
            if pkt.type in want:
                return pkt
    finally:
        s.close()


def step(addr: tuple[str, int], n: int, timeout_s: float = 60.0) -> int:
    """Run ``n`` ticks of a lockstep emulator (as if the host were silent); the robot tick count
    after them. ValueError if the emulator is not in lockstep."""
    pkt = request(addr, MsgType.STEP, P.STEP.pack(n), timeout_s, want=(MsgType.TICK, MsgType.ACK))
    if pkt.type == MsgType.ACK:
        raise ValueError(P.unpack_ack(pkt.payload)[3])
    return P.TICK.unpack_from(pkt.payload)[0]


def monitor(addr: tuple[str, int], timeout_s: float = 1.0) -> dict[str, Any]:
    """The emulator's status snapshot (safety state, counters, events)."""
    return P.unpack_json(request(addr, MsgType.MONITOR, b"", timeout_s).payload)


def set_faults(addr: tuple[str, int], timeout_s: float = 1.0, **faults: Any) -> None:
    """Change the emulator's injected faults (keys of :class:`FaultConfig`, plus
    ``burst_now_ms``: an outage starting now)."""
    rt, rs, status, text = P.unpack_ack(request(addr, MsgType.SET_FAULTS, P.pack_json(faults), timeout_s).payload)
    if status:
        raise ValueError(text)


if os.name != "posix":  # pragma: no cover
    raise ImportError("the robot emulator needs a POSIX select() on UDP sockets")
