"""The Backend interface every world pedictl runs in implements: a simulator or a robot.

The runner owns time, the backend owns the world. A *stepped* backend (pybullet) advances
as fast as it can and is deterministic for a given seed; a *clocked* backend (hardware)
advances with the wall clock: its ``step`` waits for the robot's next state packet and may
fail (link loss, a motor fault, the operator's stop), which it reports by raising
:class:`BackendError` or :class:`OperatorStop`.

Controllers see :class:`Observation`, filled in place each tick (no allocation in the loop).
Judging uses ground truth, which on pybullet is the simulator's exact state (the observation
has no noise model, so it *is* ground truth there) and on hardware comes from motion capture.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import Any, Sequence


N_LEGS = 4
N_MOTORS = 8


class BackendError(RuntimeError):
    """The world failed: a simulator error, a lost link, a motor fault."""


class OperatorStop(RuntimeError):
    """The operator stopped the trial (e-stop, Ctrl-C on the robot side)."""


@dataclasses.dataclass
class Observation:
    """One tick of state, in SI units, world frame x forward, z up.

    phi is the body pitch, positive nose-up (the paper's convention); roll and yaw are kept
    for checks and the lateral correction. Leg order FL, RL, FR, RR; motor order as
    :data:`robots.minitaur.constants.MOTOR_NAMES`.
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
    toe_ground: list[bool] = dataclasses.field(default_factory=lambda: [False] * N_LEGS)
    toe_ground_fn: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_LEGS)  # [N]
    toe_object: list[bool] = dataclasses.field(default_factory=lambda: [False] * N_LEGS)
    toe_object_fn: list[float] = dataclasses.field(default_factory=lambda: [0.0] * N_LEGS)  # [N]
    # Ground truth only (never used by controllers): robot links other than the toes in
    # contact with the ground / with an object this tick.
    other_ground_contact: bool = False
    other_object_contact: bool = False
    # Ground truth of the scene's object (zeros without one): pose of its frame (origin on
    # the floor under its centre) [m, rad] and twist [m/s, rad/s], and a bitmask of the robot
    # links touching it (bit k: link k, bit 31: the base; names in engine_info()).
    obj_x: float = 0.0
    obj_y: float = 0.0
    obj_z: float = 0.0
    obj_yaw: float = 0.0
    obj_xd: float = 0.0
    obj_yd: float = 0.0
    obj_yaw_rate: float = 0.0
    object_contact_links: int = 0
    # Ground truth: bitmask of the robot links (other than the toes) touching the ground.
    ground_contact_links: int = 0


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
    """What a trial's world holds: ground friction, the robot's start, an optional object."""

    ground_friction: float = 1.0
    start_x_m: float = 0.0
    start_pitch_rad: float = 0.0
    start_yaw_rad: float = 0.0
    start_extension_m: float = 0.117
    start_leg_angle_rad: float = 0.0
    objects: list[SceneObject] = dataclasses.field(default_factory=list)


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
    def apply(self, tau_cmd: Sequence[float]) -> Sequence[float]:
        """Ask the 8 motors for torques [N*m] (our sign convention); return what they give."""

    @abc.abstractmethod
    def step(self) -> None:
        """Advance the world by one control period (simulate it, or wait for the robot)."""

    def engine_info(self) -> dict[str, Any]:
        """Settings worth recording with a run (engine, timestep, solver iterations, ...)."""
        return {"backend": self.name}

    def close(self) -> None:
        """Release the world (disconnect the engine, close the link)."""
