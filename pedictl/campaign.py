"""A run: N trials of one case on one backend, each committed to the store as it ends.

The coordinator (this process) is the single writer. Provenance is written when the run
starts; each trial is saved in its own transaction the moment it ends, so an interruption or
a crash loses at most the trial in flight; the run is then marked interrupted or failed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import json
import socket
import subprocess
import time
from pathlib import Path
from typing import Any, Callable

from pedictl.backends import make_backend
from pedictl.catalog import get_case
from pedictl.records import Outcome, RunInfo, RunStatus, TrialRecord
from pedictl.runner import TrialSettings, run_trial, trial_seed

VERSIONED = ("pedictl", "pybullet", "numpy", "piqp", "qpsolvers", "sqlalchemy", "alembic", "click", "rich", "matplotlib")


@dataclasses.dataclass
class RunResult:
    run_id: int
    status: RunStatus
    trials: list[TrialRecord]
    trial_ids: list[int]

    def counts(self) -> dict[str, int]:
        out = {o.value: 0 for o in Outcome}
        for t in self.trials:
            out[t.outcome.value] += 1
        return out


def package_versions() -> dict[str, str]:
    out = {}
    for name in VERSIONED:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "absent"
    return out


def git_commit() -> str | None:
    """The commit of the source tree pedictl runs from, when it is a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    sha = out.stdout.strip()
    if out.returncode != 0 or len(sha) != 40:
        return None
    dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True, timeout=5, check=False).stdout.strip()
    return sha + ("-dirty" if dirty else "")


def config_hash(config: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()


def run_campaign(
    store: Any,
    case_name: str,
    n_trials: int,
    seed: int,
    backend_name: str = "pybullet",
    backend_options: dict[str, Any] | None = None,
    settings: TrialSettings | None = None,
    command: str = "",
    on_trial: Callable[[TrialRecord, int], None] | None = None,
    overrides: dict[str, str] | None = None,
) -> RunResult:
    """Run ``n_trials`` of ``case_name`` and save each to ``store`` as it ends.

    KeyboardInterrupt marks the run interrupted (finished trials stay) and propagates.
    """
    if n_trials < 1:
        raise ValueError("the number of trials must be at least 1")
    case = get_case(case_name)
    params = case.resolve(overrides)  # validated before anything is written
    changed = {k: v for k, v in params.items() if v != case.params[k]}
    settings = settings or TrialSettings()
    backend = make_backend(backend_name, **(backend_options or {}))
    config = {
        "case": case.name, "behavior_params": params, "overrides": changed, "backend": backend.engine_info(),
        "n_trials": n_trials, "seed": seed, "trial_settings": dataclasses.asdict(settings),
        "seed_derivation": "numpy SeedSequence([run_seed, trial_index])",
    }
    info = RunInfo(command=command, case=case.name, backend=backend.name, seed=seed, n_trials=n_trials,
                   config=config, config_hash=config_hash(config), versions=package_versions(),
                   git_commit=git_commit(), host=socket.gethostname(), started_at=time.time())
    run_id = store.begin_run(info)
    result = RunResult(run_id, RunStatus.RUNNING, [], [])
    try:
        for i in range(n_trials):
            rec = run_trial(backend, case.make(changed), case.name, i, trial_seed(seed, i), settings)
            tid = store.save_trial(run_id, rec)
            result.trials.append(rec)
            result.trial_ids.append(tid)
            if on_trial:
                on_trial(rec, tid)
        result.status = RunStatus.COMPLETED
    except KeyboardInterrupt:
        result.status = RunStatus.INTERRUPTED
        raise
    except BaseException:
        result.status = RunStatus.FAILED
        raise
    finally:
        store.end_run(run_id, result.status, time.time())
        backend.close()
    return result
