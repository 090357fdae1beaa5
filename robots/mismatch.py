"""Model mismatch: how the simulated robot differs from the model its controller was designed on.

One implementation for every pybullet world: :class:`robots.minitaur.pybullet_backend.PybulletBackend`
applies a :class:`Mismatch` carried by the trial's :class:`robots.backend.Scene`, and the robot
emulator (:mod:`robots.minitaur.emulator`) hands its ``FaultConfig``'s mismatch settings to the same
backend (:func:`from_faults`), so ``--motor-strength 0.9`` on the emulator and
``--set motor_strength=0.9`` on pybullet are the same physics.

Every default is the nominal robot: a default :class:`Mismatch` changes nothing, bit for bit.

* ``motor_strength``: the motor's torque-current curve scaled, its saturation included. The
  driver still turns a request into the duty cycle the *nominal* motor would need (it does not
  know the motor is weaker), and the shaft gives ``motor_strength`` times the nominal model's
  torque for that duty cycle: a request for 2 N*m at 0.9 gives 1.8 N*m, and the cap is
  0.9 * 3.5 N*m.
* ``robot_mass_scale``: every robot link's mass and inertia times the scale (pybullet
  ``changeDynamics`` at reset); a uniform scale leaves the centre of mass where it was.
* ``object_mass_scale``: multiplies each scene object's own ``SceneObject.mass_scale`` (the
  randomisation's draw), so the two compose.
* ``latency_ticks``: the control loop's delay in whole control ticks: the torque commanded at
  tick n is applied at tick n + L (zero torque for the first L ticks). The observation is not
  delayed: for the loop the two are the same delay, and the actuation side keeps the
  controller's clock (obs.t_s) true. The emulator's ``--latency-ms X`` delays each direction
  by X ms, so its loop delay is about ``latency_ticks = 2 * round(X / 1 ms)`` (docs/hardware.md).
* sensor noise (zero-mean Gaussian, sd per group, drawn each tick from the trial's
  ``Scene.noise_seed``): encoders ``noise_joint_rad`` [rad] / ``noise_joint_radps`` [rad/s], IMU
  attitude ``noise_imu_rad`` [rad] (pitch, roll, yaw) and rates ``noise_gyro_radps`` [rad/s], the
  body state estimate ``noise_est_m`` [m] (body and toe positions move together: the toes are
  forward kinematics of the estimate) and ``noise_est_mps`` [m/s].
* ``imu_pitch_bias_rad``: a constant offset added to the observed pitch phi [rad] (nose-up
  positive), after the noise.

The truth (:class:`robots.backend.Truth`) never carries noise, bias or delay.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from typing import Any, Sequence

#: The noise groups in the order they are drawn each tick: (field, number of draws).
NOISE_GROUPS = (("noise_joint_rad", 8), ("noise_joint_radps", 8), ("noise_imu_rad", 3),
                ("noise_gyro_radps", 3), ("noise_est_m", 3), ("noise_est_mps", 3))


@dataclasses.dataclass(frozen=True)
class Mismatch:
    """The world's departures from the nominal robot (SI units; defaults: none)."""

    motor_strength: float = 1.0       # motor torque scale, saturation included
    robot_mass_scale: float = 1.0     # every robot link's mass and inertia
    object_mass_scale: float = 1.0    # times each object's SceneObject.mass_scale
    latency_ticks: int = 0            # torque commanded at tick n applied at tick n + L
    noise_joint_rad: float = 0.0      # encoder angle noise sd [rad]
    noise_joint_radps: float = 0.0    # encoder speed noise sd [rad/s]
    noise_imu_rad: float = 0.0        # IMU attitude noise sd [rad]
    noise_gyro_radps: float = 0.0     # IMU rate noise sd [rad/s]
    noise_est_m: float = 0.0          # state-estimate position noise sd [m]
    noise_est_mps: float = 0.0        # state-estimate velocity noise sd [m/s]
    imu_pitch_bias_rad: float = 0.0   # constant offset of the observed pitch [rad]

    def __post_init__(self) -> None:
        why = self.problem()
        if why:
            raise ValueError(why)

    def problem(self) -> str | None:
        """A one-line reason the settings cannot be simulated, or None. (The harness's own,
        tighter, bounds are in pedictl.execution.validate.)"""
        for name in ("motor_strength", "robot_mass_scale", "object_mass_scale"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 < v <= 10.0):
                return f"{name} = {v!r} must be in (0, 10]"
        if isinstance(self.latency_ticks, bool) or not isinstance(self.latency_ticks, int) \
                or not (0 <= self.latency_ticks <= 10_000):
            return f"latency_ticks = {self.latency_ticks!r} must be a whole number of ticks in [0, 10000]"
        for name, _ in NOISE_GROUPS:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v < 10_000.0):
                return f"{name} = {v!r} must be a standard deviation in [0, 10000)"
        b = self.imu_pitch_bias_rad
        if not (isinstance(b, (int, float)) and math.isfinite(b) and abs(b) <= 1.0):
            return f"imu_pitch_bias_rad = {b!r} must be in [-1, 1] rad"
        return None

    @property
    def nominal(self) -> bool:
        """No departure at all (the world is the model)."""
        return self == NOMINAL

    @property
    def noisy(self) -> bool:
        """Some sensor noise is drawn each tick."""
        return any(getattr(self, name) for name, _ in NOISE_GROUPS)

    def describe(self) -> dict[str, Any]:
        """The settings that differ from nominal (recorded with the backend's engine info)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if getattr(self, f.name) != f.default}


NOMINAL = Mismatch()

#: Mismatch's field names (the behaviors' parameter block uses the same names).
FIELDS = tuple(f.name for f in dataclasses.fields(Mismatch))


def from_faults(faults: Any) -> Mismatch:
    """The mismatch part of the emulator's ``FaultConfig`` (its ``mass_scale`` is the robot's;
    its latency is the link's own and stays there: no ``latency_ticks``)."""
    return Mismatch(motor_strength=faults.motor_strength, robot_mass_scale=faults.mass_scale,
                    object_mass_scale=faults.object_mass_scale,
                    noise_joint_rad=faults.noise_joint_rad, noise_joint_radps=faults.noise_joint_radps,
                    noise_imu_rad=faults.noise_imu_rad, noise_gyro_radps=faults.noise_gyro_radps,
                    noise_est_m=faults.noise_est_m, noise_est_mps=faults.noise_est_mps,
                    imu_pitch_bias_rad=faults.imu_pitch_bias_rad)


def scale_robot_mass(engine: Any, body: int, scale: float) -> None:
    """Every link of ``body`` (base included): mass and local inertia diagonal times ``scale``,
    through pybullet's changeDynamics (``engine``: a client handle whose methods are pybullet's)."""
    if scale == 1.0:
        return
    for link in range(-1, engine.getNumJoints(body)):
        info = engine.getDynamicsInfo(body, link)
        engine.changeDynamics(body, link, mass=info[0] * scale,
                              localInertiaDiagonal=[v * scale for v in info[2]])


def scaled_objects(objects: Sequence[Any], scale: float) -> list[Any]:
    """Scene objects with their mass scale times ``scale`` (the same objects when 1)."""
    if scale == 1.0:
        return list(objects)
    return [dataclasses.replace(o, mass_scale=o.mass_scale * scale) for o in objects]


class CommandDelay:
    """A FIFO of ``ticks`` torque commands: :meth:`push` returns the command of ``ticks`` calls
    ago (zeros until then). ``ticks`` 0: the command itself, untouched."""

    def __init__(self, ticks: int, n: int = 8) -> None:
        self.ticks = ticks
        self._q: deque[list[float]] = deque([0.0] * n for _ in range(ticks))

    def push(self, tau_cmd: Sequence[float]) -> Sequence[float]:
        if not self.ticks:
            return tau_cmd
        self._q.append(list(tau_cmd))
        return self._q.popleft()


class SensorNoise:
    """Adds a :class:`Mismatch`'s noise and pitch bias to an Observation in place, drawing from
    a numpy Generator (the trial's: seeded by ``Scene.noise_seed``). A group whose sd is zero
    draws nothing, so turning one group on never changes another's draws."""

    def __init__(self, m: Mismatch, rng: Any) -> None:
        self.m, self.rng = m, rng

    def apply(self, o: Any) -> None:
        m = self.m
        normal = self.rng.standard_normal if self.rng is not None else None  # None: a bias only
        if m.noise_joint_rad:
            n = normal(8)
            q = o.q
            for k in range(8):
                q[k] += m.noise_joint_rad * n[k]
        if m.noise_joint_radps:
            n = normal(8)
            qd = o.qd
            for k in range(8):
                qd[k] += m.noise_joint_radps * n[k]
        if m.noise_imu_rad:
            s, n = m.noise_imu_rad, normal(3)
            o.phi += s * n[0]
            o.roll += s * n[1]
            o.yaw += s * n[2]
        if m.noise_gyro_radps:
            s, n = m.noise_gyro_radps, normal(3)
            o.phid += s * n[0]
            o.roll_rate += s * n[1]
            o.yaw_rate += s * n[2]
        if m.noise_est_m:
            s, n = m.noise_est_m, normal(3)
            ex, ey, ez = s * n[0], s * n[1], s * n[2]
            o.x += ex
            o.y += ey
            o.z += ez
            for tp in o.toe_pos:  # forward kinematics of the estimate: the same offset
                tp[0] += ex
                tp[1] += ey
                tp[2] += ez
        if m.noise_est_mps:
            s, n = m.noise_est_mps, normal(3)
            o.xd += s * n[0]
            o.yd += s * n[1]
            o.zd += s * n[2]
        if m.imu_pitch_bias_rad:
            o.phi += m.imu_pitch_bias_rad
