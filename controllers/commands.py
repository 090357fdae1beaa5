"""The one command type every template returns, and the driver executes.

A template maps the tick's state to a :class:`Command`: a body wrench for the force-allocation
QP with the contact pairs that carry it (:class:`Stance`), and/or per-leg commands for legs not
in stance — a joint-space posture hold, a leg-space P-D target, an open-loop toe force, or a
release — and/or fore-aft forces added at stance toes after the QP. A mode composes several
templates in parallel (the paper's parallel composition, e.g. a stance P-D on the rear pair and
the PGC approach on the front legs); :func:`merge` joins their commands and refuses conflicts.
Only :class:`controllers.anchor.LegDriver` turns a command into motor torques.

Leg indices are the observation's: 0 FL, 1 RL, 2 FR, 3 RR.
"""

from __future__ import annotations

import dataclasses
from typing import Union

FRONT_LEGS = (0, 2)
REAR_LEGS = (1, 3)
ALL_LEGS = (0, 1, 2, 3)


def pair_mid(toe_pos, front: bool, axis: int = 0) -> float:
    """The midpoint of a pair's two toes along ``axis`` (0: x, 2: z) [m]: the sagittal biped's
    virtual toe of the front (``front``) or rear pair, from per-leg toe positions."""
    a, b = FRONT_LEGS if front else REAR_LEGS
    return 0.5 * (toe_pos[a][axis] + toe_pos[b][axis])


class CommandConflict(ValueError):
    """Two templates of one mode asked for the same thing (two wrenches, or one leg twice)."""


@dataclasses.dataclass(slots=True)
class Stance:
    """A body wrench (F_x [N], F_z [N], M [N*m] nose-up) for the pairs in stance.

    mu and f_min: the QP's friction bound and minimum normal force [N], one value or
    (front, rear); None takes the driver's. yaw_pairs: which pairs may carry the left/right
    fore-aft shift that holds yaw (not toes on a rolling object: the shift would turn it).
    lifted: legs of a pair in stance that are stepping (they follow their leg command): the
    pair's whole force goes to the partner toe, and the other pair shifts its load left/right
    against the roll that makes (a three-leg stance)."""

    wrench: tuple[float, float, float]
    front: bool = True
    rear: bool = True
    mu: float | tuple[float, float] | None = None
    f_min: float | tuple[float, float] | None = None
    yaw_pairs: tuple[bool, bool] = (True, True)
    lifted: tuple[int, ...] = ()

    def pairs(self) -> tuple[bool, bool]:
        return self.front, self.rear


@dataclasses.dataclass(frozen=True)
class Posture:
    """Hold the leg at extension r [m] and world angle theta_a [rad] (toe forward positive),
    with the driver's joint-space P-D on the motor angles."""

    r: float
    theta_a: float


@dataclasses.dataclass
class PGCGains:
    """Gains of a :class:`LegPD` (the PGC template's leg-space P-D, paper section 2.4):
    extension [N/m, N*s/m] and angle [N*m/rad, N*m*s/rad]."""

    kp_r: float = 900.0
    kd_r: float = 20.0
    kp_theta: float = 25.0
    kd_theta: float = 0.5


@dataclasses.dataclass(frozen=True)
class LegPD:
    """Leg-space P-D toward extension r [m] and *body-frame* angle theta [rad] at rates
    (rd [m/s], thd [rad/s]), with the P-D's :class:`PGCGains`."""

    r: float
    theta: float
    gains: PGCGains
    rd: float = 0.0
    thd: float = 0.0


@dataclasses.dataclass(frozen=True)
class ToeForce:
    """An open-loop ground reaction force on the toe, world axes (f_x, f_z) [N], mapped to the
    motors by tau = -J^T f (e.g. eq. 8's vertical push, eqs. 9-10's rear stance force)."""

    fx: float
    fz: float


@dataclasses.dataclass(frozen=True)
class Release:
    """No torque on the leg's motors."""


RELEASE = Release()
LegCommand = Union[Posture, LegPD, ToeForce, Release]


@dataclasses.dataclass(slots=True)
class Command:
    """What one tick asks of the legs (see the module docstring)."""

    stance: Stance | None = None
    legs: dict[int, LegCommand] = dataclasses.field(default_factory=dict)
    #: Fore-aft force [N] added at a stance toe after the QP (world axes, force on the robot).
    toe_fx: dict[int, float] = dataclasses.field(default_factory=dict)


def merge(commands: list[Command]) -> Command:
    """The parallel composition of a mode's templates' commands.

    At most one stance wrench; each leg commanded by at most one template; a leg command for
    a leg that a stance pair covers is a conflict too (the QP owns those legs)."""
    if len(commands) == 1:
        return commands[0]
    stance: Stance | None = None
    legs: dict[int, LegCommand] = {}
    toe_fx: dict[int, float] = {}
    for c in commands:
        if c.stance is not None:
            if stance is not None:
                raise CommandConflict("two templates of one mode asked for a stance wrench")
            stance = c.stance
        if c.legs:  # most templates command none: skip the empty loops (1 kHz path)
            for li, lc in c.legs.items():
                if li in legs:
                    raise CommandConflict(f"leg {li} commanded twice in one mode")
                legs[li] = lc
        if c.toe_fx:
            for li, fx in c.toe_fx.items():
                toe_fx[li] = toe_fx.get(li, 0.0) + fx
    if stance is not None:
        front, rear = stance.pairs()
        for li in legs:
            if (li in FRONT_LEGS and front) or (li in REAR_LEGS and rear):
                raise CommandConflict(f"leg {li} is in stance and also has a leg command")
    return Command(stance, legs, toe_fx)
