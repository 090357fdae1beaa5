"""The set-up every worker process runs before its first trial (the pool's initializer and
the Dask worker plugin both call it; it imports neither executor)."""

from __future__ import annotations

import sys
from collections.abc import Sequence


def run_worker_setup(setup: Sequence[str], path: Sequence[str] = ()) -> None:
    """Make the coordinator's import path and registrations (:data:`pedictl.execution.executors.WORKER_SETUP`) hold here."""
    import importlib

    sys.path[:0] = [p for p in path if p not in sys.path]
    for spec in setup:
        module, _, func = spec.partition(":")
        getattr(importlib.import_module(module), func)()
