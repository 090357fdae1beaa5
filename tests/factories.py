"""Builders of realistic fake records for the store, report and CLI tests (no physics)."""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np

from pedictl.records import (
    Channel,
    Outcome,
    PredictionRecord,
    RunInfo,
    Trajectory,
    TransitionRecord,
    TrialRecord,
)

DT_S = 0.001  # control period [s] (1 kHz)
HOP_HZ = 4.0  # hop frequency of the fake trajectories [Hz]


def make_run_info(
    case: str = "hop-level", backend: str = "pybullet", seed: int = 7, n_trials: int = 3
) -> RunInfo:
    """A run's provenance as the runner would write it."""
    config: dict[str, Any] = {"case": case, "backend": backend, "seed": seed, "dt_s": DT_S}
    canonical = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return RunInfo(
        command=f"pedictl run {case} --trials {n_trials} --seed {seed}",
        case=case,
        backend=backend,
        seed=seed,
        n_trials=n_trials,
        config=config,
        config_hash=hashlib.sha256(canonical.encode()).hexdigest(),
        versions={"pedictl": "0.1.0", "numpy": np.__version__},
        git_commit="0123456789abcdef0123456789abcdef01234567",
        host="testhost",
        started_at=1_700_000_000.0,
    )


def make_trajectory(n_ticks: int = 300, seed: int = 0, n_extra: int = 0) -> Trajectory:
    """A smooth hop-like trajectory: time, body states (float64), torques (float32), flags.

    ``n_extra`` adds that many more float32 "bulky" channels (joint torques etc.), to build
    the big trajectories of the codec size test.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n_ticks, dtype=np.float64) * DT_S
    x = 0.3 * t + 1e-4 * rng.standard_normal(n_ticks)
    z = 0.25 + 0.05 * np.abs(np.sin(2 * np.pi * HOP_HZ * t))
    phi = 0.02 * np.sin(2 * np.pi * 1.3 * t)
    stance = np.sin(2 * np.pi * HOP_HZ * t) < 0.0  # in stance half of each hop
    mode = np.where(stance, 1, 2).astype(np.int8)
    channels = [
        Channel("t", "s", t),
        Channel("x", "m", x),
        Channel("z", "m", z),
        Channel("phi", "rad", phi),
        Channel("xd", "m/s", np.gradient(x, DT_S)),
        Channel("tau_cmd.motor_front_leftL_joint", "N*m",
                (1.5 * np.sin(2 * np.pi * 4.0 * t) + 0.01 * rng.standard_normal(n_ticks))
                .astype(np.float32)),
        Channel("contact.FL", "bool", stance),
        Channel("mode", "", mode),
        Channel("qp_iters", "", rng.integers(3, 12, n_ticks).astype(np.int64)),
    ]
    for k in range(n_extra):
        f = 0.5 + 0.1 * k
        sig = np.sin(2 * np.pi * f * t + k) + 0.01 * rng.standard_normal(n_ticks)
        channels.append(Channel(f"extra.{k}", "N", sig.astype(np.float32)))
    return Trajectory(channels=channels)


def make_trial_record(
    case: str = "hop-level",
    backend: str = "pybullet",
    index: int = 0,
    outcome: Outcome = Outcome.SUCCESS,
    reason: str = "",
    n_ticks: int = 300,
    seed: int | None = None,
    with_trajectory: bool = True,
) -> TrialRecord:
    """A realistic fake TrialRecord: a few hundred ticks of a few channels, two mode switches
    and two reset-map predictions (one never realised)."""
    seed = 1000 + index if seed is None else seed
    traj = make_trajectory(n_ticks, seed=seed) if with_trajectory else None
    if outcome is not Outcome.SUCCESS and not reason:
        reason = "torso pitch exceeded 0.6 rad; landed 0.12 m short of the target"
    return TrialRecord(
        case=case,
        backend=backend,
        index=index,
        seed=seed,
        outcome=outcome,
        reason=reason,
        started_at=1_700_000_010.0 + 5.0 * index,
        duration_s=0.75 + 0.01 * index,
        sim_time_s=n_ticks * DT_S,
        metrics={
            "takeoff_err_xd_mps": 0.031 + 0.001 * index,
            "touchdown_pred_err_m": -0.0042,
            "peak_torque_frac": 0.83,
            "tick_p50_us": 212.5,
        },
        params={
            "target": {"x_m": 0.4, "apex_z_m": 0.35},
            "perturbation": {"push_N": 0.0},
            "object": "stool-45cm",
            "gains": [10.0, 2.5],
        },
        transitions=[
            TransitionRecord(0.081, "stance", "flight", "liftoff",
                             {"x": 0.024, "z": 0.27, "phi": 0.01, "xd": 0.3, "zd": 1.1,
                              "phid": 0.0}),
            TransitionRecord(0.202, "flight", "stance", "touchdown",
                             {"x": 0.061, "z": 0.25, "phi": -0.02, "xd": 0.29, "zd": -1.0,
                              "phid": 0.1}),
        ],
        predictions=[
            PredictionRecord("liftoff_reset", 0.081, "touchdown_x_rear", "m", 0.065, 0.0608),
            PredictionRecord("apex", 0.081, "apex_z", "m", 0.35, None),
        ],
        trajectory=traj,
    )


# (case, backend) -> outcomes of its trials, in index order; used by fill_store.
CAMPAIGNS: list[tuple[str, str, list[Outcome]]] = [
    # 4/5 -> rate 0.8, Wilson [0.376, 0.964]
    ("hop-level", "pybullet", [Outcome.SUCCESS, Outcome.SUCCESS, Outcome.FAILURE,
                               Outcome.SUCCESS, Outcome.SUCCESS]),
    # the error is left out of n: 1 success of 2 judged -> 0.5
    ("mount-stool", "pybullet", [Outcome.SUCCESS, Outcome.TRUNCATED, Outcome.ERROR]),
    # 0/2 -> 0.0
    ("hop-level", "hardware", [Outcome.FAILURE, Outcome.FAILURE]),
]


def fill_store(store: Any, n_ticks: int = 200) -> dict[str, Any]:
    """Write the three runs of CAMPAIGNS through the library API (one run per campaign).

    Returns {"run_ids": [...], "trial_ids": {(case, backend): [...]}}.
    """
    from pedictl.records import RunStatus

    run_ids: list[int] = []
    trial_ids: dict[tuple[str, str], list[int]] = {}
    for k, (case, backend, outcomes) in enumerate(CAMPAIGNS):
        rid = store.begin_run(make_run_info(case, backend, seed=k, n_trials=len(outcomes)))
        run_ids.append(rid)
        for i, oc in enumerate(outcomes):
            rec = make_trial_record(case, backend, index=i, outcome=oc, n_ticks=n_ticks,
                                    seed=100 * k + i)
            trial_ids.setdefault((case, backend), []).append(store.save_trial(rid, rec))
        store.end_run(rid, RunStatus.COMPLETED, 1_700_000_100.0 + k)
    return {"run_ids": run_ids, "trial_ids": trial_ids}
