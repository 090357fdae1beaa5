"""The catalog of cases: a case name -> (behavior, parameters).

A case is what a researcher asks for on the command line (``pedictl run hop-level``); it
fixes the behavior and its targets. Targets are the paper's (section 4) where it gives them.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

from controllers.behaviors.base import Behavior
from controllers.behaviors.hop import Hop, HopParams


class UnknownCase(KeyError):
    """No case of that name; carries the valid names."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.name = name
        self.valid = sorted(CASES)

    def __str__(self) -> str:
        return f"unknown case {self.name!r}; valid cases: {', '.join(self.valid)}"


@dataclasses.dataclass(frozen=True)
class Case:
    """A named, fully parameterised behavior instance."""

    name: str
    description: str
    make: Callable[[], Behavior]
    params: dict[str, Any]


def _hop(name: str, description: str, **targets: float) -> Case:
    params = dataclasses.asdict(HopParams(**targets))
    return Case(name, description, lambda: Hop(HopParams(**targets)), params)


CASES: dict[str, Case] = {
    c.name: c
    for c in (
        _hop("hop-level", "DSG leap to (xd*, zd*, phi*) = (0.65 m/s, 1.5 m/s, 0) and land",
             xd_target_mps=0.65, zd_target_mps=1.5, phi_target_rad=0.0),
        _hop("hop-pitch", "DSG leap to (0.65 m/s, 1.5 m/s, +0.2 rad) and land",
             xd_target_mps=0.65, zd_target_mps=1.5, phi_target_rad=0.2),
        _hop("hop-steep", "DSG leap to (0.65 m/s, 1.6 m/s, +0.2 rad) and land (the cart's take-off)",
             xd_target_mps=0.65, zd_target_mps=1.6, phi_target_rad=0.2),
        # z_ddot* = 15 m/s^2: the stroke (crouch 0.117 m to ~0.29 m) is too short for
        # z_dot* = 2.0 m/s at the default 13 m/s^2.
        _hop("hop-high", "DSG leap to (1.1 m/s, 2.0 m/s, 0) and land (the leap's hardest take-off)",
             xd_target_mps=1.1, zd_target_mps=2.0, phi_target_rad=0.0, zdd_target_mps2=15.0),
    )
}


def get_case(name: str) -> Case:
    """The case called ``name`` (:class:`UnknownCase` lists the valid names)."""
    try:
        return CASES[name]
    except KeyError:
        raise UnknownCase(name) from None
