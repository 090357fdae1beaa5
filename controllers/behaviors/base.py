"""What the runner needs from a behavior, and the declared behavior every module writes.

Like dm_control's Task, a behavior owns the episode's logic (its hybrid system, its start
state, its success criteria), never time (the runner's) nor the world (the backend's).

A :class:`DeclaredBehavior` is a short declaration: its modes (contact label + templates), its
edges (guard + prediction), its parameters and its criteria. Everything it declares with is
shared: templates (controllers/templates), guards (controllers/guards.py), predictions
(controllers/predictions.py), criteria (controllers/criteria.py), and one driver
(controllers/anchor.py), the only writer of motor torques.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import Any, Sequence

import numpy as np

from controllers.anchor import LegDriver
from controllers.criteria import Criterion, Judgement, TrialView, judge
from controllers.hybrid import HybridSystem, Mode, Region, Tick, Transition
from controllers.params import GROUPS, declared_bounds, grouped_params, param
from controllers.records import PredictionRecord, SegmentRecord, TransitionRecord, Trajectory
from robots.backend import Observation, Scene
from robots.mismatch import FIELDS as MISMATCH_FIELDS, Mismatch
from robots.sagittal import SagittalState

# param, declared_bounds, grouped_params and GROUPS live in controllers.params; re-exported here for the behaviors.
__all__ = ["GROUPS", "Behavior", "DeclaredBehavior", "Judgement", "MismatchParams", "declared_bounds", "grouped_params",
           "param"]


@dataclasses.dataclass
class MismatchParams:
    """The model-mismatch block every behavior's parameters carry (``--set motor_strength=0.9``
    on any case): the world's departure from the nominal robot, fixed per run and recorded with
    it; the controller never reads it. Meanings in :mod:`robots.mismatch`; defaults: none."""

    motor_strength: float = param(1.0, "mismatch", "motor torque scale, saturation included", bounds=(0.3, 1.5))
    robot_mass_scale: float = param(1.0, "mismatch", "every robot link's mass and inertia", bounds=(0.5, 2.0))
    object_mass_scale: float = param(1.0, "mismatch", "times the object's (randomised) mass scale", bounds=(0.5, 2.0))
    latency_ticks: int = param(0, "mismatch", "control ticks from a torque command to the motors",
                              bounds=(0, 50))
    noise_joint_rad: float = param(0.0, "mismatch", "encoder angle noise sd [rad]", bounds=(0.0, 0.05))
    noise_joint_radps: float = param(0.0, "mismatch", "encoder speed noise sd [rad/s]", bounds=(0.0, 2.0))
    noise_imu_rad: float = param(0.0, "mismatch", "IMU attitude noise sd [rad]", bounds=(0.0, 0.05))
    noise_gyro_radps: float = param(0.0, "mismatch", "IMU rate noise sd [rad/s]", bounds=(0.0, 1.0))
    noise_est_m: float = param(0.0, "mismatch", "state-estimate position noise sd [m]", bounds=(0.0, 0.05))
    noise_est_mps: float = param(0.0, "mismatch", "state-estimate velocity noise sd [m/s]",
                                 bounds=(0.0, 0.5))
    imu_pitch_bias_rad: float = param(0.0, "mismatch", "constant offset of the observed pitch [rad]",
                                     bounds=(-0.2, 0.2))

    def mismatch(self) -> Mismatch:
        """The block as the backend's :class:`robots.mismatch.Mismatch` (``Scene.mismatch``)."""
        return Mismatch(**{k: getattr(self, k) for k in MISMATCH_FIELDS})


class Behavior(abc.ABC):
    """A composed behavior as the runner sees it: scene, per-tick control, judge."""

    name: str = "abstract"
    system: HybridSystem
    #: The backend's engine_info() of the trial (set by the runner before reset): lets a
    #: judge name robot links from contact bitmasks.
    engine_info: dict[str, Any] = {}
    #: A task's behaviors, each judged on its own span (kept as the trial's segments); a single
    #: behavior has none.
    segments: Sequence[SegmentRecord] = ()

    @abc.abstractmethod
    def scene(self, rng: np.random.Generator) -> tuple[Scene, dict[str, float]]:
        """The trial's world and start state, perturbed reproducibly from ``rng``; also
        returns the draws (recorded with the trial)."""

    @abc.abstractmethod
    def reset(self, obs: Observation) -> None:
        """Start a new trial from the first observation."""

    @abc.abstractmethod
    def control(self, obs: Observation) -> Sequence[float]:
        """One control tick: guards, transitions, the mode's command; 8 motor torques [N*m]."""

    @property
    def done(self) -> bool:
        """The behavior reached a terminal mode."""
        return self.system.done

    def respec(self, spec: Any) -> None:
        """Rebuild for object ``spec`` (the geometry a task's first behavior drew, ``--randomize
        objects``): everything planned from the object, as ``Behavior(params, spec)`` plans it.
        For behaviors built as ``(params, spec, driver)``; others override it."""
        self.__init__(self.p, spec, self.driver)  # type: ignore[call-arg]

    def extra_channels(self) -> list[tuple[str, str]]:
        """(name, unit) of behavior-specific channels recorded each tick."""
        return []

    def extra_row(self) -> list[float]:
        """Values of :meth:`extra_channels` for this tick."""
        return []

    def next_segment(self, traj: Trajectory) -> bool:
        """Called by the runner when the behavior is :attr:`done`, with every tick recorded so
        far: True to go on in the same world (a task starts its next behavior), False to end
        the trial. A single behavior ends it."""
        return False

    @abc.abstractmethod
    def judge(self, traj: Trajectory, transitions: Sequence[TransitionRecord],
              predictions: Sequence[PredictionRecord], truncated: bool) -> Judgement:
        """Judge the trial from the recorded ground truth (never the controller's belief)."""

    def params(self) -> dict[str, Any]:
        """What this behavior instance was configured with (recorded)."""
        return {}


class DeclaredBehavior(Behavior):
    """A behavior declared as modes + edges + parameters + criteria.

    Subclasses define :meth:`graph` (modes, edges, initial mode) and :meth:`criteria`, and
    :meth:`scene`; the tick loop, the driver, the judge and the recorded description are here.
    A graph that composes leg sub-modes in parallel with the body's modes lists their
    :class:`controllers.hybrid.Region` objects in ``self.regions`` (set in :meth:`graph`)."""

    regions: Sequence[Region] = ()

    def __init__(self, params: Any, driver: LegDriver | None = None) -> None:
        self.p = params
        self.driver = driver or LegDriver(mu=getattr(params, "mu", 0.5))
        self.s = SagittalState()
        modes, edges, initial = self.graph()
        self.system = HybridSystem(modes, edges, initial, snapshot=self.snapshot, regions=self.regions)
        self._criteria = list(self.criteria())

    def extra_channels(self) -> list[tuple[str, str]]:
        """Each region's sub-mode per tick (its index into the region's phases, recorded in the
        graph's description)."""
        return [(f"region.{r.name}", "index") for r in self.system.regions]

    def extra_row(self) -> list[float]:
        return [float(r.index) for r in self.system.regions]

    # -- the declaration -------------------------------------------------------------------
    @abc.abstractmethod
    def graph(self) -> tuple[list[Mode], list[Transition], str]:
        """The mode graph: modes, edges, initial mode."""

    @abc.abstractmethod
    def criteria(self) -> Sequence[Criterion]:
        """The success criteria, each checked on the recorded ground truth."""

    def observe(self, v: TrialView) -> None:
        """Metrics that are not criteria (prediction errors, ...), filled into ``v.metrics``."""

    # -- the tick loop -----------------------------------------------------------------------
    def reset(self, obs: Observation) -> None:
        self.s.update(obs)
        self.driver.reset(obs)
        self.system.reset()

    def control(self, obs: Observation) -> Sequence[float]:
        self.s.update(obs)
        cmd = self.system.step(obs, self.s, obs.t_s)
        return self.driver.execute(cmd, obs, self.s)

    def logged_transition_state(self, v: TrialView, tr: TransitionRecord) -> dict[str, float]:
        """For a trial logged elsewhere (``pedictl import``): what this controller's guards would
        have recorded with transition ``tr`` (e.g. the basin's centre), from the log ``v`` and
        the parameters. The default asks each guard of ``tr.src``'s exits with an empty tick,
        right for targets fixed per case; a behavior whose targets move overrides it."""
        out: dict[str, float] = {}
        for e in self.system.edges.get(tr.src, []):
            out.update(e.guard.record(Tick()))
        return out

    def snapshot(self, k: Tick) -> dict[str, float]:
        """The controller's state recorded with each transition."""
        s = k.s
        return {"x": s.x, "z": s.z, "phi": s.phi, "xd": s.xd, "zd": s.zd, "phid": s.phid,
                "com_xd": s.com_xd, "com_zd": s.com_zd, "r_f": s.r_f, "r_r": s.r_r}

    # -- judging -----------------------------------------------------------------------------
    def judge(self, traj: Trajectory, transitions: Sequence[TransitionRecord],
              predictions: Sequence[PredictionRecord], truncated: bool) -> Judgement:
        v = TrialView(traj, transitions, predictions, truncated, self.engine_info)
        j = judge(self._criteria, v)
        self.observe(v)
        return j

    def params(self) -> dict[str, Any]:
        return {"behavior": self.name, **grouped_params(self.p),
                "criteria": {c.name: c.thresholds() for c in self._criteria},
                "graph": self.system.describe()}
