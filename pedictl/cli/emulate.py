"""``pedictl emulate-robot``: the robot side of the hardware link over a pybullet world.

Validates the options, builds :class:`robots.minitaur.emulator.RobotEmulator`, prints the
address it listens on (one line on stdout, so scripts and tests can read the port) and serves
until Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import math
import os
import signal
import sys
from typing import Any

import click

from pedictl.cli.common import HarnessError


def _burst(ctx: click.Context, param: click.Parameter, values: tuple[str, ...]) -> list[list[float]]:
    out = []
    for v in values:
        start, colon, ms = v.partition(":")
        try:
            b = [float(start), float(ms)]
        except ValueError:
            raise click.BadParameter(f"{v!r} is not START_S:DURATION_MS", param_hint="'--burst'") from None
        if not all(math.isfinite(x) for x in b):
            raise click.BadParameter(f"{v!r}: START_S and DURATION_MS must be finite numbers", param_hint="'--burst'")
        if not colon or b[0] < 0 or b[1] <= 0:
            raise click.BadParameter(f"{v!r}: START_S >= 0 and DURATION_MS > 0", param_hint="'--burst'")
        out.append(b)
    return out


def backend_options_for_run(backend: str, robot: str | None, yes: bool, gui: bool) -> dict[str, Any]:
    """The backend's keyword options from run's flags (usage errors for ones that don't fit)."""
    if backend != "hardware":
        for flag, value in (("--robot", robot), ("--yes", yes or None)):
            if value is not None:
                raise click.BadParameter("only with --backend hardware", param_hint=f"'{flag}'")
        return {"gui": gui}
    from robots.minitaur.hardware_backend import parse_robot_url

    if gui:
        raise click.BadParameter("not with --backend hardware", param_hint="'--gui'")
    if robot is None:
        raise click.BadParameter("--backend hardware needs --robot udp://HOST:PORT", param_hint="'--robot'")
    try:
        parse_robot_url(robot)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="'--robot'") from None
    if not yes and not sys.stdin.isatty():
        raise click.BadParameter("stdin is not a terminal, so arming cannot be confirmed: pass --yes",
                                 param_hint="'--yes'")
    return {"robot": robot, "yes": yes, "confirm": lambda prompt: click.confirm(prompt, err=True)}


class _Finite(click.FloatRange):
    """A float range that also refuses NaN (which passes every range comparison) and inf."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        rv = super().convert(value, param, ctx)
        if rv is not None and not math.isfinite(rv):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return rv


_MS = _Finite(0.0, 10_000.0)
_SD = _Finite(0.0, 1.0)
_P = _Finite(0.0, 1.0)
_SCALE = _Finite(0.1, 10.0)


@click.command("emulate-robot")
@click.option("--port", type=click.IntRange(0, 65535), default=15010, show_default=True,
              help="UDP port to listen on (0: any free port; the address is printed).")
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to bind.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seeds the injected faults.")
@click.option("--latency-ms", type=_MS, default=0.0, show_default=True, help="One-way link delay, each direction [ms].")
@click.option("--jitter-ms", type=_MS, default=0.0, show_default=True, help="Extra uniform delay 0..J per packet [ms].")
@click.option("--loss", type=_P, default=0.0, show_default=True, help="Packet drop probability, each direction.")
@click.option("--corrupt", type=_P, default=0.0, show_default=True, help="Probability a packet gets one bit flipped.")
@click.option("--burst", "bursts", multiple=True, callback=_burst, metavar="START_S:DURATION_MS",
              help="A link outage (both directions) START_S after each ARM (repeatable).")
@click.option("--noise-joint-rad", type=_SD, default=0.0, show_default=True, help="Encoder angle noise sd [rad].")
@click.option("--noise-joint-radps", type=_Finite(0.0, 100.0), default=0.0, show_default=True,
              help="Encoder speed noise sd [rad/s].")
@click.option("--noise-imu-rad", type=_SD, default=0.0, show_default=True, help="IMU attitude noise sd [rad].")
@click.option("--noise-gyro-radps", type=_SD, default=0.0, show_default=True, help="Gyro noise sd [rad/s].")
@click.option("--noise-est-m", type=_SD, default=0.0, show_default=True, help="State-estimate position noise sd [m].")
@click.option("--noise-est-mps", type=_SD, default=0.0, show_default=True, help="State-estimate velocity noise sd [m/s].")
@click.option("--imu-pitch-bias-rad", type=_Finite(-1.0, 1.0), default=0.0, show_default=True,
              help="Model mismatch: constant offset of the IMU's pitch, nose-up positive [rad].")
@click.option("--mocap-latency-ms", type=_MS, default=0.0, show_default=True, help="Motion-capture delay [ms].")
@click.option("--mocap-noise-m", type=_SD, default=0.0, show_default=True, help="Motion-capture position noise sd [m].")
@click.option("--mocap-noise-rad", type=_SD, default=0.0, show_default=True, help="Motion-capture angle noise sd [rad].")
@click.option("--mocap-hz", type=_Finite(1.0, 1000.0), default=1000.0, show_default=True,
              help="Motion-capture rate [Hz].")
@click.option("--ground-friction", type=_Finite(0.01, 5.0), default=None,
              help="Model mismatch: toe-ground friction replacing the scene's.")
@click.option("--mass-scale", type=_SCALE, default=1.0, show_default=True, help="Model mismatch: robot mass scale.")
@click.option("--motor-strength", type=_SCALE, default=1.0, show_default=True,
              help="Model mismatch: motor torque scale (0.9 = 10 % weaker).")
@click.option("--object-mass-scale", type=_SCALE, default=1.0, show_default=True,
              help="Model mismatch: object mass scale.")
@click.option("--tilt-limit-rad", type=_Finite(0.05, 1.5), default=0.5, show_default=True,
              help="Robot-side tilt trip on |roll| or |pitch|.")
@click.option("--watchdog-ms", type=_Finite(1.0, 1000.0), default=20.0, show_default=True,
              help="No command for this long: damping.")
@click.option("--off-after-ms", type=_Finite(1.0, 10_000.0), default=200.0, show_default=True,
              help="No command for this long: motors off, latched until a new session.")
@click.option("--solver-iterations", type=click.IntRange(5, 500), default=50, show_default=True,
              help="pybullet solver iterations (50 = the pybullet backend's world; fewer is cheaper).")
@click.option("--rate-hz", type=_Finite(10.0, 1000.0), default=1000.0, show_default=True,
              help="Ticks per wall second, each 1 ms of robot time: 1000 is real time; lower runs the "
                   "world slower than real time where the machine cannot step it at 1 kHz.")
@click.option("--lockstep", is_flag=True,
              help="Robot time advances one 1 ms tick per command received (or STEP request), not on the "
                   "wall clock: faults and trips then fire on the same tick however busy the machine is "
                   "(the hardware backend detects it from the handshake).")
@click.option("--nice", type=click.IntRange(0, 19), default=0, show_default=True,
              help="Lower the emulator's CPU priority (the host driver then preempts it on a shared machine).")
@click.option("--verbose", is_flag=True, help="Log safety events on stderr.")
def emulate_robot(port: int, host: str, seed: int, latency_ms: float, jitter_ms: float, loss: float,
                  corrupt: float, bursts: list[list[float]], noise_joint_rad: float, noise_joint_radps: float,
                  noise_imu_rad: float, noise_gyro_radps: float, noise_est_m: float, noise_est_mps: float,
                  imu_pitch_bias_rad: float, mocap_latency_ms: float, mocap_noise_m: float, mocap_noise_rad: float, mocap_hz: float,
                  ground_friction: float | None, mass_scale: float, motor_strength: float,
                  object_mass_scale: float, tilt_limit_rad: float, watchdog_ms: float, off_after_ms: float,
                  solver_iterations: int, rate_hz: float, lockstep: bool, nice: int, verbose: bool) -> None:
    """Emulate a Minitaur and its robot-side bridge on a UDP port (see docs/hardware-protocol.md)."""
    from robots.minitaur.emulator import FaultConfig, RobotEmulator, SafetyConfig
    from robots.minitaur.pybullet_backend import PybulletBackend

    if off_after_ms <= watchdog_ms:
        raise click.BadParameter("must be longer than --watchdog-ms", param_hint="'--off-after-ms'")
    if lockstep and rate_hz != 1000.0:
        raise click.BadParameter("not with --lockstep (ticks follow the host's commands)", param_hint="'--rate-hz'")
    try:  # the robot side's own checks (the option types have checked first)
        faults = FaultConfig(latency_ms=latency_ms, jitter_ms=jitter_ms, loss=loss, corrupt=corrupt, bursts=bursts,
                             noise_joint_rad=noise_joint_rad, noise_joint_radps=noise_joint_radps,
                             noise_imu_rad=noise_imu_rad, noise_gyro_radps=noise_gyro_radps, noise_est_m=noise_est_m,
                             noise_est_mps=noise_est_mps, imu_pitch_bias_rad=imu_pitch_bias_rad,
                             mocap_latency_ms=mocap_latency_ms,
                             mocap_noise_m=mocap_noise_m, mocap_noise_rad=mocap_noise_rad, mocap_hz=mocap_hz,
                             ground_friction=ground_friction, mass_scale=mass_scale,
                             motor_strength=motor_strength, object_mass_scale=object_mass_scale)
        safety = SafetyConfig(watchdog_s=watchdog_ms * 1e-3, off_after_s=off_after_ms * 1e-3,
                              tilt_limit_rad=tilt_limit_rad)
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None
    if nice:
        os.nice(nice)
    log = (lambda m: click.echo(f"emulate-robot: {m}", err=True)) if verbose else None
    try:
        emu = RobotEmulator(port=port, host=host, faults=faults, safety=safety, seed=seed, log=log,
                            backend_factory=lambda: PybulletBackend(solver_iterations=solver_iterations),
                            rate_hz=rate_hz, lockstep=lockstep)
    except OSError as exc:
        raise HarnessError(f"cannot listen on udp://{host}:{port}: {exc.strerror or exc}") from None
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    click.echo(f"emulate-robot: listening on udp://{host}:{emu.port}")
    sys.stdout.flush()
    try:
        emu.serve(lambda: bool(stopping))
    except KeyboardInterrupt:
        pass
    finally:
        emu.close()
