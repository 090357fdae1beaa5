"""The Backend interface every world pedictl runs in implements: a simulator or a robot.

The runner owns time, the backend owns the world. A *stepped* backend (pybullet) advances
as fast as it can and is deterministic for a given seed; a *clocked* backend (hardware)
advances with the wall clock: its ``step`` waits for the robot's next state packet and may
fail (link loss, a motor fault, the operator's stop), which it reports by raising
:class:`BackendError` or :class:`OperatorStop`.

Two streams come out of a backend each tick. :class:`Observation` is what the controller may
read: what a real robot's encoders, IMU, contact sensing and state estimator give.
:class:`Truth` is what only the recorder and the judges read: on pybullet the simulator's
exact state, on hardware motion capture. Both are filled in place (no allocation in the loop).
"""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import Any, Sequence

from robots.mismatch import Mismatch


N_LEGS = 4
N_MOTORS = 8


class BackendError(RuntimeError):
    """The world failed: a simulator error, a lost link, a motor fault."""


class SafetyStop(BackendError):
    """The robot's own safety layer stopped it because of how it moved -- a joint left its
    allowed range, the body tilted past its limit -- with the link and the host's commands in
    order. The behavior drove the robot out of its envelope: the trial is a *failure* of the
    behavior (judged on what was recorded up to the stop), not a harness error. A stop that
    follows missed commands (the watchdog) stays a :class:`BackendError`."""


class OperatorStop(RuntimeError):
    """The operator stopped the trial (e-stop, Ctrl-C on the robot side)."""


@dataclasses.dataclass
class Observation:
    """What the controller may read at one tick: what a real robot's sensors and estimator give.

    SI units, world frame x forward, z up; phi is the body pitch, positive nose-up (the
    paper's convention); roll and yaw are kept for the lateral correction. Leg order FL, RL,
    FR, RR; motor order as :data:`robots.minitaur.constants.MOTOR_NAMES`.

    * body pose and twist: the state estimate of the base link (its source is in the backend's
      ``engine_info()["state_estimate"]``: pybullet exact or with noise; hardware the robot's
      estimator or motion capture);
    * joint encoders q, qd; IMU attitude and rates (phi, roll, yaw and their rates);
    * toe positions: forward kinematics of the estimate and the encoders;
    * toe contact sensing: a leg touches something (it cannot tell ground from object, nor
      where on the lower leg the contact is).

    Filled in place each tick (no allocation in the loop).
    """

    t_s: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    phi: float = 0.0
    roll: float = 0.0
    yaw: float = 0.0
    xd: float = 0.0
    yd: float = 0.0
    zd: float = 0.0
    phid: float = 0.0
    roll_rate: float = 0.0
    yaw_rate: float = 0.0
    q: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_MOTORS)  # [rad]
    qd: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_MOTORS)  # [rad/s]
    toe_pos: list[list[float]] = dataclasses.field(
        default_factory=lambda: [[0.0, 0.0, 0.0] for _ in range(N_LEGS)]
    )  # world [m]
    toe_contact: list[bool] = dataclasses.field(default_factory=lambda: [False] * N_LEGS)


#: A contact on a lower leg counts as the toe *tip* when its point lies within this distance of
#: the leg's distal end [m]; anywhere else on the 0.2 m shank it is a shank contact.
TOE_TIP_RADIUS_M = 0.02


@dataclasses.dataclass
class Truth:
    """Ground truth of one tick, for the recorder and the judges only (never the controller).

    pybullet: the simulator's exact state. Hardware: motion capture (body and object poses) and
    what can be derived from it; fields a backend cannot give stay NaN / False and are named in
    its ``engine_info()["truth_missing"]``.

    * body: the base link's true pose and twist [m, rad, m/s, rad/s];
    * com_*: the whole robot's centre of mass and its velocity [m, m/s];
    * toe_pos: true toe-tip positions [m];
    * tip_ground / tip_object: the toe tip (a contact point within :data:`TOE_TIP_RADIUS_M` of
      the lower leg's distal end) touches the ground / an object, with the normal force [N];
    * ground_links / object_links: bitmask of the robot links touching the ground / an object
      anywhere but at a toe tip (bit k: link k, bit 31: the base; names in
      ``engine_info()["contact_link_bits"]``); a shank contact sets its lower leg's bit;
    * tip_object_fx: the fore-aft force each toe tip puts on the object [N];
      object_contact_z_max: the highest robot-object contact point [m] (0: no contact);
    * obj_*: pose of the scene object's frame (origin on the floor under its centre) and twist.
    """

    t_s: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    phi: float = 0.0
    roll: float = 0.0
    yaw: float = 0.0
    xd: float = 0.0
    yd: float = 0.0
    zd: float = 0.0
    phid: float = 0.0
    roll_rate: float = 0.0
    yaw_rate: float = 0.0
    com_x: float = 0.0
    com_y: float = 0.0
    com_z: float = 0.0
    com_xd: float = 0.0
    com_yd: float = 0.0
    com_zd: float = 0.0
    toe_pos: list[list[float]] = dataclasses.field(
        default_factory=lambda: [[0.0, 0.0, 0.0] for _ in range(N_LEGS)]
    )
    tip_ground: list[bool] = dataclasses.field(default_factory=lambda: [False] * N_LEGS)
    tip_ground_fn: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_LEGS)
    tip_object: list[bool] = dataclasses.field(default_factory=lambda: [False] * N_LEGS)
    tip_object_fn: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_LEGS)
    #: Fore-aft (world x) force each toe tip puts on the object [N] (normal and friction parts).
    tip_object_fx: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_LEGS)
    ground_links: int = 0
    object_links: int = 0
    obj_x: float = 0.0
    obj_y: float = 0.0
    obj_z: float = 0.0
    obj_yaw: float = 0.0
    obj_xd: float = 0.0
    obj_yd: float = 0.0
    obj_yaw_rate: float = 0.0
    #: Height of the highest robot-object contact point this tick [m] (0: nothing touches it):
    #: tells a touch on an object's upper shelf or seat from one on its lower shelf.
    object_contact_z_max: float = 0.0


@dataclasses.dataclass
class SceneObject:
    """An object placed in the world: its spec (objects.ObjectSpec), where, and randomised
    dynamics (mass scale, lateral friction of its surfaces or None for the spec's)."""

    spec: Any
    x_m: float
    y_m: float = 0.0
    yaw_rad: float = 0.0
    mass_scale: float = 1.0
    lateral_friction: float | None = None


@dataclasses.dataclass
class Scene:
    """What a trial's world holds: ground friction, the robot's start, an optional object, and
    how the simulated robot departs from the nominal model (:class:`robots.mismatch.Mismatch`;
    a simulator setting: the hardware backend refuses anything but the nominal)."""

    ground_friction: float = 1.0
    start_x_m: float = 0.0
    start_pitch_rad: float = 0.0
    start_yaw_rad: float = 0.0
    start_extension_m: float = 0.117
    start_leg_angle_rad: float = 0.0
    #: Seeds the backend's own noise (state-estimate and mismatch sensor noise on pybullet).
    noise_seed: int = 0
    objects: list[SceneObject] = dataclasses.field(default_factory=list)
    mismatch: Mismatch = dataclasses.field(default_factory=Mismatch)


class Backend(abc.ABC):
    """A world the harness can run a trial in."""

    name: str = "abstract"
    #: True when ``step`` follows the wall clock (hardware); False when it runs free.
    clocked: bool = False
    control_dt_s: float = 0.001

    @abc.abstractmethod
    def reset(self, scene: Scene) -> Observation:
        """Build or reset the world for a new trial and return the first observation."""

    @abc.abstractmethod
    def read(self) -> Observation:
        """The current observation (the same object each call, updated in place)."""

    @abc.abstractmethod
    def truth(self) -> Truth:
        """Ground truth of the current tick (the same object each call, updated in place);
        called after :meth:`read` in the same tick."""

    @abc.abstractmethod
    def apply(self, tau_cmd: Sequence[float]) -> Sequence[float]:
        """Ask the 8 motors for torques [N*m] (our sign convention); return what they give."""

    @abc.abstractmethod
    def step(self) -> None:
        """Advance the world by one control period (simulate it, or wait for the robot)."""

    def engine_info(self) -> dict[str, Any]:
        """Settings worth recording with a run (engine, timestep, solver iterations, ...)."""
        return {"backend": self.name}

    # Optional hooks: the runner calls each of them on every backend; these defaults do nothing.

    def end_trial(self) -> None:
        """The trial is over, however it ended (called before judging): e.g. disarm a robot
        between trials. A :class:`BackendError` here makes the trial an error."""

    def trial_metrics(self) -> dict[str, float]:
        """The backend's own figures of the trial just run (a link's loss, jitter, overruns),
        added to the trial's metrics."""
        return {}

    def close(self) -> None:
        """Release the world (disconnect the engine, close the link)."""
