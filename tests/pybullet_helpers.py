"""Shared by the layer-3 tests on pybullet: one world per test module, and a trial of a case."""

from __future__ import annotations

from typing import Any, Iterator

import pytest

from pedictl.execution.catalog import get_case
from pedictl.records import TrialRecord
from pedictl.execution.runner import run_trial, trial_seed
from robots.minitaur.pybullet_backend import PybulletBackend


@pytest.fixture(scope="module")
def backend() -> Iterator[PybulletBackend]:
    """One pybullet world for the module's trials (each trial resets it)."""
    b = PybulletBackend()
    yield b
    b.close()


def case_trial(backend: PybulletBackend, case: str, i: int = 0, seed: int = 0, **overrides: Any) -> TrialRecord:
    """Trial ``i`` of the catalog ``case`` in a run of ``seed``, with ``overrides`` read as
    ``--set KEY=VALUE`` reads them (each value as text: what a user can type is what is tested)."""
    c = get_case(case)
    resolved = c.resolve({k: str(v) for k, v in overrides.items()})
    return run_trial(backend, c.make({k: resolved[k] for k in overrides}), case, i, trial_seed(seed, i))
