"""A behavior parameter, declared once: its group, meaning, unit and bounds (:func:`param`).

The parameter dataclasses of the behaviors (controllers/behaviors) and the parameter blocks the
templates declare for the pieces they build (controllers/templates) are written with it; the
``--set`` validation table is derived from it (pedictl.execution.validate).
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = ["GROUPS", "declared_bounds", "grouped_params", "param"]

#: Parameter groups of a behavior's parameter dataclass (field metadata "group"); "mismatch":
#: how the simulated robot departs from the model the controller was designed on.
GROUPS = ("targets", "gains", "settings", "randomization", "mismatch")


def param(default: Any, group: str, doc: str = "", *, bounds: tuple[float, float] | None = None,
          lo_open: bool = False) -> Any:
    """A behavior parameter's dataclass field, declared once: its group (targets, gains,
    settings, randomization), its meaning (``doc``, the unit in brackets or in the name's
    suffix) and, where physics or the machine gives one, the closed interval of values a robot
    can be run with (``bounds``, in the parameter's unit; ``lo_open`` excludes the low end).
    ``--set`` and campaign overrides are checked against it (pedictl.execution.validate; a
    parameter without bounds gets its unit suffix's). Success criteria are not parameters:
    they live in the criteria objects."""
    if group not in GROUPS:
        raise ValueError(f"unknown parameter group {group!r}")
    if bounds is not None and not bounds[0] <= bounds[1]:
        raise ValueError(f"bounds {bounds} are empty")
    return dataclasses.field(default=default, metadata={"group": group, "doc": doc, "bounds": bounds,
                                                        "lo_open": lo_open})


def declared_bounds(params_cls: Any) -> dict[str, tuple[float, float, bool]]:
    """{name: (lo, hi, lo_open)} of the parameters of ``params_cls`` that declare bounds."""
    return {f.name: (*f.metadata["bounds"], f.metadata["lo_open"])
            for f in dataclasses.fields(params_cls) if f.metadata.get("bounds") is not None}


def grouped_params(p: Any) -> dict[str, dict[str, Any]]:
    """A parameter dataclass as {group: {name: value}} (fields without a group go to settings)."""
    out: dict[str, dict[str, Any]] = {g: {} for g in GROUPS}
    for f in dataclasses.fields(p):
        out[f.metadata.get("group", "settings")][f.name] = getattr(p, f.name)
    return out
