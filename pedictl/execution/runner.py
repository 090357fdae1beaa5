"""Runs trials: the runner owns time, the backend the world, the behavior the episode.

One trial: derive its seed from the run's seed, build its scene, reset the backend and the
behavior, then tick at the control rate until the behavior reaches a terminal mode (it is
*terminated* and judged), the time limit passes (*truncated*), or the backend fails
(*error*). Every trial is handed to ``on_trial`` as soon as it ends so the caller can commit
it in its own transaction.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Protocol

import numpy as np

from controllers.behaviors.base import Behavior
from controllers.criteria import peak_torque_frac
from pedictl.execution.recorder import Recorder
from pedictl.records import Outcome, TrialRecord
from robots.backend import Backend, BackendError, OperatorStop, SafetyStop


class NonFiniteState(RuntimeError):
    """The state went NaN (a numeric blow-up in the world or the controller)."""


def trial_seed(run_seed: int, index: int) -> int:
    """The seed of trial ``index`` of a run: independent streams via numpy's SeedSequence."""
    return int(np.random.SeedSequence([run_seed, index]).generate_state(1, dtype=np.uint64)[0] >> 1)


class TickTimer(Protocol):
    """What ``run_trial``'s optional ``profile`` is handed once per tick (implemented by
    :class:`pedictl.bench.profile.TickProfile`): ``perf_counter`` readings [s] at the tick's
    start, after its read, control, motor model and record, before and after its step, and its
    QP time [s] (0 when no QP ran this tick)."""

    def tick(self, t0: float, t_read: float, t_control: float, t_apply: float, t_record: float,
             t_step: float, t_end: float, qp_s: float) -> None: ...


@dataclasses.dataclass
class TrialSettings:
    """Per-trial limits: simulated time limit [s] and whether to keep the trajectory."""

    max_time_s: float = 6.0
    keep_trajectory: bool = True


def run_trial(
    backend: Backend,
    behavior: Behavior,
    case: str,
    index: int,
    seed: int,
    settings: TrialSettings | None = None,
    extra_params: dict | None = None,
    profile: TickTimer | None = None,
) -> TrialRecord:
    """Run one trial to its end and return its judged record (never raises on a backend
    failure: that becomes an ``error`` outcome; KeyboardInterrupt propagates).

    ``profile`` (``pedictl bench``): given, each tick's phase boundaries go to it; None (every
    ordinary run) costs one ``is None`` check per phase and changes nothing recorded."""
    settings = settings or TrialSettings()
    rng = np.random.default_rng(seed)
    scene, draws = behavior.scene(rng)
    scene.noise_seed = int(rng.integers(2**31))  # the backend's own noise, after the behavior's draws
    dt = backend.control_dt_s
    max_ticks = int(math.ceil(settings.max_time_s / dt)) + 1
    # A clocked backend's ticks follow the wall clock: a robot that lags repeats states, so its
    # trial ends on the robot's own time (obs.t_s), with room for the extra host ticks.
    clocked = backend.clocked
    max_rows = 2 * max_ticks if clocked else max_ticks
    rec = Recorder(max_rows, behavior.extra_channels())
    started = time.time()
    wall0 = time.perf_counter()
    truncated = False
    error: str | None = None
    stopped: str | None = None
    safety: str | None = None  # the robot's safety layer stopped it (a limit its motion tripped)
    loop_s = loop_cpu_s = float("nan")
    perf = time.perf_counter
    try:
        obs = backend.reset(scene)
        behavior.engine_info = backend.engine_info()
        behavior.reset(obs)
        driver = getattr(behavior, "driver", None)
        system = behavior.system
        loop0, cpu0 = perf(), time.process_time()
        truth = backend.truth
        no_wrench = (0.0, 0.0, 0.0)
        t_read = t_control = t_apply = t_step = 0.0
        last_qp = None  # the allocation result the profile last counted (a stale one ran no QP)
        for _tick in range(max_rows):
            t0 = perf()
            obs = backend.read()
            if clocked and obs.t_s >= settings.max_time_s:
                truncated = True
                break
            tr = truth()
            if obs.z != obs.z or tr.z != tr.z:  # NaN: the world or the estimate blew up
                raise NonFiniteState(f"non-finite body state at t = {tr.t_s:.3f} s")
            if profile is not None:
                t_read = perf()
            tau_cmd = behavior.control(obs)
            if profile is not None:
                t_control = perf()
            tau = backend.apply(tau_cmd)
            if profile is not None:
                t_apply = perf()
            res = driver.last if driver is not None else None
            rec.append(
                obs, tr,
                driver.wrench if driver is not None else no_wrench,
                driver.f if driver is not None else [0.0] * 4,
                driver.contact if driver is not None else (False, False),
                res.status.value if res is not None else None,
                res.iterations if res is not None else 0,
                res.solve_time_s if res is not None else 0.0,
                tau_cmd, tau, system.mode_index, 0.0, behavior.extra_row(),  # copied into the row now
            )
            t_record = perf()
            rec.set_last_tick_time(t_record - t0)
            if behavior.done:
                # A task judges the behavior that just ended and goes on with the next one.
                if not behavior.next_segment(rec.trajectory()):
                    break
                # The next behavior has its own driver: record its QP and wrench, not the last one's.
                driver = getattr(behavior, "driver", None)
            if profile is not None:
                t_step = perf()
            backend.step()
            if profile is not None:
                qp_s = res.solve_time_s if res is not None and res is not last_qp else 0.0
                last_qp = res
                profile.tick(t0, t_read, t_control, t_apply, t_record, t_step, perf(), qp_s)
        else:
            truncated = True
        loop_s = perf() - loop0
        loop_cpu_s = time.process_time() - cpu0
    except OperatorStop as exc:  # the operator ended it: truncated, not a harness error
        stopped = f"operator stop: {exc}"
    except SafetyStop as exc:  # the robot's limits, tripped by the behavior's motion: a failure
        safety = f"robot safety stop: {exc}"
    except (BackendError, NonFiniteState, ArithmeticError, MemoryError) as exc:
        # A failed world or a numeric blow-up ends this trial as an error; the campaign goes on.
        error = f"{type(exc).__name__}: {exc}"
    try:
        backend.end_trial()  # e.g. a robot disarmed between trials
    except BackendError as exc:
        error = error or f"{type(exc).__name__}: {exc}"
    duration = time.perf_counter() - wall0
    traj = rec.trajectory()
    transitions = list(behavior.system.transitions)
    predictions = list(behavior.system.predictions)
    if error is not None:
        outcome, reason, metrics = Outcome.ERROR, error, {}
    elif stopped is not None:
        outcome, reason, metrics = Outcome.TRUNCATED, stopped, {}
    elif safety is not None:  # judged on what was recorded up to the stop; a failure whatever it says
        j = behavior.judge(traj, transitions, predictions, True)
        outcome, reason, metrics = Outcome.FAILURE, "; ".join([safety] + ([j.reason] if j.reason else [])), j.metrics
    else:
        j = behavior.judge(traj, transitions, predictions, truncated)
        outcome, reason, metrics = j.outcome, j.reason, j.metrics
    metrics.update(loop_metrics(traj, loop_s))
    metrics["loop_cpu_s"] = float(loop_cpu_s)
    metrics.update(backend.trial_metrics())  # a link's loss, jitter, overruns
    params = {**behavior.params(), "draws": draws, "engine": backend.engine_info(), **(extra_params or {})}
    # A task: each behavior's span, verdict, metrics, transitions (kept as segments by the store).
    segments = list(behavior.segments) if error is None and stopped is None else []
    return TrialRecord(
        case=case, backend=backend.name, index=index, seed=seed, outcome=outcome, reason=reason,
        started_at=started, duration_s=duration, sim_time_s=float(len(traj) * dt), metrics=metrics,
        params=params, transitions=transitions, predictions=predictions,
        trajectory=traj if settings.keep_trajectory else None, segments=segments,
    )


def loop_metrics(traj, loop_s: float) -> dict[str, float]:
    """Control-loop figures of one trial: compute per tick, torque use, QP health.

    loop_s: wall time of the tick loop alone [s] (world building and judging excluded)."""
    out: dict[str, float] = {}
    if len(traj) == 0:
        return out
    tick = traj.get("tick_compute").astype(float)
    out["tick_p50_us"] = float(np.percentile(tick, 50) * 1e6)
    out["tick_p99_us"] = float(np.percentile(tick, 99) * 1e6)
    out["tick_max_us"] = float(tick.max() * 1e6)
    out["loop_s"] = float(loop_s)
    out["realtime_factor"] = float(len(traj) * 0.001 / loop_s) if loop_s > 0 else float("nan")
    out["peak_torque_frac"] = peak_torque_frac(traj)
    status = traj.get("qp_status")
    qp_ticks = status > 0
    out["qp_ticks"] = float(qp_ticks.sum())
    out["qp_clipped_ticks"] = float((status == 3).sum())
    out["qp_fallback_ticks"] = float((status >= 5).sum())
    qpt = traj.get("qp_time").astype(float)[qp_ticks]
    if qpt.size:
        out["qp_time_p50_us"] = float(np.percentile(qpt, 50) * 1e6)
        out["qp_time_p99_us"] = float(np.percentile(qpt, 99) * 1e6)
    return out
