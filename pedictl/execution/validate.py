"""Range checks of case parameters (``--set KEY=VALUE``, campaign-file overrides).

:meth:`pedictl.execution.catalog.Case.resolve` checks that a key exists and that its text parses as the
parameter's type; this module checks that the *value* is one a robot can be run with: finite,
and inside physical bounds, before a run starts (nothing is written for a refused value).
``nan`` parses as a float and ``-5`` as a friction, but pybullet silently ignores a friction
that is not positive and a NaN crouch makes every state NaN: recorded as "the value used",
either would be a lie in the database.

Bounds are per parameter where the physics gives one (leg stroke, friction, the machine's
speed range) and otherwise per unit suffix (``_m``, ``_s``, ``_rad``, ...). A parameter of a
type other than float/int/bool (the mount's ``object``) is checked where it is loaded.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any

# Leg stroke of the Minitaur's five-bar leg [m] (robots/minitaur/constants.py: R_MIN_M is
# fully folded, R_USABLE_MAX_M the end of the usable stroke). Kept as numbers here so that
# validating a command line does not import the robot package.
LEG_R_MIN_M = 0.085
LEG_R_USABLE_MAX_M = 0.29

MAX_TIME_S = 300.0  # per-trial simulated-time limit [s]; the recorder preallocates for it
MAX_SEED = 2**63 - 1  # seeds (and ids) are signed 64-bit integers in the database


@dataclasses.dataclass(frozen=True)
class Bound:
    """Closed interval [lo, hi] in the parameter's unit; ``lo_open`` excludes lo itself."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False

    def admits(self, v: float) -> bool:
        if self.lo_open:
            return self.lo < v <= self.hi
        return self.lo <= v <= self.hi

    def text(self) -> str:
        left = "(" if self.lo_open else "["
        unit = f" {self.unit}" if self.unit else ""
        return f"{left}{self.lo:g}, {self.hi:g}]{unit}"


_LEG = Bound(LEG_R_MIN_M, LEG_R_USABLE_MAX_M, "m")
_FRICTION = Bound(0.0, 3.0, "", lo_open=True)

# Per-parameter bounds where physics or the machine gives one.
BOUNDS: dict[str, Bound] = {
    # take-off targets (DSG, eq. 4): the machine's reach, not the paper's values
    "xd_target_mps": Bound(-2.0, 2.0, "m/s"),
    "zd_target_mps": Bound(0.0, 3.0, "m/s"),
    "phi_target_rad": Bound(-0.6, 0.6, "rad"),
    "zdd_target_mps2": Bound(0.0, 40.0, "m/s^2"),
    "eps_phi_rad": Bound(0.0, 1.0, "rad", lo_open=True),
    "eps_x_mps": Bound(0.0, 2.0, "m/s", lo_open=True),
    "eps_z_mps": Bound(0.0, 2.0, "m/s", lo_open=True),
    # friction: the QP's bound and the world's; pybullet ignores a value <= 0
    "mu": _FRICTION,
    "ground_friction": _FRICTION,
    "rand_friction_lo": _FRICTION,
    "rand_friction_hi": _FRICTION,
    # leg extensions (virtual leg length r) inside the stroke
    "crouch_extension_m": _LEG,
    "flight_extension_m": _LEG,
    "stand_height_m": _LEG,
    "rear_flight_extension_m": _LEG,
    "front_tuck_extension_m": _LEG,
    "front_max_extension_m": _LEG,
    # start perturbations (half-widths)
    "perturb_x_m": Bound(0.0, 0.1, "m"),
    "perturb_pitch_rad": Bound(0.0, 0.3, "rad"),
    "perturb_yaw_rad": Bound(0.0, 0.5, "rad"),
    "perturb_extension_m": Bound(0.0, 0.02, "m"),
    "rand_mass_frac": Bound(0.0, 0.9),
    "grasp_contact_frac": Bound(0.0, 1.0),
    "sense_error_m": Bound(0.0, 0.05, "m"),
    # model mismatch (robots.mismatch): a robot the controller could still be asked to run
    "motor_strength": Bound(0.3, 1.5),
    "robot_mass_scale": Bound(0.5, 2.0),
    "object_mass_scale": Bound(0.5, 2.0),
    "latency_ticks": Bound(0, 50, "ticks"),
    "noise_joint_rad": Bound(0.0, 0.05, "rad"),
    "noise_joint_radps": Bound(0.0, 2.0, "rad/s"),
    "noise_imu_rad": Bound(0.0, 0.05, "rad"),
    "noise_gyro_radps": Bound(0.0, 1.0, "rad/s"),
    "noise_est_m": Bound(0.0, 0.05, "m"),
    "noise_est_mps": Bound(0.0, 0.5, "m/s"),
    "imu_pitch_bias_rad": Bound(-0.2, 0.2, "rad"),
}

# Fallbacks by unit suffix (the house writes the unit in the name).
SUFFIX_BOUNDS: list[tuple[str, Bound]] = [
    ("_mps2", Bound(-100.0, 100.0, "m/s^2")),
    ("_mps", Bound(-5.0, 5.0, "m/s")),
    ("_rad", Bound(-math.pi, math.pi, "rad")),
    ("_s", Bound(0.0, 60.0, "s")),
    ("_m", Bound(-1.0, 1.0, "m")),
    ("_n", Bound(0.0, 1000.0, "N")),
]

# Gains of P-D laws: non-negative, and not so large that one tick's command saturates.
_GAIN_PREFIXES = ("kp", "kd", "land_k", "land_d", "hold_k", "dss_k")
_GAIN = Bound(0.0, 1e5)


class BadParameterValue(ValueError):
    """A parameter value outside its range; ``str(e)`` is one line naming key, value, range."""

    def __init__(self, key: str, value: Any, allowed: str) -> None:
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key} = {value!r} is out of range: allowed {allowed}")


def bound_of(key: str) -> Bound | None:
    """The bound that applies to parameter ``key`` (None: only finiteness is checked)."""
    if key in BOUNDS:
        return BOUNDS[key]
    if key.startswith(_GAIN_PREFIXES) or key.split("_")[-1] in ("kp", "kd"):
        return _GAIN
    for suffix, bound in SUFFIX_BOUNDS:
        if key.endswith(suffix):
            return bound
    return None


def check_value(key: str, value: Any) -> None:
    """Raise :class:`BadParameterValue` unless ``value`` is allowed for ``key``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return  # bools parse or not; strings (object names, files) are checked where loaded
    if not math.isfinite(value):
        raise BadParameterValue(key, value, "a finite number")
    bound = bound_of(key)
    if bound is not None and not bound.admits(float(value)):
        raise BadParameterValue(key, value, bound.text())


def check_params(params: Mapping[str, Any], keys: Iterable[str] | None = None) -> None:
    """Check ``params`` (resolved, typed values): every key in ``keys`` (default: all).

    Cross-checks between keys come after the single ones (e.g. a randomized friction range
    with lo > hi)."""
    for key in (params if keys is None else keys):
        check_value(key, params[key])
    lo, hi = params.get("rand_friction_lo"), params.get("rand_friction_hi")
    if isinstance(lo, (int, float)) and isinstance(hi, (int, float)) and lo > hi:
        raise BadParameterValue("rand_friction_lo", lo, f"<= rand_friction_hi = {hi!r}")


def check_settings(max_time_s: float, max_allowed_s: float) -> None:
    """Check a per-trial simulated-time limit [s]: finite, in (0, max_allowed_s]."""
    if not (isinstance(max_time_s, (int, float)) and math.isfinite(max_time_s)
            and 0.0 < max_time_s <= max_allowed_s):
        raise BadParameterValue("max_time_s", max_time_s, f"(0, {max_allowed_s:g}] s")
