"""Helpers for the hardware tests: an emulator subprocess, a raw protocol client, a hold loop.

Against ``emulate-robot --lockstep`` everything here counts robot ticks: ``EmulatorProcess.step``
runs ticks with the host silent, ``RawHost.tick`` sends one command and waits for its tick.

Runnable as a script too (``python tests/hw_helpers.py PORT``): a host process that connects,
arms and holds the crouch until the link fails, for the SIGSTOP test.
"""

from __future__ import annotations

import dataclasses
import os
import select
import socket
import subprocess
import sys
import time
from typing import Any

from robots.backend import BackendError, Scene
from robots.minitaur import protocol as P
from robots.minitaur.emulator import FaultConfig, monitor, set_faults, step
from robots.minitaur.hardware_backend import HardwareBackend

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class EmulatorProcess:
    """``pedictl emulate-robot --port 0`` in a subprocess; ``addr`` is where it listens."""

    def __init__(self, *args: str) -> None:
        # Few solver iterations: the tests exercise the link, and the machine is shared. In real
        # time a lower priority lets the host preempt it; in lockstep the two take turns, and a
        # lower priority would only queue each of the robot's turns behind other work.
        nice = [] if "--lockstep" in args else ["--nice", "5"]
        cmd = [sys.executable, "-m", "pedictl", "emulate-robot", "--port", "0", "--solver-iterations", "10", *nice,
               *args]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=ROOT)
        line = self.proc.stdout.readline()
        if "listening on udp://" not in line:
            self.proc.kill()
            raise RuntimeError(f"emulator did not start: {line!r}")
        self.url = line.split()[-1]
        self.addr = ("127.0.0.1", int(self.url.rsplit(":", 1)[1]))

    def monitor(self) -> dict[str, Any]:
        return monitor(self.addr)

    def set_faults(self, **kw: Any) -> None:
        set_faults(self.addr, **kw)

    def step(self, n: int) -> int:
        """Run ``n`` robot ticks of a lockstep emulator with no command; the tick count after."""
        return step(self.addr, n)

    def clear_faults(self) -> None:
        d = dataclasses.asdict(FaultConfig())
        set_faults(self.addr, **d)

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def hold_torques(q0: list[float], q: list[float], qd: list[float], kp: float = 4.0, kd: float = 0.05) -> list[float]:
    """A soft joint-space hold of the posture q0 [rad] (host-side P-D [N*m/rad, N*m*s/rad])."""
    return [max(-3.0, min(3.0, kp * (a - b) - kd * v)) for a, b, v in zip(q0, q, qd)]


def hold(backend: HardwareBackend, seconds: float, q0: list[float] | None = None, during=None,
         kp: float = 4.0, kd: float = 0.05) -> str | None:
    """Run the 1 kHz loop holding ``q0`` for ``seconds`` of ticks; return the BackendError's
    message if the link failed, else None. ``during(tick)`` is called every tick."""
    obs = backend.read()
    q0 = list(obs.q) if q0 is None else q0
    try:
        for tick in range(int(seconds * 1000)):
            if tick:
                obs = backend.read()
            backend.truth()
            backend.apply(hold_torques(q0, obs.q, obs.qd, kp, kd))
            if during is not None:
                during(tick)
            backend.step()
    except BackendError as exc:
        return str(exc)
    return None


class RawHost:
    """A bare protocol client (no safety of its own): for sending what a driver never would."""

    def __init__(self, addr: tuple[str, int]) -> None:
        self.addr = addr
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.session = 0
        self.seq = 0
        self.cmd_seq = 0
        self.states: list[P.RobotState] = []

    def send(self, mtype: int, payload: bytes = b"", session: int | None = None, seq: int | None = None) -> None:
        if seq is None:
            self.seq += 1
            seq = self.seq
        self.sock.sendto(P.encode(mtype, self.session if session is None else session, seq, time.monotonic_ns(),
                                  payload), self.addr)

    def command(self, tau: list[float] | None = None, joints: list[P.JointCommand] | None = None,
                session: int | None = None) -> None:
        self.cmd_seq += 1
        payload = (P.pack_command(P.Command(joints)) if joints is not None
                   else P.pack_torque_command(tau or [0.0] * 8, 0))
        self.send(P.MsgType.COMMAND, payload, session=session, seq=self.cmd_seq)

    def _recv(self, want: int, timeout_s: float = 1.0) -> P.Packet:
        end = time.monotonic() + timeout_s
        self.sock.settimeout(timeout_s)
        while time.monotonic() < end:
            data, _ = self.sock.recvfrom(P.MAX_PACKET_BYTES)
            try:
                pkt = P.decode(data)
            except P.ProtocolError:
                continue
            if pkt.type == P.MsgType.STATE and pkt.session == self.session:
                self.states.append(P.unpack_state(pkt.payload))
            if pkt.type == want:
                return pkt
        raise TimeoutError(f"no {P.MsgType(want).name}")

    def hello(self) -> None:
        self.send(P.MsgType.HELLO, P.HELLO.pack(1234, 0), session=0)
        pkt = self._recv(P.MsgType.HELLO_ACK)
        self.session = P.HELLO_ACK.unpack_from(pkt.payload)[1]
        self.cmd_seq = 0

    def request(self, mtype: int, payload: bytes = b"", timeout_s: float = 10.0) -> tuple[int, str]:
        self.send(mtype, payload)
        _, _, status, text = P.unpack_ack(self._recv(P.MsgType.ACK, timeout_s).payload)
        return status, text

    def reset_scene(self, scene: Scene | None = None) -> None:
        status, text = self.request(P.MsgType.RESET_SCENE, P.pack_json(P.scene_to_json(scene or Scene())))
        assert status == 0, text

    def tick(self, tau: list[float] | None = None, joints: list[P.JointCommand] | None = None) -> None:
        """Lockstep: send one command (it runs one robot tick) and collect what that tick sent,
        up to its TICK marker."""
        self.command(tau, joints)
        seq = self.cmd_seq
        while True:
            pkt = self._recv(P.MsgType.TICK, 10.0)
            _, trigger, tseq, _ = P.TICK.unpack_from(pkt.payload)
            if trigger == P.MsgType.COMMAND and tseq == seq:
                return

    def ticks(self, n: int, tau: list[float] | None = None) -> None:
        for _ in range(n):
            self.tick(tau)

    def step(self, n: int) -> None:
        """Lockstep: ``n`` ticks with no command (STEP), collecting their STATE packets."""
        self.seq += 1
        seq = self.seq
        self.send(P.MsgType.STEP, P.STEP.pack(n), seq=seq)
        while True:
            pkt = self._recv(P.MsgType.TICK, 60.0)
            _, trigger, tseq, _ = P.TICK.unpack_from(pkt.payload)
            if trigger == P.MsgType.STEP and tseq == seq:
                return

    def pump(self, seconds: float, tau: list[float] | None = None) -> None:
        """Receive STATE for ``seconds``; with ``tau``, send that command every millisecond."""
        end = time.monotonic() + seconds
        next_cmd = time.monotonic()
        while time.monotonic() < end:
            if tau is not None and time.monotonic() >= next_cmd:
                self.command(tau)
                next_cmd += 0.001
            r, _, _ = select.select([self.sock], [], [], 0.0005)
            if r:
                data, _ = self.sock.recvfrom(P.MAX_PACKET_BYTES)
                try:
                    pkt = P.decode(data)
                except P.ProtocolError:
                    continue
                if pkt.type == P.MsgType.STATE and pkt.session == self.session:
                    self.states.append(P.unpack_state(pkt.payload))

    def close(self) -> None:
        self.sock.close()


def _host_main(port: int) -> int:
    """A host process: connect, arm, hold until the link fails; print what happened."""
    b = HardwareBackend(f"udp://127.0.0.1:{port}", yes=True)
    b.reset(Scene())
    print("armed", flush=True)
    why = hold(b, 3600.0)
    print(f"error: {why}", flush=True)
    b.close()
    return 3


if __name__ == "__main__":
    sys.exit(_host_main(int(sys.argv[1])))
