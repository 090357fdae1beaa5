"""The catalog of cases: a case name -> (behavior, parameters).

A case is what a researcher asks for on the command line (``pedictl run hop-level``); it
fixes the behavior and its targets. Targets are the paper's (section 4) where it gives them.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Sequence

from controllers.behaviors.base import Behavior
from controllers.behaviors import hop as hop_module
from controllers.behaviors import mount as mount_module
from controllers.behaviors.hop import Hop, HopParams
from controllers.behaviors.mount import Mount, MountParams
from controllers.behaviors.leap import Leap, LeapParams
from controllers.behaviors.dismount import Dismount, DismountParams
from controllers.behaviors.push import Push, PushParams
from controllers.behaviors.randomization import OBJECTLESS_PROFILES, PROFILES, UnknownProfile, profile_name
from controllers.behaviors.task import Task
from pedictl.execution.validate import bounds_of_params
from robots.mismatch import FIELDS as MISMATCH_FIELDS


class UnknownCase(KeyError):
    """No case of that name; carries the valid names."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.name = name
        self.valid = sorted(CASES)

    def __str__(self) -> str:
        return f"unknown case {self.name!r}; valid cases: {', '.join(self.valid)}"


class BadOverride(ValueError):
    """A ``--set KEY=VALUE`` that names no parameter of the case or has a bad value."""


@dataclasses.dataclass(frozen=True)
class Case:
    """A named, fully parameterised behavior instance.

    make(overrides) builds a fresh behavior (one per trial); ``params`` are the defaults of
    the case, ``resolve(overrides)`` the parameters a run will actually use.
    """

    name: str
    description: str
    make: Callable[..., Behavior]
    params: dict[str, Any]
    #: Names that were (or look like) parameters but are success criteria of the behavior.
    criteria: dict[str, str] = dataclasses.field(default_factory=dict)
    #: The bounds the parameters declare (validate.Bound per key), read from their dataclasses.
    bounds: dict[str, Any] = dataclasses.field(default_factory=dict)
    #: Optional parameters (declared with default None: "derived" or "the case's"): floats
    #: when set, ``none`` restores the derived value.
    optional: frozenset[str] = frozenset()
    #: The randomization profiles the case takes (``randomize``; a case without an object: lab).
    profiles: tuple[str, ...] = PROFILES
    #: The per-trial limit of simulated time [s] a run of the case takes unless given one: a
    #: trial that reaches it is truncated (a rearrangement task runs for ~15 s).
    max_time_s: float = 6.0

    def resolve(self, overrides: dict[str, str] | None = None) -> dict[str, Any]:
        """The case's parameters with ``overrides`` (text values, as typed) applied."""
        out = dict(self.params)
        for key, text in (overrides or {}).items():
            if key in self.criteria:
                raise BadOverride(f"{key} is part of the success criterion {self.criteria[key]!r} of {self.name}; "
                                  "criteria are fixed per behavior version and cannot be set")
            if key not in out:
                raise BadOverride(f"{self.name} has no parameter {key!r}; parameters: {', '.join(sorted(out))}")
            if key == "randomize":
                out[key] = self._profile(text)
                continue
            optional = key in self.optional or out[key] is None
            kind = float if optional else type(out[key])
            try:
                out[key] = None if optional and str(text).strip().lower() == "none" else _parse(kind, text)
            except ValueError:
                raise BadOverride(f"{key}={text!r} is not a valid {kind.__name__}") from None
        return out


    def _profile(self, text: Any) -> str:
        """The randomization profile ``text`` names, if the case takes it (else BadOverride)."""
        try:
            name = profile_name(text)
        except UnknownProfile as exc:
            raise BadOverride(f"--randomize: {exc}") from None
        if name not in self.profiles:
            raise BadOverride(f"--randomize {name}: {self.name} has no object to randomize; "
                              f"its profiles: {', '.join(p for p in self.profiles if p != 'none')}")
        return name


def _optional(params_cls: Any) -> frozenset[str]:
    """The parameters of ``params_cls`` declared with default None."""
    return frozenset(f.name for f in dataclasses.fields(params_cls) if f.default is None)


def _parse(kind: type, text: Any) -> Any:
    """A parameter value from its text (or an already typed value)."""
    if not isinstance(text, str):
        return kind(text)
    if kind is bool:
        low = text.strip().lower()
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off"):
            return False
        raise ValueError(text)
    return float(text) if kind is float else kind(text)


def _hop(name: str, description: str, **targets: float) -> Case:
    params = dataclasses.asdict(HopParams(**targets))

    def make(overrides: dict[str, Any] | None = None) -> Behavior:
        return Hop(HopParams(**{**params, **(overrides or {})}))

    return Case(name, description, make, params, hop_module.CRITERION_KEYS, bounds_of_params(HopParams), _optional(HopParams),
                OBJECTLESS_PROFILES)


#: The cart mount's flight by the cart's clear height (its lip's top above the floor) when the cart
#: is not the catalog's (an object file, a cart drawn by ``--randomize objects``): (the highest clear
#: height [m] it is used for, the setting's name, what it sets over the case's targets). A taller
#: lip needs the hips higher and further on as the toes come down (the outboard lower links met the
#: lip's inner edge) and a landing that stops the larger fall before the chassis reaches the lip.
#: Fitted on tuning seed 1670 (docs/experiments/mount-cart-tall-lips.md, "The table").
CART_FLIGHT_BY_CLEAR: tuple[tuple[float, str, dict[str, float]], ...] = (
    (0.13, "case", {}),
    (math.inf, "tall-lip", dict(zd_target_mps=1.75, zdd_target_mps2=17.0, land_kz=300.0, land_dz=35.0)),
)


def cart_flight_for_clear(clear_m: float) -> tuple[str, dict[str, float]]:
    """The setting (its name, what it sets) a cart with its lip's top at ``clear_m`` [m] takes
    (:data:`CART_FLIGHT_BY_CLEAR`)."""
    return next((name, sets) for highest, name, sets in CART_FLIGHT_BY_CLEAR if clear_m <= highest)


def _table_mount(base: dict[str, Any], given: dict[str, Any], spec: Any, own_object: str) -> Mount:
    """The mount of a case on object ``spec``, its ``setting_for(spec)`` the case's parameters
    ``base`` on the case's own object ``own_object`` (and on anything not a cart, and with
    ``flight_by_clear_height`` off); on another cart the flight its clear height picks
    (:func:`cart_flight_for_clear`), with the run's own overrides ``given`` on top."""
    from objects import load_object

    own_clear_m = load_object(own_object).clear_height_m

    def setting_for(spec: Any) -> tuple[str, MountParams]:
        if (not base["flight_by_clear_height"] or spec.kind != "cart"
                or abs(spec.clear_height_m - own_clear_m) < 1e-9):
            return "case", MountParams(**base)
        name, sets = cart_flight_for_clear(spec.clear_height_m)
        return name, MountParams(**{**base, **sets, **given})

    return Mount(setting_for(spec)[1], spec, setting_for=setting_for)


def _given_mount_keys(overrides: dict[str, Any] | None) -> dict[str, Any]:
    """A task's run overrides of its mount (``mount.KEY``), as the mount's own keys."""
    return {k[len("mount."):]: v for k, v in (overrides or {}).items() if k.startswith("mount.")}


def _mount(name: str, description: str, object_name: str, **targets: float) -> Case:
    params = {**dataclasses.asdict(MountParams(**targets)), "object": object_name}

    def make(overrides: dict[str, Any] | None = None) -> Behavior:
        from objects import load_object

        merged = {**params, **(overrides or {})}
        spec = load_object(merged.pop("object"))
        given = {k: v for k, v in (overrides or {}).items() if k != "object"}
        return _table_mount(merged, given, spec, object_name)

    return Case(name, description, make, params, mount_module.CRITERION_KEYS, bounds_of_params(MountParams), _optional(MountParams))


#: The setting a box's top picks when the box is not the case's own (an object file, or a box drawn
#: by ``--randomize objects``): (the highest top [m] it is used for, the case whose targets it
#: is). Fitted by the height sweep of docs/experiments/leap-targets-by-height.md, "The table".
LEAP_SETTING_BY_TOP: tuple[tuple[float, str], ...] = ((0.24, "leap-low-box"), (math.inf, "leap-high-box"))
_LEAP_TARGETS: dict[str, dict[str, Any]] = {}


def leap_setting_for_top(top_m: float) -> str:
    """The leap case whose targets a box with its top at ``top_m`` [m] takes (:data:`LEAP_SETTING_BY_TOP`)."""
    return next(case for highest, case in LEAP_SETTING_BY_TOP if top_m <= highest)


def _leap(name: str, description: str, object_name: str, **targets: Any) -> Case:
    """A leap case: its own targets on its own box; on any other box (an object file, a drawn box)
    the targets its top picks (:func:`leap_setting_for_top`), the run's overrides on top (those
    that differ from this case's defaults: a run passes only those to ``make``)."""
    _LEAP_TARGETS[name] = targets
    params = {**dataclasses.asdict(LeapParams(**targets)), "object": object_name}

    def make(overrides: dict[str, Any] | None = None) -> Behavior:
        from objects import load_object

        given = {k: v for k, v in (overrides or {}).items() if k != "object"}
        own_top = load_object(object_name).landing_height_m

        def setting_for(spec: Any) -> tuple[str, LeapParams]:
            top = spec.landing_height_m
            case = name if abs(top - own_top) < 1e-9 else leap_setting_for_top(top)
            return case, LeapParams(**{**dataclasses.asdict(LeapParams(**_LEAP_TARGETS[case])), **given})

        spec = load_object((overrides or {}).get("object", object_name))
        return Leap(setting_for(spec)[1], spec, setting_for=setting_for)

    return Case(name, description, make, params, {}, bounds_of_params(LeapParams), _optional(LeapParams))


#: The mount the dismount tasks start with, per object kind: the catalog's own mount cases' targets.
_MOUNT_FOR = {
    # The level mount's DSG margin and stiffer landing (see mount-stool-level below): on fresh seed
    # 1320, dismount-stool --randomize 57/60 with it against 51/60 on each of 1300 and 1301 without
    # (docs/experiments/dismount-robustness.md).
    "stool": dict(xd_target_mps=0.65, zd_target_mps=1.5, phi_target_rad=0.0, takeoff_mu=0.3,
                  takeoff_fx_cone=True, takeoff_kz=30.0, land_kz=200.0, land_dz=25.0),
    # mount-cart's, its DSG margin included: on fresh seed 1620 (campaigns/cart-task-margin.toml,
    # 60 trials a configuration) the cart dismounts gave placement 114/120 with it and 114/120
    # without, lab 106/120 with it and 57/120 without (docs/experiments/mount-lab-noise.md).
    "cart": dict(xd_target_mps=0.65, zd_target_mps=1.6, phi_target_rad=0.2, zdd_target_mps2=14.0,
                 approach_gap_m=0.185, cage_inset_m=0.045, takeoff_kz=40.0, takeoff_mu=0.34),
}


def _dismount(name: str, description: str, object_name: str, kind: str, **targets: Any) -> Case:
    """A dismount case: the task mount -> dismount on one object, in one world. Its parameters are
    the dismount's, ``object``, ``randomize`` and the model mismatch (both behaviors: one world),
    and the mount's as ``mount.KEY``."""
    mount_params = dataclasses.asdict(MountParams(**_MOUNT_FOR[kind]))
    for k in ("randomize", *MISMATCH_FIELDS):
        mount_params.pop(k)
    params: dict[str, Any] = {**dataclasses.asdict(DismountParams(**targets)), "object": object_name,
                              "randomize": "none", **{f"mount.{k}": v for k, v in mount_params.items()}}

    def make(overrides: dict[str, Any] | None = None) -> Behavior:
        from objects import load_object

        merged = {**params, **(overrides or {})}
        spec = load_object(merged.pop("object"))
        randomize = merged.pop("randomize")
        mp = {k[len("mount."):]: merged.pop(k) for k in list(merged) if k.startswith("mount.")}
        mp.update({k: merged[k] for k in MISMATCH_FIELDS})  # the mount builds the task's world
        mp["randomize"] = randomize
        mount = _table_mount(mp, _given_mount_keys(overrides), spec, object_name)
        return Task(name, [mount, Dismount(DismountParams(**merged), spec)])

    return Case(name, description, make, params, mount_module.CRITERION_KEYS,
                {**bounds_of_params(DismountParams), **bounds_of_params(MountParams, "mount.")},
                _optional(DismountParams) | {f"mount.{k}" for k in _optional(MountParams)})



def _rearrange(name: str, description: str, object_name: str, kind: str, **dismount_targets: Any) -> Case:
    """A rearrangement case: the task mount -> push -> dismount on one object, in one world. Its
    parameters are ``object``, ``randomize`` and the model mismatch (the task's world), and each
    behavior's own as ``mount.KEY``, ``push.KEY`` and ``dismount.KEY`` (``--set push.push_m=1.0``)."""
    shared = ("randomize", *MISMATCH_FIELDS)
    parts = {"mount": dataclasses.asdict(MountParams(**_MOUNT_FOR[kind])), "push": dataclasses.asdict(PushParams()),
             "dismount": dataclasses.asdict(DismountParams(**dismount_targets))}
    params: dict[str, Any] = {"object": object_name, "randomize": "none", **{k: parts["mount"][k] for k in MISMATCH_FIELDS}}
    for prefix, ps in parts.items():
        params.update({f"{prefix}.{k}": v for k, v in ps.items() if k not in shared})

    def make(overrides: dict[str, Any] | None = None) -> Behavior:
        from objects import load_object

        merged = {**params, **(overrides or {})}
        spec = load_object(merged["object"])
        world = {k: merged[k] for k in MISMATCH_FIELDS}
        of = {prefix: {k[len(prefix) + 1:]: v for k, v in merged.items() if k.startswith(prefix + ".")}
              for prefix in parts}
        mount = _table_mount({**of["mount"], **world, "randomize": merged["randomize"]},
                             _given_mount_keys(overrides), spec, object_name)
        return Task(name, [mount, Push(PushParams(**of["push"], **world), spec),
                           Dismount(DismountParams(**of["dismount"], **world), spec)])

    bounds = {**bounds_of_params(MountParams, "mount."), **bounds_of_params(PushParams, "push."),
              **bounds_of_params(DismountParams, "dismount.")}
    bounds.update({k: b for k, b in bounds_of_params(PushParams).items() if k in MISMATCH_FIELDS})
    optional = ({f"mount.{k}" for k in _optional(MountParams)} | {f"push.{k}" for k in _optional(PushParams)}
                | {f"dismount.{k}" for k in _optional(DismountParams)})
    # 30 s: a 0.5 m push takes ~7 s at ~0.08 m/s and the whole task ~15 s; a 1.5 m push ~27 s.
    return Case(name, description, make, params, mount_module.CRITERION_KEYS, bounds, frozenset(optional),
                max_time_s=30.0)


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
        # z_dot* = 2.0 m/s at the default 13 m/s^2. DSG's friction bound 0.4 (the hops' 0.3 is too
        # little forward force for 1.1 m/s within the stroke: 0/5 nominal, xd 0.16 m/s short).
        _hop("hop-high", "DSG leap to (1.1 m/s, 2.0 m/s, 0) and land (the leap's hardest take-off)",
             xd_target_mps=1.1, zd_target_mps=2.0, phi_target_rad=0.0, zdd_target_mps2=16.0, takeoff_mu=0.4),
        # The hop's DSG margin (friction bound 0.3, F_x within it, z_ddot* closed on zd) and a stiffer
        # landing height P-D (200/s^2, 25/s: with 10 % weaker motors the body sagged onto the rim):
        # under motors 0.9, ground 0.45 and 4 ticks 5/5 against 0/5 (tuning seed 402, pybullet; the
        # DSG alone 1/5), docs/experiments/emulator-mismatch.md. The pitched mounts take a margin of
        # their own (below): with this one their front shins touched the object (mount-stool-pitch
        # 1/5, mount-cart 0/5 nominal).
        _mount("mount-stool-level", "leap the front toes into the stool's basin, (0.65 m/s, 1.5 m/s, 0)",
               "stool", xd_target_mps=0.65, zd_target_mps=1.5, phi_target_rad=0.0,
               takeoff_mu=0.3, takeoff_fx_cone=True, takeoff_kz=30.0, land_kz=200.0, land_dz=25.0),
        # The pitched mounts' DSG margin (z_ddot* closed on zd, a lower friction bound; F_x not clamped):
        # found with pedictl tune under --randomize lab (stool: study seed 1540, cart: 1520; 12
        # candidates x 10 trials each), docs/experiments/mount-lab-noise.md.
        _mount("mount-stool-pitch", "leap into the stool's basin, (0.65 m/s, 1.5 m/s, +0.2 rad)",
               "stool", xd_target_mps=0.65, zd_target_mps=1.5, phi_target_rad=0.2, takeoff_kz=30.0, takeoff_mu=0.4),
        _mount("mount-cart", "leap over the low cart's lip onto its shelf, (0.65 m/s, 1.6 m/s, +0.2 rad)",
               # Lip 0.185 m ahead of the front hip: with the cart's 0.30 m half-length, L0 = 0.485 m.
               # With the take-off handed over at the basin's centre the body travels faster:
               # at 0.14-0.17 m the front shins hit the lip's top before the toes are over it,
               # at 0.20 m they graze its inner edge on landing; 0.18 and 0.19 mount 5/5.
               # z_ddot* = 14: at 13 one randomized take-off in 20 ran out of stroke before guard (5).
               # The toes aim 4.5 cm inside the 5.5 cm lip (2.5 cm on the stool's 2 cm rim): the
               # shank's lower links then clear the lip's inner edge on landing.
               # DSG's margin: kz 40 /s, friction bound 0.34 (with the level mount's F_x clamp and 0.3
               # the front shins touched the lip: 0/5 nominal).
               "low_cart", xd_target_mps=0.65, zd_target_mps=1.6, phi_target_rad=0.2, zdd_target_mps2=14.0,
               approach_gap_m=0.185, cage_inset_m=0.045, takeoff_kz=40.0, takeoff_mu=0.34),
        # Leap (section 4.3, Fig. 5): departures from the paper's numbers are documented in
        # docs/behaviors.md ("Leap") and recorded with every trial (params.departures).
        # QP friction bound 0.4: the least friction --randomize draws (0.4-0.8), so nominal and
        # randomized trials run the same controller. With the smaller horizontal forces DSG leaves
        # slower (xd ~0.75 m/s), hence the 0.55 m start and the pitch ramp from 0.07 s; phi* in DSS
        # steps -0.1 rad and ramps at -1 rad/s (about -0.2 rad at lift-off, the paper's value), so
        # the body flies A2 nose-down and the pairs land closer together; front legs 0.24 m in A2.
        _leap("leap-low-box", "two sequential leaps onto the low box (L1 0.22 m): DSG 1.0 m/s, DSS (0.9, 1.8) m/s",
              "low_box", xd_target_mps=1.0, zd_target_mps=1.9, phi_target_rad=0.2, zdd_target_mps2=14.0, mu=0.4,
              standoff_m=0.55, dsg_pitch_ramp_start_s=0.07, dsg_pitch_ramp_radps=5.0, ssg_push=False,
              dss0_equal_legs=False, dss0_z_m=0.24, dss0_phi_max_rad=0.72,
              dss_phi_offset_rad=-0.1, dss_pitch_rate_radps=-1.0,
              dss_xd_target_mps=0.9, dss_zd_target_mps=1.8, dss_zdd_target_mps2=18.0, a2_front_r_m=0.24),
        # High box: the paper's DSS targets (1.1, 2.0) m/s, reached on guard (5). DSS runs a motor at the
        # cap (3.5 N*m) every tick and needs ~21.3 J from its onset; what makes it available (docs/behaviors.md,
        # "Leap", each knob's ablation measured there): a deep DSS0 crouch at the pitch where both pairs are
        # 0.14 m long (~0.87 rad), entered keeping the first leap's forward speed (dss0_xd 0.8: at 0.3 guard
        # (5) never fired), the rear foothold 0.26 m behind the face when the body lands 0.24 m behind it and
        # moving with the body (rear_foothold_follow 1: a body landing forward kept a long rear leg and ran
        # DSS out of stroke; 0.5: the same), the first pair down carrying 0.6 mg, the DSS0 friction bound
        # 0.3, the stroke to r 0.29 m (R_USABLE_MAX_M), zdd* 20, guard (5) firing once zd* - 0.05 is reached
        # (inside the basin; at zd* 9 of 13 randomized failures ran out of stroke within 0.05 m/s of it).
        # phi* ramps at -1 rad/s so A2 lands below 0.5 rad (held: 9/10 landed tilted); the A2 rear legs land
        # at +0.3 rad. QP bound 0.4 (capped by the world's least friction), DSG's 0.37 and its front toes'
        # 0.35: DSG asks for more forward force than friction allows, so its toes run at the bound, and at
        # 0.4 on ground of 0.41-0.50 the front toes slid back 5-17 cm and the first leap lost its pitch rate.
        # Start 0.67 m. Measured: nominal 39/40 (seeds 0-7), randomized 191/200 (seeds 0-9, each >= 18/20).
        # Not met: the 2 cm corner clearance for the front lower links (0.1-0.8 cm in the DSS0 crouch;
        # the chassis and motors clear 2 cm in 225 of 230 successes): docs/behaviors.md, "Fourth attempt".
        _leap("leap-high-box", "two sequential leaps onto the high box (L1 0.32 m): DSG 1.0 m/s, DSS (1.1, 2.0) m/s",
              "high_box", xd_target_mps=1.0, zd_target_mps=2.6, phi_target_rad=0.2, zdd_target_mps2=26.0, mu=0.4,
              standoff_m=0.67, crouch_extension_m=0.10, dsg_pitch_ramp_start_s=0.07, dsg_pitch_ramp_radps=5.0,
              takeoff_mu=0.37, dsg_mu_front=0.35, ssg_push=False, front_land_dx_m=0.12, front_hover_until_rear=True,
              rear_reach_r_m=0.26, rear_foothold_m=0.26, rear_foothold_follow=1.0, rear_foothold_body_m=0.24,
              carry_share=0.6,
              handover_aim_zd_mps=-0.05,
              dss0_equal_legs=True, dss0_r_m=0.14, dss0_phi_max_rad=1.0, dss0_xd_mps=0.8, dss0_mu=0.3,
              dss_phi_offset_rad=0.0, dss_pitch_rate_radps=-1.0, dss_xd_target_mps=1.1, dss_zd_target_mps=2.0,
              dss_zdd_target_mps2=20.0, dss_stroke_m=0.29, a2_rear_land_angle_rad=0.3),
        # Dismount (section 4.2, Fig. 8): the task mount -> dismount from the mount's held grasp. The
        # front-hip limits are the paper's (L2 - 0.1 m shank rise, less a margin of 2 / 1 / 7 cm).
        _dismount("dismount-stool", "mount the stool, then release it and leap back (front hip under 0.35 m)",
                  "stool", "stool", front_hip_limit_m=0.35),
        _dismount("dismount-low-cart", "mount the low cart, then release it and leap back (front hip under 0.43 m)",
                  "low_cart", "cart", front_hip_limit_m=0.43),
        _dismount("dismount-high-cart", "mount the high cart, then release it and leap back (front hip under 0.55 m)",
                  "high_cart", "cart", front_hip_limit_m=0.55),
        # Rearrangement: the task mount -> push -> dismount; the push's gait is the
        # prototype study's fast gait (docs/experiments/rearrange.md).
        _rearrange("rearrange-stool", "mount the stool, push it 0.5 m along the heading, let it go there",
                   "stool", "stool", front_hip_limit_m=0.35),
        _rearrange("rearrange-low-cart", "mount the low cart, push it 0.5 m along the heading, let it go there",
                   "low_cart", "cart", front_hip_limit_m=0.43),
    )
}


def default_max_time(cases: Sequence[str]) -> float:
    """The per-trial limit [s] of a run of ``cases`` when none is given: the largest of theirs."""
    return max((CASES[c].max_time_s for c in cases if c in CASES), default=6.0)


def get_case(name: str) -> Case:
    """The case called ``name`` (:class:`UnknownCase` lists the valid names)."""
    try:
        return CASES[name]
    except KeyError:
        raise UnknownCase(name) from None
