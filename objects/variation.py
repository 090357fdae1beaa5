"""Objects drawn from a range: the geometry each kind's behaviors promise to handle.

``--randomize objects`` draws, per trial, the keys of :data:`RANGES` for the object's kind
(uniform, in the table's order) and rebuilds the spec from them (:func:`draw_object`); the
world is generated from the drawn spec as from a user's object file. Keys that must follow
the drawn ones to keep the object buildable are derived, not drawn (:func:`_derived`): the
stool's casters keep their distance inside the basin's rim, and a caster wheel shrinks when a
lower basin floor or shelf leaves it no room under the plate (5 mm kept, as the cross-check
asks).
"""

from __future__ import annotations

from typing import Any

from objects.model import ObjectSpec

#: kind -> dotted key -> (lo, hi): the promised range (docs/objects.md, "Objects drawn from a range").
RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "stool": {"base.radius_m": (0.15, 0.25), "base.floor_top_m": (0.04, 0.09),
              "base.rim_height_m": (0.01, 0.035), "surface.lateral_friction": (0.5, 0.9)},
    "cart": {"lower.top_m": (0.06, 0.13), "lower.lip_height_m": (0.02, 0.07),
             "surface.lateral_friction": (0.5, 0.9)},
    "box": {"box.height_m": (0.20, 0.32), "box.length_m": (0.5, 0.8), "surface.lateral_friction": (0.5, 0.9)},
}

#: Room kept between a caster wheel's top and the plate's underside [m] (the model's cross-check).
_FORK_ROOM_M = 0.005


def _derived(spec: ObjectSpec, drawn: dict[str, float]) -> dict[str, float]:
    """The keys that follow the drawn ones (see the module docstring)."""
    out: dict[str, float] = {}
    if spec.kind == "stool":
        dr = drawn["base.radius_m"] - spec.p("base.radius_m")
        out["casters.radius_m"] = spec.p("casters.radius_m") + dr
        room = drawn["base.floor_top_m"] - spec.p("base.thickness_m") - _FORK_ROOM_M
    elif spec.kind == "cart":
        room = drawn["lower.top_m"] - spec.p("lower.thickness_m") - _FORK_ROOM_M
    else:
        return out
    if spec.p("casters.wheel_radius_m") > room:
        out["casters.wheel_radius_m"] = room
    return out


def draw_object(spec: ObjectSpec, rng: Any) -> tuple[ObjectSpec, dict[str, float]]:
    """``spec`` with its kind's :data:`RANGES` keys drawn from ``rng`` (uniform, table order) and
    the keys that follow them derived; returns the new spec and {``object.KEY``: value} of the
    drawn and derived keys (recorded with the trial)."""
    drawn = {key: float(rng.uniform(lo, hi)) for key, (lo, hi) in RANGES[spec.kind].items()}
    values = {**drawn, **_derived(spec, drawn)}
    return spec.with_overrides(values), {f"object.{k}": v for k, v in values.items()}


__all__ = ["RANGES", "draw_object"]
