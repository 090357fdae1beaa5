"""Randomization profiles: what ``--randomize [PROFILE]`` draws per trial, from the trial's seed.

A profile is part of a case's configuration (the parameter ``randomize``, hashed and reported
with the others: two profiles are never pooled). Each is a set of components, drawn in this
order after the start perturbation (:func:`controllers.behaviors.takeoff.start_draws`), every
draw recorded with the trial (``params.draws``):

* ``placement`` (``--randomize`` alone): the object's placement (+-``rand_object_dx_m``), the
  ground and object friction (``rand_friction_lo``-``rand_friction_hi``) and a movable object's
  mass scale (+-``rand_mass_frac``), then the sensing error: the draws of ``--randomize`` before
  profiles existed, in the same order from the same stream (bit-identical trials).
* ``objects``: the object's geometry drawn from the range its kind's behaviors promise to handle
  (:data:`objects.variation.RANGES`, documented in docs/objects.md); the world is built from the
  drawn spec and the controller plans with it, as with a user's object file.
* ``lab``: the lab's departures from the model (:data:`LAB`), through the model-mismatch block:
  motor strength, robot mass, control latency, sensor noise at fixed levels, the object's mass,
  the ground's friction.
* ``all``: the three in that order. Where two draw the same quantity the later one's value is
  the world's (ground friction: ``lab``'s; object friction: ``objects``'s); mass scales multiply.

A case without an object (the hops) takes ``lab`` only. ``none`` (the default) draws nothing
but the start perturbation and the sensing error.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from robots.mismatch import Mismatch

#: Profile names, as ``--randomize`` and ``--set randomize=`` take them (``none``: no draws).
PROFILES = ("none", "placement", "objects", "lab", "all")
#: The profiles of a case without an object.
OBJECTLESS_PROFILES = ("none", "lab")
#: What each profile draws, in order.
COMPONENTS: dict[str, tuple[str, ...]] = {
    "none": (), "placement": ("placement",), "objects": ("objects",), "lab": ("lab",),
    "all": ("placement", "objects", "lab"),
}
#: Text read as a profile for compatibility with the former boolean ``randomize``.
_ALIASES = {"true": "placement", "1": "placement", "yes": "placement", "on": "placement",
            "false": "none", "0": "none", "no": "none", "off": "none", "": "none"}


class UnknownProfile(ValueError):
    """A ``randomize`` value that names no profile (``str(e)`` is one line)."""


def profile_name(value: Any) -> str:
    """The profile ``value`` names: a profile name, or the former boolean (True / "true" is
    ``placement``, False / "false" ``none``). Raises :class:`UnknownProfile`."""
    if isinstance(value, bool):
        return "placement" if value else "none"
    text = str(value).strip().lower()
    text = _ALIASES.get(text, text)
    if text not in PROFILES:
        raise UnknownProfile(f"{str(value)!r} is not a randomization profile; profiles: "
                             f"{', '.join(PROFILES[1:])} (or none)")
    return text


def components(value: Any) -> tuple[str, ...]:
    """The components profile ``value`` draws, in order."""
    return COMPONENTS[profile_name(value)]


@dataclasses.dataclass(frozen=True)
class LabRanges:
    """The ``lab`` profile: uniform draws [lo, hi] per trial, and the sensor noise it adds at
    fixed levels (sd, SI units).

    The noise levels are the order of the robot's sensors, not a measurement of one robot:
    a 14-bit absolute encoder's step is 3.8e-4 rad (sd 5e-4 rad taken), its angle differenced
    at 1 kHz and low-passed gives ~0.1 rad/s; an AHRS of the VN-100 class has ~0.1 deg (2 mrad)
    attitude noise and a gyro noise of a few mrad/s at 1 kHz; the body estimate 1 mm, 1 cm/s.
    Each adds (in quadrature) to the case's own ``noise_*`` setting."""

    motor_strength: tuple[float, float] = (0.85, 1.05)
    robot_mass_scale: tuple[float, float] = (0.92, 1.08)
    latency_ms: tuple[float, float] = (0.0, 3.0)  # whole control ticks of 1 ms, each equally likely
    object_mass_scale: tuple[float, float] = (0.8, 1.2)
    ground_friction: tuple[float, float] = (0.45, 1.0)
    noise: tuple[tuple[str, float], ...] = (
        ("noise_joint_rad", 5e-4), ("noise_joint_radps", 0.1), ("noise_imu_rad", 2e-3),
        ("noise_gyro_radps", 5e-3), ("noise_est_m", 1e-3), ("noise_est_mps", 0.01))


LAB = LabRanges()


def draw_lab(base: Mismatch, rng: np.random.Generator, control_dt_s: float = 0.001
             ) -> tuple[Mismatch, float, dict[str, float]]:
    """One trial's lab draws on top of the case's mismatch ``base``: scales multiply, latency
    ticks add, noise sds add in quadrature. Returns the mismatch, the ground friction and the
    draws (recorded; the drawn values, before composing with ``base``). The object's mass scale
    is drawn in every case, so the stream is one; without an object it changes nothing."""
    lab = LAB
    motor = float(rng.uniform(*lab.motor_strength))
    mass = float(rng.uniform(*lab.robot_mass_scale))
    lo, hi = (int(round(v * 1e-3 / control_dt_s)) for v in lab.latency_ms)
    ticks = int(rng.integers(lo, hi + 1))
    obj_mass = float(rng.uniform(*lab.object_mass_scale))
    mu = float(rng.uniform(*lab.ground_friction))
    noise = {k: math.hypot(getattr(base, k), sd) for k, sd in lab.noise}
    mm = dataclasses.replace(base, motor_strength=base.motor_strength * motor,
                             robot_mass_scale=base.robot_mass_scale * mass,
                             object_mass_scale=base.object_mass_scale * obj_mass,
                             latency_ticks=base.latency_ticks + ticks, **noise)
    draws = {"lab.motor_strength": motor, "lab.robot_mass_scale": mass, "lab.latency_ticks": float(ticks),
             "lab.object_mass_scale": obj_mass, "ground_friction": mu}
    return mm, mu, draws


def least_ground_friction(p: Any) -> float:
    """The least ground friction the case's world may have under its profile (the QP's bound is
    capped by it: the controller never knows a trial's draw)."""
    comps = components(p.randomize)
    if "lab" in comps:
        return LAB.ground_friction[0]
    if "placement" in comps:
        return p.rand_friction_lo
    return p.ground_friction


def least_object_friction(p: Any, spec: Any) -> float:
    """The least friction the object's surface may have under the case's profile: with
    ``placement`` the draws' lower bound ``rand_friction_lo``, unless ``objects`` drew the object
    (its friction then known to the controller, as from a file); else the spec's
    ``surface.lateral_friction``. With :func:`least_ground_friction` it caps the QP's friction
    bound: a bound above the world's friction lets the QP ask for forces the toes cannot hold."""
    comps = components(p.randomize)
    if "placement" in comps and "objects" not in comps:
        return p.rand_friction_lo
    return float(spec.p("surface.lateral_friction"))


__all__ = ["COMPONENTS", "LAB", "LabRanges", "OBJECTLESS_PROFILES", "PROFILES", "UnknownProfile", "components",
           "draw_lab", "least_ground_friction", "least_object_friction", "profile_name"]
