"""The Dask worker plugin of :func:`pedictl.execution.executors.run_dask` (imports ``distributed``, so
it lives apart: nothing else in pedictl needs Dask installed)."""

from __future__ import annotations

from typing import Any

from distributed import WorkerPlugin

from pedictl.execution.worker_setup import run_worker_setup


class SetupPlugin(WorkerPlugin):
    """Runs :func:`run_worker_setup` on every worker, including ones that join later."""

    idempotent = True

    def __init__(self, setup: list[str], path: list[str]) -> None:
        self.setup_names, self.path = setup, path

    def setup(self, worker: Any) -> None:
        run_worker_setup(self.setup_names, self.path)
