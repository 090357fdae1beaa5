"""The crouch and the pitch-decoupled double-stance leap DSG (paper section 3.2, eqs. 4-5), a
graph fragment shared by every behavior that starts with one (hop, mount):

    CROUCH (1,1) --settled--> DSG (1,1) --G_DSG_A (5)------------> <next>
                               ├ stroke_end ---------------------> <next>
                               └ early_liftoff ------------------> <next>

CROUCH: the stance P-D holds the start height, levels the body. DSG: the floating-torso
template (eq. 4) on the COM's velocity; guard (5) on the COM's velocity too, fired at the
target's centre (``aim_zd_mps`` = 0) so that the state at real lift-off, a few ms later, is
still inside the basin (see docs/architecture.md, the take-off hand-over, and docs/experiments/hop-mount-campaigns.md).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any, Callable

import numpy as np

from controllers.behaviors.base import MismatchParams, param
from controllers.behaviors.randomization import components, draw_lab, profile_name
from controllers.guards import Basin, Liftoff, StrokeEnd, Timeout
from controllers.hybrid import Mode, Tick, Transition
from controllers.templates.floating_torso import FloatingTorso, FTGains
from controllers.templates.stance import StanceGains, StancePD
from robots.backend import Scene, SceneObject
from robots.minitaur import constants as C

CROUCH_GAINS = StanceGains(kz=200.0, dz=30.0, kx=0.0, dx=20.0, kphi=900.0, dphi=60.0)


@dataclasses.dataclass
class TakeoffParams(MismatchParams):
    """Targets of the DSG take-off, its gains and the start state (SI units); the world's model
    mismatch (:class:`MismatchParams`, put into the scene by :func:`object_scene` and the hop)."""

    # Take-off targets (DSG, eq. 4): bounded by the machine's reach, not the paper's values.
    xd_target_mps: float = param(0.65, "targets", bounds=(-2.0, 2.0))
    zd_target_mps: float = param(1.5, "targets", bounds=(0.0, 3.0))
    phi_target_rad: float = param(0.0, "targets", bounds=(-0.6, 0.6))
    zdd_target_mps2: float = param(13.0, "targets", "eq. 4's constant vertical acceleration", bounds=(0.0, 40.0))
    eps_phi_rad: float = param(0.05, "targets", "eq. 5's basin half-widths", bounds=(0.0, 1.0), lo_open=True)
    eps_x_mps: float = param(0.1, "targets", bounds=(0.0, 2.0), lo_open=True)
    eps_z_mps: float = param(0.1, "targets", bounds=(0.0, 2.0), lo_open=True)
    # The hand-over: guard (5) also waits for zd >= zd* + aim (aim = -eps_z: eq. 5 alone, which
    # fires at the basin's edge), judged on the whole robot's COM (the templates' state).
    handover_aim_zd_mps: float = param(0.0, "gains")
    kp_phi: float = param(4900.0, "gains", "eq. 4 pitch P [1/s^2]")
    kd_phi: float = param(140.0, "gains", "eq. 4 pitch D [1/s]")
    kp_x: float = param(60.0, "gains", "eq. 4 horizontal-velocity P [1/s]")
    mu: float = param(0.5, "gains", "the QP's friction bound", bounds=(0.0, 3.0), lo_open=True)
    # A margin kept in DSG (each off by default: eq. 4 as written). The friction bound below the
    # least ground the behavior promises; z_ddot* closed on zd; F_x within the friction cone.
    takeoff_mu: float | None = param(None, "gains", "DSG's friction bound (None: mu) [-]", bounds=(0.0, 3.0),
                                     lo_open=True)
    takeoff_kz: float = param(0.0, "gains", "DSG's vertical-speed feedback on eq. 4's z_ddot* [1/s] (0: none)",
                              bounds=(0.0, 200.0))
    takeoff_fx_cone: bool = param(False, "gains", "DSG asks for F_x within its friction bound times F_z")
    # pybullet silently ignores a friction that is not positive: refused instead.
    ground_friction: float = param(1.0, "settings", "the world's toe-ground friction", bounds=(0.0, 3.0), lo_open=True)
    crouch_extension_m: float = param(0.117, "settings", bounds=(C.R_MIN_M, C.R_USABLE_MAX_M))
    settle_s: float = param(0.4, "settings")
    # Per-trial start perturbation half-widths (uniform draws from the trial's seed).
    perturb_x_m: float = param(0.005, "randomization", bounds=(0.0, 0.1))
    perturb_pitch_rad: float = param(0.01, "randomization", bounds=(0.0, 0.3))
    perturb_yaw_rad: float = param(0.01, "randomization", bounds=(0.0, 0.5))
    perturb_extension_m: float = param(0.003, "randomization", bounds=(0.0, 0.02))
    # The per-trial world draws (controllers.behaviors.randomization): none, placement, objects,
    # lab or all; a case without an object takes none or lab.
    randomize: str = param("none", "randomization", "randomization profile (--randomize [PROFILE])")

    def __post_init__(self) -> None:
        self.randomize = profile_name(self.randomize)  # the former boolean reads as before

    def ft_gains(self) -> FTGains:
        return FTGains(kp_phi=self.kp_phi, kd_phi=self.kd_phi, kp_x=self.kp_x)

    def basin_targets(self) -> tuple[float, float, float]:
        return self.phi_target_rad, self.xd_target_mps, self.zd_target_mps

    def basin_eps(self) -> tuple[float, float, float]:
        return self.eps_phi_rad, self.eps_x_mps, self.eps_z_mps


@dataclasses.dataclass
class PlacementParams:
    """An object behavior's sensing error and ``--randomize placement``'s draws (uniform, per
    trial; :func:`object_scene`): the controller senses the placement (with ``sense_error_m``),
    never the friction or the mass."""

    sense_error_m: float = param(0.005, "randomization", "+- error of the sensed object placement (drawn per trial)",
                                 bounds=(0.0, 0.05))
    rand_object_dx_m: float = param(0.02, "randomization")
    rand_friction_lo: float = param(0.4, "randomization", bounds=(0.0, 3.0), lo_open=True)
    rand_friction_hi: float = param(0.8, "randomization", bounds=(0.0, 3.0), lo_open=True)


#: Where plots find the basin's targets and half-widths in a trial's params.
BASIN_KEYS = {"phi": ["targets.phi_target_rad", "targets.eps_phi_rad"],
              "xd": ["targets.xd_target_mps", "targets.eps_x_mps"],
              "zd": ["targets.zd_target_mps", "targets.eps_z_mps"]}


def start_draws(p: TakeoffParams, rng: np.random.Generator) -> dict[str, float]:
    """The start perturbation of one trial (recorded with it)."""
    return {
        "start_x_m": float(rng.uniform(-p.perturb_x_m, p.perturb_x_m)),
        "start_pitch_rad": float(rng.uniform(-p.perturb_pitch_rad, p.perturb_pitch_rad)),
        "start_yaw_rad": float(rng.uniform(-p.perturb_yaw_rad, p.perturb_yaw_rad)),
        "start_extension_m": p.crouch_extension_m + float(rng.uniform(-p.perturb_extension_m, p.perturb_extension_m)),
    }


def object_scene(p: Any, spec: Any, x_nominal: Callable[[Any], float], rng: np.random.Generator,
                 movable: bool = True, **scene_kw: Any) -> tuple[Scene, dict[str, float], float, Any]:
    """A trial's world with one object, drawn from ``rng`` in this order: the start
    perturbation; with the ``placement`` component of ``p.randomize`` the object's placement
    (+-rand_object_dx_m), ground and object friction and (``movable``) mass; the controller's
    sensing error of the placement; with ``objects`` the object's geometry
    (:func:`objects.variation.draw_object`); with ``lab`` the lab's mismatch
    (:func:`controllers.behaviors.randomization.draw_lab`). ``x_nominal(spec)``: where the
    object's centre stands for the robot at x = 0 [m] (it follows the drawn geometry).

    Returns the scene, the draws (recorded), the object's *sensed* x [m], which the controller
    plans with (it never knows the friction or the mass), and the spec the world is built from
    (``spec`` itself unless ``objects`` drew a new one: the controller then plans with it)."""
    comps = components(p.randomize)
    draws = start_draws(p, rng)
    ground_mu = p.ground_friction
    dx, mass, obj_mu = 0.0, 1.0, None
    if "placement" in comps:
        dx = float(rng.uniform(-p.rand_object_dx_m, p.rand_object_dx_m))
        ground_mu = float(rng.uniform(p.rand_friction_lo, p.rand_friction_hi))
        obj_mu = float(rng.uniform(p.rand_friction_lo, p.rand_friction_hi))
        draws.update(object_dx_m=dx, ground_friction=ground_mu, object_friction=obj_mu)
        if movable:
            mass = float(rng.uniform(1.0 - p.rand_mass_frac, 1.0 + p.rand_mass_frac))
            draws["object_mass_scale"] = mass
    err = float(rng.uniform(-p.sense_error_m, p.sense_error_m))
    draws["object_sense_error_m"] = err
    if "objects" in comps:
        from objects.variation import draw_object

        spec, geometry = draw_object(spec, rng)
        draws.update(geometry)
        if obj_mu is not None:  # the drawn spec's friction is the world's (the later draw)
            obj_mu = None
            draws["object_friction"] = float(spec.p("surface.lateral_friction"))
    mismatch = p.mismatch()
    if "lab" in comps:
        mismatch, ground_mu, lab = draw_lab(mismatch, rng)
        draws.update(lab)
    x_m = x_nominal(spec) + dx
    obj = SceneObject(spec, x_m, mass_scale=mass, lateral_friction=obj_mu)
    start = {k: draws[k] for k in ("start_x_m", "start_pitch_rad", "start_yaw_rad", "start_extension_m")}
    scene = Scene(ground_friction=ground_mu, objects=[obj], mismatch=mismatch, **start, **scene_kw)
    return scene, draws, x_m + err, spec


def behavior_object_scene(b: Any, rng: np.random.Generator, x_nominal: Callable[[Any], float],
                          pick_first: bool = False, **kw: Any) -> tuple[Scene, dict[str, float], float]:
    """:func:`object_scene` for behavior ``b`` (its ``p`` and ``spec``), ``b.respec``-ed for a drawn
    object. ``pick_first``: ``b``'s parameters depend on the object (a setting picked by it), so
    under ``objects`` a first pass on a copy of the stream learns the object and ``b`` is rebuilt
    for it before anything is drawn with its parameters (the start, the placement); the stream
    itself is unchanged. Returns the scene, the draws and the object's sensed x [m]."""
    if pick_first and "objects" in components(b.p.randomize):
        b.respec(object_scene(b.p, b.spec, x_nominal, copy.deepcopy(rng), **kw)[3])
    scene, draws, x_sensed, spec = object_scene(b.p, b.spec, x_nominal, rng, **kw)
    if spec is not b.spec:
        b.respec(spec)
    return scene, draws, x_sensed


class _EntryHeight:
    """The body height at the mode's entry (the crouch holds it)."""

    def __init__(self) -> None:
        self.z = 0.0

    def reset(self, k: Tick) -> None:
        self.z = k.s.z


def crouch_mode() -> Mode:
    """CROUCH (1,1): the stance P-D holding the body at its entry height, level."""
    z0 = _EntryHeight()
    crouch = StancePD(CROUCH_GAINS, z=lambda k: z0.z, phi=lambda k: 0.0, on_reset=z0.reset)
    return Mode("CROUCH", "(1,1)", [crouch], description="settle on the ground, crouched")


def takeoff_fragment(p: TakeoffParams, next_mode: str, prediction: Any = None,
                     xd_target: Callable[[], float] | None = None) -> tuple[list[Mode], list[Transition]]:
    """CROUCH and DSG, with DSG's three ways out into ``next_mode``; ``prediction`` rides on
    guard (5)'s edge; ``xd_target()`` [m/s] replaces the fixed xd* when the behavior chooses it
    per trial (e.g. from the sensed object placement)."""
    xd = xd_target or (lambda: p.xd_target_mps)
    mu = p.takeoff_mu
    ft = FloatingTorso(lambda k: (p.phi_target_rad, xd(), p.zdd_target_mps2), p.ft_gains(), mu=mu,
                       kz=p.takeoff_kz,
                       fx_cone=((p.mu if mu is None else mu) if p.takeoff_fx_cone else None))
    modes = [
        crouch_mode(),
        Mode("DSG", "(1,1)", [ft], description="double-stance leap, eq. 4 (FT)"),
    ]
    edges = [
        Transition("CROUCH", "DSG", Timeout(p.settle_s, "settled")),
        Transition("DSG", next_mode, Basin(lambda k: (p.phi_target_rad, xd(), p.zd_target_mps), *p.basin_eps(),
                                           aim_zd_mps=p.handover_aim_zd_mps).named("G_DSG_A"), prediction),
        Transition("DSG", next_mode, StrokeEnd()),
        Transition("DSG", next_mode, Liftoff(after_s=0.02, name="early_liftoff")),
    ]
    return modes, edges
