"""Range checks of case parameters (``--set KEY=VALUE``, campaign-file overrides).

:meth:`pedictl.execution.catalog.Case.resolve` checks that a key exists and that its text parses as the
parameter's type; this module checks that the *value* is one a robot can be run with: finite,
and inside physical bounds, before a run starts (nothing is written for a refused value).
``nan`` parses as a float and ``-5`` as a friction, but pybullet silently ignores a friction
that is not positive and a NaN crouch makes every state NaN: recorded as "the value used",
either would be a lie in the database.

Bounds are declared with each parameter where the physics gives one (leg stroke, friction, the
machine's speed range: ``param(..., bounds=...)`` in the behavior's parameter dataclass, read
here by :func:`bounds_of_params`) and otherwise per unit suffix (``_m``, ``_s``, ``_rad``, ...).
A parameter of a type other than float/int/bool (the mount's ``object``) is checked where it is
loaded.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any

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


def bounds_of_params(params_cls: Any, prefix: str = "") -> dict[str, Bound]:
    """The bounds a behavior's parameter dataclass declares with ``param(..., bounds=...)``
    (controllers.behaviors.base), as :class:`Bound` in each parameter's unit, keyed
    ``prefix + name``."""
    from controllers.behaviors.base import declared_bounds

    return {prefix + name: Bound(lo, hi, unit_of(name), lo_open)
            for name, (lo, hi, lo_open) in declared_bounds(params_cls).items()}


def unit_of(key: str) -> str:
    """The unit the house writes in a parameter's name suffix ("" when there is none)."""
    for suffix, bound in SUFFIX_BOUNDS:
        if key.endswith(suffix):
            return bound.unit
    return ""


def bound_of(key: str, declared: Mapping[str, Bound] | None = None) -> Bound | None:
    """The bound that applies to parameter ``key``: the one its declaration gives
    (``declared``, e.g. a case's :attr:`bounds`), else its gain or unit suffix's (None: only
    finiteness is checked)."""
    if declared and key in declared:
        return declared[key]
    if key.startswith(_GAIN_PREFIXES) or key.split("_")[-1] in ("kp", "kd"):
        return _GAIN
    for suffix, bound in SUFFIX_BOUNDS:
        if key.endswith(suffix):
            return bound
    return None


def check_value(key: str, value: Any, declared: Mapping[str, Bound] | None = None) -> None:
    """Raise :class:`BadParameterValue` unless ``value`` is allowed for ``key``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return  # bools parse or not; strings (object names, files) are checked where loaded
    if not math.isfinite(value):
        raise BadParameterValue(key, value, "a finite number")
    bound = bound_of(key, declared)
    if bound is not None and not bound.admits(float(value)):
        raise BadParameterValue(key, value, bound.text())


def check_params(params: Mapping[str, Any], keys: Iterable[str] | None = None,
                 declared: Mapping[str, Bound] | None = None) -> None:
    """Check ``params`` (resolved, typed values): every key in ``keys`` (default: all), against
    the bounds the parameters declare (``declared``) or their suffix's.

    Cross-checks between keys come after the single ones (e.g. a randomized friction range
    with lo > hi)."""
    for key in (params if keys is None else keys):
        check_value(key, params[key], declared)
    lo, hi = params.get("rand_friction_lo"), params.get("rand_friction_hi")
    if isinstance(lo, (int, float)) and isinstance(hi, (int, float)) and lo > hi:
        raise BadParameterValue("rand_friction_lo", lo, f"<= rand_friction_hi = {hi!r}")


def check_settings(max_time_s: float, max_allowed_s: float) -> None:
    """Check a per-trial simulated-time limit [s]: finite, in (0, max_allowed_s]."""
    if not (isinstance(max_time_s, (int, float)) and math.isfinite(max_time_s)
            and 0.0 < max_time_s <= max_allowed_s):
        raise BadParameterValue("max_time_s", max_time_s, f"(0, {max_allowed_s:g}] s")
