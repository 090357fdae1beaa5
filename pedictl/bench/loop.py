"""``pedictl bench``: speed of the trial loop against bare stepping of the same world.

Measured in one process, back to back, after one warm-up trial: a few hop-level trials (with recording, the QP and
the motor model), then the same backend reset to each trial's start and stepped with that
trial's recorded applied torques replayed open loop, with no reads and no controller: the
same model, engine settings and a comparable motion and contact load. (Stepping with zero
torques instead lets the robot collapse onto its chassis, and the extra contacts make the
"bare" world slower than the real loop.) The ratio of steps per second is the figure of merit (machines here are shared and noisy, so
only ratios and medians measured in one run are quoted).

The peer: right after the trials, pybullet_envs' own Minitaur stepped by the loop a user would
write on it (:func:`pedictl.bench.process.plain_loop`, in a child process: its client prints on
stdout) for the same number of ticks; its loop's steps per second against the trial loop's.

The timed trials also carry a :class:`~pedictl.bench.profile.TickProfile`: each tick split into
read / controller / QP / motor model / record / step (medians, p99 and shares in ``profile``).
"""

from __future__ import annotations

import re
import statistics
import subprocess
import sys
from typing import Any

import numpy as np

from pedictl.execution.catalog import get_case
from pedictl.records import Outcome
from pedictl.bench.profile import TickProfile
from pedictl.execution.runner import run_trial, trial_seed
from robots.minitaur.pybullet_backend import PybulletBackend


def peer_rate(n_ticks: int) -> float | None:
    """Steps per second of the pybullet_envs Minitaur loop over ``n_ticks`` ticks (its loop
    only, timed inside its own process); None if it cannot run (e.g. pybullet_envs missing)."""
    try:
        out = subprocess.run([sys.executable, "-m", "pedictl.bench.process", "plain", str(n_ticks)],
                             check=True, capture_output=True, text=True, timeout=600).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    m = re.search(r"([0-9.]+) steps/s", out)
    return float(m.group(1)) if m else None


def run_bench(n_trials: int = 3, case_name: str = "hop-level", peer: bool = True,
              warmup: bool = True) -> dict[str, Any]:
    """Time ``n_trials`` trials of ``case_name`` (after one warm-up trial) against bare stepping
    of their replayed torques; rates in steps per second, tick figures in µs, and the per-phase
    ``profile`` of the timed trials' ticks (:meth:`TickProfile.summary`). With ``peer``, the
    pybullet_envs loop's rate over as many ticks (``peer_steps_per_s``; None if it cannot run)
    and the trial loop's rate over it (``loop_vs_peer``). ``warmup`` False skips the uncounted
    first trial (what is profiled stays the same; its rates then include the cold start)."""
    case = get_case(case_name)
    profile = TickProfile()
    backend = PybulletBackend()
    try:
        ticks: list[np.ndarray] = []
        rtf, steps, wall, ok = [], 0, 0.0, 0
        bare_steps, bare_wall = 0, 0.0
        ratios: list[float] = []
        cpu_ratios: list[float] = []
        # One warm-up trial first, not counted: the first trial of a process runs ~1.7x
        # slower (first solver set-up, imports finishing, cold caches).
        if warmup:
            run_trial(backend, case.make(), case.name, -1, trial_seed(0, n_trials))
        for i in range(n_trials):
            seed = trial_seed(0, i)
            rec = run_trial(backend, case.make(), case.name, i, seed, profile=profile)
            traj = rec.trajectory
            ticks.append(traj.get("tick_compute").astype(float))
            rtf.append(rec.metrics["realtime_factor"])
            steps += len(traj)
            wall += rec.metrics["loop_s"]
            ok += rec.outcome is Outcome.SUCCESS
            # The same start, the same torques, no controller.
            taus = np.stack([traj.get(n) for n in traj.names() if n.startswith("tau.")], axis=1)
            raw = [backend.raw_torques(row.tolist()) for row in taus.astype(float)]
            backend.reset(case.make().scene(np.random.default_rng(seed))[0])
            rate, cpu_rate = backend.bare_step_rate(raw)
            bare_steps += len(raw)
            bare_wall += len(raw) / rate
            # Each trial against its own replay, measured back to back: the machine's speed
            # drifts less within a pair than across the run. CPU time (this process's) is
            # the steadier measure on a shared machine: time the hypervisor or other jobs
            # take is not counted against either side.
            ratios.append((len(traj) / rec.metrics["loop_s"]) / rate)
            cpu_ratios.append((len(traj) / rec.metrics["loop_cpu_s"]) / cpu_rate)
    finally:
        backend.close()
    bare = bare_steps / bare_wall
    all_ticks = np.concatenate(ticks)
    loop_rate = steps / wall
    peer_s = peer_rate(steps) if peer else None
    return {
        "case": case_name, "trials": n_trials, "ticks": int(all_ticks.size), "successes": ok,
        "realtime_factor_median": statistics.median(rtf),
        "tick_p50_us": float(np.percentile(all_ticks, 50) * 1e6),
        "tick_p99_us": float(np.percentile(all_ticks, 99) * 1e6),
        "loop_steps_per_s": loop_rate, "bare_steps_per_s": bare, "ratio": loop_rate / bare,
        "ratio_median_of_trials": statistics.median(ratios),
        "cpu_ratio_median_of_trials": statistics.median(cpu_ratios),
        "peer_steps_per_s": peer_s, "loop_vs_peer": loop_rate / peer_s if peer_s else None,
        "profile": profile.summary(),
    }
