"""Shared by the layer-3 tests on pybullet: one world per test module, and a trial of a case."""

from __future__ import annotations

from typing import Any, Iterator

import pytest

from pedictl.execution.catalog import get_case
from pedictl.records import TrialRecord
from pedictl.execution.runner import TrialSettings, run_trial, trial_seed
from robots.minitaur.pybullet_backend import PybulletBackend


@pytest.fixture(scope="module")
def backend() -> Iterator[PybulletBackend]:
    """One pybullet world for the module's trials (each trial resets it)."""
    b = PybulletBackend()
    yield b
    b.close()


def case_trial(backend: PybulletBackend, case: str, i: int = 0, seed: int = 0, *,
               max_time_s: float | None = None, **overrides: Any) -> TrialRecord:
    """Trial ``i`` of the catalog ``case`` in a run of ``seed``, with ``overrides`` read as
    ``--set KEY=VALUE`` reads them (each value as text: what a user can type is what is tested).
    ``max_time_s`` [s] truncates it: for what the world holds from the first ticks on."""
    c = get_case(case)
    resolved = c.resolve({k: str(v) for k, v in overrides.items()})
    settings = None if max_time_s is None else TrialSettings(max_time_s=max_time_s)
    return run_trial(backend, c.make({k: resolved[k] for k in overrides}), case, i, trial_seed(seed, i), settings)
