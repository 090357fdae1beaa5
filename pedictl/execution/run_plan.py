"""What ``pedictl run`` is to do, decided before any trial runs.

:class:`RunRequest` is the command's options, parsed and checked; :func:`plan_run` turns it
into a :class:`RunPlan`: the campaign plan (every cell validated, the world built once), the
command line recorded with the run (it reproduces the run), and the progress label. A new
run is planned before the database is touched; a resumed run is planned from what its
database holds.
"""

from __future__ import annotations

import dataclasses
import shlex
from typing import Any

from pedictl.execution.campaign import Cell, Plan, prepare
from pedictl.execution.runner import TrialSettings


@dataclasses.dataclass(frozen=True)
class RunRequest:
    """``pedictl run``'s options after parsing.

    ``cells`` are the trials to run: one cell (``case`` ×  ``n_trials`` with ``sets`` on
    ``backend``) or a campaign file's (``campaign_file``, named ``name``); ``resume`` the id of
    a run whose missing trials to run instead. ``seed`` None draws a fresh one."""

    cells: list[Cell]
    seed: int | None
    settings: TrialSettings
    backend_options: dict[str, Any]
    parallel: bool
    db: str
    case: str
    n_trials: int
    backend: str
    sets: dict[str, str]
    name: str | None = None
    campaign_file: str | None = None
    resume: int | None = None
    robot: str | None = None
    yes: bool = False
    gui: bool = False
    min_success: float | None = None
    paired: bool = False  # a campaign file's ``paired``

    def command_line(self, seed: int) -> str:
        """The command as it resolved on run seed ``seed`` (every option spelled out)."""
        max_time = repr(self.settings.max_time_s)
        if self.campaign_file:
            parts = ["pedictl", "run", "--campaign", self.campaign_file, "--seed", str(seed), "--db", self.db,
                     "--max-time", max_time]
            parts += ["--robot", self.robot] * (self.robot is not None) + ["--yes"] * self.yes
        else:
            parts = ["pedictl", "run", self.case, "--trials", str(self.n_trials), "--seed", str(seed),
                     "--db", self.db, "--backend", self.backend, "--max-time", max_time]
            parts += ["--robot", self.robot] * (self.robot is not None) + ["--yes"] * self.yes
            parts += ["--gui"] * self.gui
            for key, value in self.sets.items():
                parts += ["--set", f"{key}={value}"]
        parts += ["--min-success", repr(self.min_success)] if self.min_success is not None else []
        return " ".join(shlex.quote(a) for a in parts)


@dataclasses.dataclass
class RunPlan:
    """A run ready to execute: nothing has been written yet."""

    plan: Plan
    command: str  # recorded with the run; a resumed run keeps its own
    label: str  # what the progress shows

    @property
    def nothing_to_run(self) -> bool:
        """A resumed run whose trials are all saved already."""
        return not self.plan.tasks


def plan_run(request: RunRequest, store: Any = None) -> RunPlan:
    """Plan ``request``: validate its cells and build the world once (a new run), or read the
    run to resume and its saved trials from ``store``. Raises
    :class:`pedictl.execution.campaign.CampaignError` (one line) for a run that cannot be run as
    asked, and the store's errors."""
    if request.resume is None:
        plan = prepare(request.cells, request.seed, settings=request.settings,
                       backend_options=request.backend_options, name=request.name,
                       parallel=request.parallel, paired=request.paired)
        command = request.command_line(plan.seed)
    else:
        row = store.get_run(request.resume)
        plan = prepare([], None, resume_from=row, done=store.saved_indexes(request.resume),
                       parallel=request.parallel)
        command = row.command
    if request.name:
        label = f"campaign {request.name}"
    elif request.resume is not None:
        label = f"run {request.resume}"
    else:
        label = f"{request.case} on {request.backend}"
    return RunPlan(plan, command, label)
