"""The hardware backend: a driver for a Minitaur behind pedictl's UDP link (a robot-side
bridge, or ``pedictl emulate-robot``), speaking ``docs/hardware-protocol.md``.

Lifecycle, as ros2_control's drivers: *configure* (open the socket) -> per trial a new
session (HELLO handshake; it clears any latch on the robot), the scene (the emulator rebuilds
its world on RESET_SCENE; a real robot is placed by the operator, who confirms) -> *arm* (only
with ``yes`` or an interactive confirmation; the robot holds its measured posture) -> *run*
(1 kHz: read, the runner's controller, apply, step) -> *disarm* (damping, then motors off) or
*error* (latched; a :class:`~robots.backend.BackendError` ends the trial as ``error``).

The loop keeps absolute 1 kHz deadlines (deadline_k = deadline_0 + k * 1 ms; a stall over
50 ms re-bases it and is counted). Each tick's period and compute time are recorded; periods
over 1.3 ms are overruns. Reads drain the socket to the newest packet; stale, duplicate,
reordered, bad-CRC, wrong-version and wrong-session packets are dropped and counted. No valid
STATE for more than ``timeout_s`` (50 ms) latches a timeout. A robot that reports anything but
ARMED (watchdog, tilt or joint-limit trip) ends the trial with its reason; so does a loss
alarm (more than ``loss_alarm`` of the last ``loss_window`` STATE packets lost).

Torques go out as SERVO with kp = kd = 0 and tau_ff = the controller's torque, clamped on the
host to +-3.5 N*m (the robot clamps again). ``apply`` returns the clamped torques it sent.

Before arming, the robot's META must have come and its reported safety and command limits must
be finite and in range (:func:`protocol.check_robot_meta`): a NaN limit would disable its trip.

Lockstep (a robot whose HELLO_ACK has the LOCKSTEP capability: ``pedictl emulate-robot
--lockstep``): the loop is the same, except where it meets the wall clock. ``read`` first waits
for the robot's TICK marker of the last COMMAND (so it sees exactly what that tick delivered),
``step`` does not wait for a deadline, the link timeout counts ticks without a valid STATE
(``timeout_s`` / 1 ms of them), and waits for the state stream outside the loop ask the robot
for ticks (STEP). A wall-clock guard (``lockstep_timeout_s``) only catches a dead robot.
"""

from __future__ import annotations

import collections
import gc
import math
import random
import select
import socket
import time
from typing import Any, Callable, Sequence
from urllib.parse import urlparse

from robots.backend import Backend, BackendError, Observation, OperatorStop, SafetyStop, Scene, Truth
from robots.minitaur import constants as C
from robots.minitaur import protocol as P
from robots.minitaur.protocol import Fault, MsgType, Safety

OVERRUN_FACTOR = 1.3
PHASE_S = 0.0002  # a tick starts this long after its STATE packet arrives (phase lock target)
TRUTH_MISSING_ON_ROBOT = [
    "com_x", "com_y", "com_z", "com_xd", "com_yd", "com_zd", "toe_pos (truth: copied from the robot's kinematics)",
    "tip_ground (from the robot's toe contact sensing)", "tip_object", "tip_ground_fn", "tip_object_fn",
    "tip_object_fx", "ground_links", "object_links", "object_contact_z_max",
]


def resolve_robot_host(host: str, port: int) -> str:
    """The IPv4 address of ``host``; ValueError saying it cannot be resolved otherwise."""
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise ValueError(f"robot host {host!r} cannot be resolved: {getattr(exc, 'strerror', None) or exc}") from None
    return infos[0][4][0]


def parse_robot_url(url: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` -> (host, port); ValueError with a one-line reason otherwise."""
    u = urlparse(url)
    if u.scheme != "udp" or not u.hostname or u.port is None or u.path not in ("", "/"):
        raise ValueError(f"robot URL {url!r} must look like udp://HOST:PORT")
    return u.hostname, u.port


def _pct(xs: list[float], p: float) -> float:
    if not xs:
        return math.nan
    s = sorted(xs)
    return s[min(len(s) - 1, int(p / 100.0 * len(s)))]


class HardwareBackend(Backend):
    """A clocked backend over the robot link."""

    name = "hardware"
    clocked = True
    control_dt_s = 0.001

    def __init__(self, robot: str = "udp://127.0.0.1:15010", *, yes: bool = False,
                 confirm: Callable[[str], bool] | None = None, timeout_s: float = 0.05,
                 loss_alarm: float = 0.15, loss_window: int = 250, connect_timeout_s: float = 2.0,
                 scene_timeout_s: float = 15.0, tau_max_nm: float = C.MOTOR_MAX_TORQUE_NM,
                 state_grace_s: float = 0.0, phase_lock: bool = True, lockstep_timeout_s: float = 10.0) -> None:
        """``robot``: udp://HOST:PORT of the bridge. ``yes``: arm (and accept placements)
        without asking; otherwise ``confirm(prompt) -> bool`` is asked (no confirm: refuse).
        ``timeout_s``: latched link timeout [s]; ``loss_alarm``: the STATE loss fraction over
        ``loss_window`` packets that ends a trial; ``state_grace_s``: how long a tick may wait
        past its deadline for a STATE packet that has not arrived yet [s] (0: never wait, run
        on the held state; waiting ties the host's period to a late robot); ``phase_lock``:
        slew the deadlines to follow the STATE stream's phase (off: fixed deadlines);
        ``lockstep_timeout_s``: against a lockstep robot, how long [s, wall clock] a tick may take
        before the robot counts as dead (a guard only: the link is judged in ticks)."""
        try:
            host, port = parse_robot_url(robot)
            self.addr = (resolve_robot_host(host, port), port)
        except ValueError as exc:
            raise BackendError(str(exc)) from None
        self.url = robot
        self.yes = yes
        self.confirm = confirm
        self.timeout_s = timeout_s
        self.loss_alarm = loss_alarm
        self.loss_window = loss_window
        self.connect_timeout_s = connect_timeout_s
        self.scene_timeout_s = scene_timeout_s
        self.tau_max = tau_max_nm
        self.state_grace_s = state_grace_s
        self.phase_lock = phase_lock
        self.lockstep_timeout_s = lockstep_timeout_s
        self.timeout_ticks = round(timeout_s / self.control_dt_s)
        self.lockstep = False  # set from HELLO_ACK
        self._step_seq = 0
        self._ls_done: dict[tuple[int, int], int] = {}  # (trigger, seq) -> STATE seq on the wire
        self._ls_wait: tuple[int, int] | None = None
        self._bad_meta: str | None = None
        # configure: the socket (any local port); the robot learns our address from HELLO.
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if self.addr[0].startswith("127.") else "0.0.0.0", 0))
        self.sock.setblocking(False)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self._rng = random.Random()
        self.session = 0
        self.capabilities = 0
        self.meta: dict[str, Any] = {}
        self._obs = Observation()
        self._truth = Truth()
        self._st = P.RobotState()
        self._cmd_seq = 0
        self._ctl_seq = 0
        self._acks: dict[int, tuple[int, int, str]] = {}
        self._hello_ack: tuple[int, int, int] | None = None
        self.armed = False
        self._latched: str | None = None
        self._nonce = 0
        self.period_s = self.control_dt_s  # wall-clock tick period [s] (from HELLO_ACK)
        self._last_state_seq = self._last_mocap_seq = None
        self._clear_trial()
        self._hello()  # configure fails fast (exit 3) when nothing answers at the URL
        self._await_meta("after the handshake")  # ... or when the robot's limits are unusable
        self.lifecycle = "configured"

    # -- per-trial bookkeeping ------------------------------------------------------------------
    def _clear_trial(self, keep_streams: bool = False) -> None:
        """Zero the trial's figures; a new session also forgets the streams' sequence state
        (``keep_streams`` keeps it: packets from before the ARM must still read as old)."""
        last_state, last_mocap = (self._last_state_seq, self._last_mocap_seq) if keep_streams else (None, None)
        self.counts = {k: 0 for k in ("state_rx", "state_lost", "duplicate", "reordered", "stale", "bad_crc",
                                      "bad_version", "bad_magic", "malformed", "wrong_session", "mocap_rx",
                                      "mocap_lost", "mocap_unmatched", "held_ticks", "late_state_ticks", "overruns", "slips",
                                      "ticks", "clamped")}
        self._last_state_seq: int | None = last_state
        self._last_mocap_seq: int | None = last_mocap
        self._new_state: bytes | None = None
        self._mocap_ring: dict[int, bytes] = {}  # capture time (robot clock) [ns] -> payload
        self._mocap_keys: collections.deque[int] = collections.deque()
        self._mocap_exact = True
        self._state_arrival = 0.0
        self._tick_start = 0.0
        self._state_time = time.monotonic()
        self._max_gap_s = 0.0
        self._loss = P.LossWindow(self.loss_window)
        self._period: list[float] = []
        self._compute: list[float] = []
        self._rtt: list[float] = []
        self._echo_lag: list[int] = []  # commands sent since the one the STATE echoes [ticks]
        self._missed = 0  # ticks since the last new STATE (lockstep link timeout)
        self._ls_done.clear()
        self._ls_wait = None
        self._t_read = 0.0
        self._prev_wake: float | None = None
        self._deadline = time.perf_counter()
        self._have_state = False
        self._fresh = False

    # -- sending --------------------------------------------------------------------------------
    def _send(self, mtype: int, payload: bytes, seq: int) -> None:
        try:
            self.sock.sendto(P.encode(mtype, self.session, seq, time.monotonic_ns(), payload), self.addr)
        except OSError:
            pass  # an unreachable robot shows as silence, which the timeout handles

    def _request(self, mtype: int, payload: bytes, timeout_s: float, what: str) -> tuple[int, str]:
        """Send a control request until its ACK arrives (retries reuse the sequence number, so
        the robot answers a retry without acting twice)."""
        self._ctl_seq += 1
        seq = self._ctl_seq
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self._send(mtype, payload, seq)
            t_retry = time.monotonic() + 0.25
            while time.monotonic() < min(t_retry, end):
                self._wait(0.01)
                if seq in self._acks:
                    _, status, text = self._acks.pop(seq)
                    return status, text
        raise BackendError(f"{what}: no answer from {self.url} within {timeout_s:.1f} s")

    # -- receiving ------------------------------------------------------------------------------
    def _wait(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a datagram, then drain; True if a new STATE came."""
        had = self._new_state
        try:
            r, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        except InterruptedError:
            r = []
        if r:
            self._drain()
        return self._new_state is not had and self._new_state is not None

    def _drain(self) -> None:
        """Read every queued datagram; keep the newest STATE and MOCAP payloads."""
        c = self.counts
        while True:
            try:
                data, _ = self.sock.recvfrom(P.MAX_PACKET_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable surfaced on a connected-like socket
                return
            try:
                pkt = P.decode(data)
            except P.ProtocolError as exc:
                c[exc.kind] = c.get(exc.kind, 0) + 1
                continue
            t = pkt.type
            if t == MsgType.MOCAP:  # a separate stream (its own source), no session
                v, gap = P.classify_seq(self._last_mocap_seq, pkt.seq)
                if v is P.SeqVerdict.NEW:
                    self._last_mocap_seq = pkt.seq
                    c["mocap_rx"] += 1
                    c["mocap_lost"] += gap
                    t_cap = P.MOCAP_HEAD.unpack_from(pkt.payload)[0]
                    if t_cap not in self._mocap_ring:
                        self._mocap_keys.append(t_cap)
                        if len(self._mocap_keys) > 256:
                            self._mocap_ring.pop(self._mocap_keys.popleft(), None)
                    self._mocap_ring[t_cap] = pkt.payload
                continue
            if t == MsgType.HELLO_ACK:
                nonce, session, caps, hz = P.HELLO_ACK.unpack_from(pkt.payload)
                if nonce == self._nonce:
                    self._hello_ack = (session, caps, hz)
                continue
            if pkt.session != self.session or not self.session:
                c["wrong_session"] += 1
                continue
            if t == MsgType.STATE:
                v, gap = P.classify_seq(self._last_state_seq, pkt.seq)
                if v is not P.SeqVerdict.NEW:
                    c[v.value] += 1
                    if v is P.SeqVerdict.REORDERED and c["state_lost"] > 0:
                        c["state_lost"] -= 1  # late, so dropped, but not lost
                        self._loss.add(pkt.seq)
                    continue
                self._last_state_seq = pkt.seq
                c["state_rx"] += 1
                c["state_lost"] += gap
                self._loss.add(pkt.seq)
                now = time.monotonic()
                if not self.lockstep:  # lockstep: the gap is counted in ticks, in read()
                    self._max_gap_s = max(self._max_gap_s, now - self._state_time)
                self._state_time = now
                self._state_arrival = time.perf_counter()
                self._new_state = pkt.payload
            elif t == MsgType.ACK:
                rt, rs, status, text = P.unpack_ack(pkt.payload)
                self._acks[rs] = (rt, status, text)
            elif t == MsgType.META:
                try:
                    meta = P.unpack_json(pkt.payload)
                except P.ProtocolError:
                    c["malformed"] += 1
                    continue
                if not isinstance(meta, dict):
                    c["malformed"] += 1
                    continue
                self.meta = meta
                why = P.check_robot_meta(meta)
                if why:
                    self._bad_meta = f"robot reports an unusable limit in its META: {why}"
            elif t == MsgType.TICK:
                _, trigger, seq, state_seq = P.TICK.unpack_from(pkt.payload)
                self._ls_done[(trigger, seq)] = state_seq

    def _take_state(self) -> bool:
        """Decode the newest STATE (if a new one came) into the observation."""
        payload = self._new_state
        if payload is None:
            return False
        self._new_state = None
        st = P.unpack_state(payload, self._st)
        o = self._obs
        o.t_s = st.robot_t_ns * 1e-9
        o.x, o.y, o.z = st.est_pos
        o.xd, o.yd, o.zd = st.est_vel
        roll, pitch, yaw = st.rpy
        o.roll, o.phi, o.yaw = roll, -pitch, yaw  # the wire's pitch is about +y (nose-down)
        w = P.rotate(P.rotation_from_rpy(roll, pitch, yaw), st.gyro)  # body rates -> world axes
        o.roll_rate, o.phid, o.yaw_rate = w[0], -w[1], w[2]
        o.q[:] = st.q
        o.qd[:] = st.dq
        tp = st.toe_pos
        for i in range(4):
            p = o.toe_pos[i]
            p[0], p[1], p[2] = tp[3 * i], tp[3 * i + 1], tp[3 * i + 2]
            o.toe_contact[i] = bool(st.contact_bits >> i & 1)
        if st.last_cmd_t_ns and not self.lockstep:
            self._rtt.append((time.monotonic_ns() - st.last_cmd_t_ns) * 1e-9)
        if st.last_cmd_seq:
            self._echo_lag.append((self._cmd_seq - st.last_cmd_seq) & 0xFFFFFFFF)
        self._have_state = True
        return True

    def _take_mocap(self) -> None:
        """Truth for this tick: the MOCAP sample captured at the STATE's robot time (the
        motion-capture clock is synchronised to the robot's), else the newest older one."""
        tr, o = self._truth, self._obs
        tr.t_s = o.t_s
        target = self._st.robot_t_ns
        ring = self._mocap_ring
        payload = ring.get(target)
        if payload is None and self._mocap_exact and ring and not self.lockstep:
            # Sent beside the STATE: it is normally a few µs behind it.
            self._wait(0.0003)
            payload = ring.get(target)
        self._mocap_exact = payload is not None
        if payload is None:
            self.counts["mocap_unmatched"] += 1
            older = [k for k in ring if k <= target]
            payload = ring[max(older)] if older else None
        if payload is None:
            if not (self.capabilities & P.Capability.SIM_TRUTH):
                self._truth_from_robot()
            return
        m = P.unpack_mocap(payload)
        b = m.body
        if m.flags & P.MOCAP_BODY_VALID:
            tr.x, tr.y, tr.z = b[0], b[1], b[2]
            roll, pitch, yaw = P.rpy_from_quat(b[3], b[4], b[5], b[6])
            tr.roll, tr.phi, tr.yaw = roll, -pitch, yaw
            tr.xd, tr.yd, tr.zd = b[7], b[8], b[9]
            tr.roll_rate, tr.phid, tr.yaw_rate = b[10], -b[11], b[12]
        if m.flags & P.MOCAP_OBJECT_VALID:
            ob = m.obj
            tr.obj_x, tr.obj_y, tr.obj_z = ob[0], ob[1], ob[2]
            tr.obj_yaw = P.rpy_from_quat(ob[3], ob[4], ob[5], ob[6])[2]
            tr.obj_xd, tr.obj_yd, tr.obj_yaw_rate = ob[7], ob[8], ob[12]
        s = m.sim
        if s is None:
            self._truth_from_robot()
            return
        tr.com_x, tr.com_y, tr.com_z, tr.com_xd, tr.com_yd, tr.com_zd = s.com
        for i in range(4):
            p = tr.toe_pos[i]
            p[0], p[1], p[2] = s.toe_pos[3 * i], s.toe_pos[3 * i + 1], s.toe_pos[3 * i + 2]
            tr.tip_ground[i] = bool(s.tip_ground_bits >> i & 1)
            tr.tip_object[i] = bool(s.tip_object_bits >> i & 1)
            tr.tip_ground_fn[i] = s.tip_ground_fn[i]
            tr.tip_object_fn[i] = s.tip_object_fn[i]
        tr.ground_links = s.ground_links
        tr.object_links = s.object_links

    def _truth_from_robot(self) -> None:
        """A real robot has no contact truth: toes from its kinematics, ground contact from its
        contact sensing, COM unknown (NaN); named in ``engine_info()["truth_missing"]``."""
        tr, o = self._truth, self._obs
        tr.com_x = tr.com_y = tr.com_z = tr.com_xd = tr.com_yd = tr.com_zd = math.nan
        for i in range(4):
            tr.toe_pos[i][:] = o.toe_pos[i]
            tr.tip_ground[i] = o.toe_contact[i]
            tr.tip_object[i] = False
            tr.tip_ground_fn[i] = tr.tip_object_fn[i] = tr.tip_object_fx[i] = math.nan
        tr.ground_links = tr.object_links = 0
        tr.object_contact_z_max = 0.0

    # -- lifecycle -------------------------------------------------------------------------------
    def _ask(self, prompt: str) -> bool:
        if self.yes:
            return True
        if self.confirm is None:
            return False
        return bool(self.confirm(prompt))

    def _hello(self) -> None:
        """Open a new session (the robot starts it disarmed, with every latch cleared)."""
        self._nonce = self._rng.randrange(1, 1 << 32)
        self._hello_ack = None
        self.session = 0
        self.meta = {}  # this session's META must come (and pass) before arming
        self._bad_meta = None
        end = time.monotonic() + self.connect_timeout_s
        self._ctl_seq += 1
        while time.monotonic() < end:
            self._send(MsgType.HELLO, P.HELLO.pack(self._nonce, 0), self._ctl_seq)
            t_retry = time.monotonic() + 0.2
            while time.monotonic() < min(t_retry, end) and self._hello_ack is None:
                self._wait(0.01)
            if self._hello_ack is not None:
                self.session, self.capabilities, hz = self._hello_ack
                if not 10 <= hz <= 1000:
                    raise BackendError(f"robot streams at {hz} Hz: outside 10-1000 Hz")
                # Each STATE is 1 ms of robot time; an emulator below real time streams slower.
                self.period_s = 1.0 / hz
                self.lockstep = bool(self.capabilities & P.Capability.LOCKSTEP)
                return
        raise BackendError(f"no answer from {self.url} within {self.connect_timeout_s:.1f} s "
                           f"(is the robot bridge or `pedictl emulate-robot` running?)")

    def reset(self, scene: Scene) -> Observation:
        if not scene.mismatch.nominal:
            # A robot is what it is: a simulated departure from the model would be silently lost.
            raise BackendError("model mismatch (" + ", ".join(f"{k}={v}" for k, v in scene.mismatch.describe().items())
                               + ") is a simulator setting: on the robot emulator use its own options "
                               "(pedictl emulate-robot --motor-strength ..., docs/hardware.md)")
        if self.armed or getattr(self, "_gc_paused", False):
            self._stop_robot()  # also resumes the collector a failed arm left paused
        self._latched = None
        self._clear_trial()
        self._hello()
        self._clear_trial()
        self.lifecycle = "session"
        if self.capabilities & P.Capability.EMULATOR:
            status, text = self._request(MsgType.RESET_SCENE, P.pack_json(P.scene_to_json(scene)),
                                         self.scene_timeout_s, "scene reset")
            if status:
                raise BackendError(f"emulator refused the scene: {text}")
        elif not self._ask(f"Place the robot at x = {scene.start_x_m:+.3f} m, pitch {scene.start_pitch_rad:+.3f} "
                           f"rad, legs at r = {scene.start_extension_m:.3f} m; ready?"):
            raise OperatorStop("the operator did not confirm the robot's placement")
        self._await_state(1.0, "state stream after the scene reset")
        if self._st.fault_bits & Fault.LATCHED:
            raise BackendError("robot latched off in a fresh session: " + self._fault_text())
        self._await_meta("after the scene reset")
        if not self._ask("Arm the motors (torque on)?"):
            raise OperatorStop("arming not confirmed (pass --yes to arm without asking)")
        # While armed the loop must not stall: a collector pause of tens of ms (a large heap, as
        # in a long test session) trips the robot's 20 ms watchdog. Collect before arming.
        gc.collect()
        if gc.isenabled():
            gc.disable()
            self._gc_paused = True
        status, text = self._request(MsgType.ARM, b"", 1.0, "arm")
        if status:
            raise BackendError(f"robot refused to arm: {text}")
        end = time.monotonic() + 0.5
        while self._st.safety != Safety.ARMED:
            if time.monotonic() > end:
                raise BackendError("robot acknowledged ARM but never reported ARMED")
            self._await_state(0.1, "state stream after arming")
        self.armed = True
        self.lifecycle = "running"
        self._clear_trial(keep_streams=True)
        self._await_state(0.1, "state stream after arming")
        self._take_mocap()
        self._deadline = time.perf_counter()
        self._fresh = True  # the first read returns this observation (lockstep: not a held tick)
        return self._obs

    def _await_meta(self, when: str) -> None:
        """This session's META (it comes on the ticks after HELLO, then every second) and its
        limits checked, before any torque: BackendError if it does not come or does not pass."""
        end = time.monotonic() + 1.5
        for _ in range(1500):
            if self.meta or self._bad_meta or (not self.lockstep and time.monotonic() > end):
                break
            self._await_state(0.1, f"state stream {when}")
        if self._bad_meta:
            raise BackendError(self._bad_meta)
        if not self.meta:
            raise BackendError(f"no META (safety limits) from {self.url} {when}")

    def _await_state(self, timeout_s: float, what: str) -> None:
        if self.lockstep:  # ask for ticks: timeout_s of robot time
            n = max(1, round(timeout_s / self.control_dt_s))
            for _ in range(n):
                self._lockstep_step()
                if self._take_state():
                    return
            raise BackendError(f"{what}: no state packet from {self.url} within {n} robot ticks")
        end = time.monotonic() + timeout_s
        while True:
            self._drain()
            if self._take_state():
                return
            left = end - time.monotonic()
            if left <= 0:
                raise BackendError(f"{what}: no state packet from {self.url} within {timeout_s:.1f} s")
            self._wait(min(left, 0.01))

    def _lockstep_step(self) -> None:
        """Ask a lockstep robot for one tick (no command with it) and wait until it is done."""
        self._step_seq += 1
        self._send(MsgType.STEP, P.STEP.pack(1), self._step_seq)
        self._ls_wait = (MsgType.STEP, self._step_seq)
        self._lockstep_sync()

    def _lockstep_sync(self) -> None:
        """Wait for the TICK marker of the packet that ran the robot's tick, then for the STATE
        it names (sent before it, so normally here already). Wall-clock guard: a dead robot."""
        key = self._ls_wait
        self._ls_wait = None
        if key is None:
            return
        end = time.monotonic() + self.lockstep_timeout_s
        while key not in self._ls_done:
            self._drain()
            if key in self._ls_done:
                break
            left = end - time.monotonic()
            if left <= 0:
                self._latch(f"lockstep robot at {self.url} did not finish a tick within "
                            f"{self.lockstep_timeout_s:.1f} s (is it alive?)")
            self._wait(min(left, 0.05))
        want = self._ls_done.pop(key)
        if want:
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                last = self._last_state_seq
                if last is not None and P.classify_seq(last, want)[0] is not P.SeqVerdict.NEW:
                    break  # the newest STATE on the wire, or a newer one, is in
                self._wait(0.01)

    def _fault_text(self) -> str:
        st = self._st
        names = [f.name.lower() for f in Fault if f and st.fault_bits & f and f != Fault.FROZEN]
        return f"safety {Safety(st.safety).name}, faults {', '.join(names) or 'none'}"

    def _latch(self, reason: str, kind: type[BackendError] = BackendError) -> None:
        self._latched = reason
        self.lifecycle = "error"
        self._stop_robot()
        raise kind(reason)

    def _stop_robot(self) -> None:
        """Damping, then motors off: DISARM (the robot damps for its disarm time, then turns
        the motors off), sent three times against loss; the watchdog covers the rest."""
        if getattr(self, "_gc_paused", False):
            gc.enable()
            self._gc_paused = False
        if not self.session:
            return
        self._ctl_seq += 1
        for _ in range(3):
            self._send(MsgType.DISARM, b"", self._ctl_seq)
        self.armed = False
        if self.lifecycle == "running":
            self.lifecycle = "disarmed"

    def end_trial(self) -> None:
        """The trial is over (the runner calls this before judging): disarm now, rather than
        leaving the robot to its watchdog until the next session."""
        self._stop_robot()

    # -- per tick --------------------------------------------------------------------------------
    def read(self) -> Observation:
        if self._latched:
            raise BackendError(self._latched)
        if self._bad_meta:
            self._latch(self._bad_meta)
        if self.lockstep:
            self._lockstep_sync()
        self._drain()
        got = self._take_state()
        if self._fresh and self.lockstep:
            got = True  # reset's observation, no command since: nothing was due
        self._fresh = False
        if not got and self.lockstep:
            self.counts["held_ticks"] += 1
        elif not got:
            # Not here yet: wait a little past the deadline before running on the held state.
            if self.state_grace_s > 0 and self._wait(self.state_grace_s) and self._take_state():
                self.counts["late_state_ticks"] += 1
                got = True
            else:
                self.counts["held_ticks"] += 1
        if got and self._tick_start and self.phase_lock:
            # Phase lock: slew the deadlines (at most 20 µs a tick) so that a tick starts
            # PHASE_S after its STATE arrives instead of racing it; the cadence stays 1 kHz.
            e = (self._state_arrival + PHASE_S) - self._tick_start
            self._deadline += max(-2e-5, min(2e-5, 0.1 * e))
        self._take_mocap()
        if self.lockstep:
            # Counted in robot ticks: each read follows exactly one tick of the robot.
            if got:
                self._max_gap_s = max(self._max_gap_s, (self._missed + 1) * self.control_dt_s)
                self._missed = 0
            else:
                self._missed += 1
            if self._missed > self.timeout_ticks:
                self._max_gap_s = max(self._max_gap_s, (self._missed + 1) * self.control_dt_s)
                self._latch(f"link timeout: no valid state packet for {self._missed} robot ticks "
                            f"(limit {self.timeout_ticks} ticks)")
        silent = 0.0 if self.lockstep else time.monotonic() - self._state_time
        if silent > self.timeout_s:
            # The host itself may have stalled (paused, swapped out) with the robot's packets
            # queued in its socket: judge the link on the newest of them, not on the stall.
            self._drain()
            if self._take_state():
                self._take_mocap()
            silent = time.monotonic() - self._state_time
        if silent > self.timeout_s:
            self._max_gap_s = max(self._max_gap_s, silent)
            self._latch(f"link timeout: no valid state packet for {silent * 1e3:.0f} ms "
                        f"(limit {self.timeout_s * 1e3:.0f} ms)")
        if self._st.fault_bits & Fault.ESTOP:  # the operator stopped it: truncated, not an error
            self._latched = "robot e-stop"
            self.lifecycle = "error"
            self._stop_robot()
            raise OperatorStop("e-stop pressed on the robot")
        if self._st.safety != Safety.ARMED:
            why = self.meta.get("last_safety_event")
            bits = self._st.fault_bits
            # The robot's motion tripped its limits while the host kept its deadlines: the
            # behavior's failure. After a missed-command trip (or anything else): an error.
            motion = bool(bits & (Fault.JOINT_LIMIT | Fault.TILT)) and not bits & (
                Fault.WATCHDOG_DAMP | Fault.WATCHDOG_OFF | Fault.OVERTEMP | Fault.LOW_BATTERY)
            self._latch(f"robot stopped ({self._fault_text()})" + (f": {why}" if why else ""),
                        SafetyStop if motion else BackendError)
        if self._loss.full and self._loss.fraction > self.loss_alarm:
            self._latch(f"link loss alarm: {self._loss.fraction:.0%} of the last {self.loss_window} state "
                        f"packets lost (limit {self.loss_alarm:.0%})")
        self._t_read = time.perf_counter()  # compute is counted from here to the send in apply
        return self._obs

    def truth(self) -> Truth:
        return self._truth

    def apply(self, tau_cmd: Sequence[float]) -> Sequence[float]:
        lim = self.tau_max
        out = [0.0] * 8
        for k in range(8):
            t = float(tau_cmd[k])
            if t != t or t in (math.inf, -math.inf):
                self._latch(f"non-finite torque command on {C.MOTOR_NAMES[k]}")
            if t > lim or t < -lim:
                self.counts["clamped"] += 1
                t = lim if t > lim else -lim
            out[k] = t
        self._cmd_seq += 1
        self._send(MsgType.COMMAND, P.pack_torque_command(out, self._last_state_seq or 0), self._cmd_seq)
        if self.lockstep:  # this command runs the robot's next tick: the next read waits for it
            self._ls_wait = (MsgType.COMMAND, self._cmd_seq)
        self._compute.append(time.perf_counter() - self._t_read)
        return out

    def step(self) -> None:
        """Wait for the next absolute 1 ms deadline, draining packets as they come so that each
        STATE's arrival time (the phase lock's input) is known to the wake-up latency."""
        self.counts["ticks"] += 1
        if self.lockstep:  # the robot's tick is the clock: no deadline to keep
            return
        self._deadline += self.period_s
        now = time.perf_counter()
        if now - self._deadline > 0.05:  # stalled (the host was paused): re-base, count it
            self.counts["slips"] += 1
            self._deadline = now
        sock = [self.sock]
        while True:
            left = self._deadline - time.perf_counter()
            if left <= 0:
                break
            try:
                r, _, _ = select.select(sock, [], [], left)
            except InterruptedError:
                continue
            if r:
                self._drain()
        wake = time.perf_counter()
        self._tick_start = wake
        if self._prev_wake is not None:
            p = wake - self._prev_wake
            self._period.append(p)
            if p > OVERRUN_FACTOR * self.period_s:
                self.counts["overruns"] += 1
        self._prev_wake = wake

    # -- figures ---------------------------------------------------------------------------------
    def trial_metrics(self) -> dict[str, float]:
        """This trial's link and loop figures (periods and times in µs)."""
        c, st = self.counts, self._st
        out: dict[str, float] = {f"link_{k}": float(v) for k, v in c.items()}
        expected = c["state_rx"] + c["state_lost"]
        out["link_state_loss_frac"] = c["state_lost"] / expected if expected else 0.0
        out["link_max_state_gap_ms"] = self._max_gap_s * 1e3
        for name, xs in (("period", self._period), ("compute", self._compute), ("rtt", self._rtt)):
            out[f"link_{name}_p50_us"] = _pct(xs, 50) * 1e6
            out[f"link_{name}_p99_us"] = _pct(xs, 99) * 1e6
            out[f"link_{name}_max_us"] = (max(xs) if xs else math.nan) * 1e6
        lag = self._echo_lag
        out["link_echo_lag_p50_ticks"] = float(_pct(lag, 50)) if lag else math.nan
        out["link_echo_lag_max_ticks"] = float(max(lag)) if lag else math.nan
        for k in ("cmd_received", "cmd_lost", "cmd_bad_crc", "cmd_rejected", "cmd_invalid", "cmd_ignored",
                  "watchdog_trips"):
            out[f"robot_{k}"] = float(getattr(st, k))
        return out

    def engine_info(self) -> dict[str, Any]:
        sim = bool(self.capabilities & P.Capability.SIM_TRUTH)
        meta = self.meta
        info: dict[str, Any] = {
            "backend": self.name,
            "robot": self.url,
            "protocol_version": P.VERSION,
            "session": f"{self.session:08x}",
            "control_hz": round(1.0 / self.control_dt_s),
            "stream_hz": round(1.0 / self.period_s),
            "lockstep": self.lockstep,
            "lifecycle": self.lifecycle,
            "emulator": bool(self.capabilities & P.Capability.EMULATOR),
            "state_estimate": "the robot's estimator (STATE estimate block: body position and velocity, "
                              "IMU attitude and rates, toe kinematics)",
            "truth": "motion-capture stream" + (" + the emulator's simulator contact truth" if sim else ""),
            "truth_missing": [] if sim else TRUTH_MISSING_ON_ROBOT,
            "host_limits": {"tau_max_nm": self.tau_max, "timeout_s": self.timeout_s, "loss_alarm": self.loss_alarm,
                            "loss_window": self.loss_window, "overrun_factor": OVERRUN_FACTOR},
            "robot_meta": {k: v for k, v in meta.items() if k != "contact_link_bits"},
            "link": {k: v for k, v in self.trial_metrics().items() if v == v},  # no NaN in JSON
        }
        if "contact_link_bits" in meta:
            info["contact_link_bits"] = meta["contact_link_bits"]
        return info

    def close(self) -> None:
        try:
            self._stop_robot()
        finally:
            self.sock.close()
