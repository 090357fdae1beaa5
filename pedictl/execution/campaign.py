"""A run: the trials of one or more *cells* (case x parameter overrides x backend), each
committed to the store the moment it ends.

The coordinator (this process) is the single writer. Everything is validated and the run's
provenance resolved before anything is written, so a refused option leaves no empty run.
Each trial is saved in its own transaction, shielded from a second signal; an interruption
(Ctrl-C, SIGTERM, SIGHUP) or a crash loses at most the trials in flight, and the run is then
marked interrupted or failed. A process that dies without ending its run (SIGKILL, power)
leaves it ``running`` with a pid, host and heartbeat, which the store shows as ``abandoned``.

Trial identity: trial ``idx`` of a run with seed ``S`` uses seed ``SeedSequence([S, idx])``,
and its key is (case, trial config hash, seed, idx); ``--resume`` runs exactly the indexes
of a run that are not saved yet, after checking that the configuration still hashes the same.
A *paired* run (``paired = true`` in a campaign file) seeds trial ``j`` of every cell with
``SeedSequence([S, j])`` instead: cells that differ by a setting then draw the same worlds
(placements, objects, lab mismatch) trial for trial, and their difference is the setting's.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib.metadata
import json
import secrets
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from pedictl.execution import signals as _signals
from pedictl.execution.backends import make_backend
from pedictl.execution.catalog import get_case
from pedictl.records import Outcome, RunInfo, RunStatus, TrialRecord
from pedictl.execution.runner import TrialSettings, run_trial, trial_seed
from pedictl.execution.validate import MAX_SEED, MAX_TIME_S, BadParameterValue, check_params, check_settings

VERSIONED = ("pedictl", "pybullet", "numpy", "piqp", "qpsolvers", "sqlalchemy", "alembic", "click", "rich", "matplotlib")
SEED_DERIVATION = "numpy SeedSequence([run_seed, trial_index])"
PAIRED_SEED_DERIVATION = "numpy SeedSequence([run_seed, trial_index - cell_first_index]) (paired cells)"
FRESH_SEED_BITS = 48  # a fresh default seed: collisions between runs are negligible
HEARTBEAT_S = 30.0  # the writer's sign of life between trials [s] (stale after 120 s)


class CampaignError(ValueError):
    """A campaign that cannot be run as asked (bad cell, changed configuration, a run that
    cannot be resumed). One line; the CLI maps it to exit 2. Nothing was written."""


class RunTakenOver(RuntimeError):
    """Another writer saved a trial index this process was about to save: the run was resumed
    elsewhere while this process was stopped or silent. This process leaves the run (and its
    status) to that writer."""


@dataclasses.dataclass
class Cell:
    """One cell of a campaign: ``n_trials`` trials of ``case`` with ``overrides`` (text
    values as typed, e.g. ``{"ground_friction": "0.8"}``) on ``backend``."""

    case: str
    n_trials: int
    overrides: dict[str, str] = dataclasses.field(default_factory=dict)
    backend: str = "pybullet"


@dataclasses.dataclass
class RunResult:
    run_id: int
    status: RunStatus
    trials: list[TrialRecord]
    trial_ids: list[int]
    skipped: int = 0  # trials already saved (``--resume``), not run again

    def counts(self) -> dict[str, int]:
        out = {o.value: 0 for o in Outcome}
        for t in self.trials:
            out[t.outcome.value] += 1
        return out


@dataclasses.dataclass
class TrialTask:
    """Everything a worker needs to run one trial (picklable; no store, no open world)."""

    idx: int
    cell: int
    seed: int
    case: str
    changed: dict[str, Any]  # typed overrides passed to Case.make
    backend: str
    backend_options: dict[str, Any]
    settings: TrialSettings
    extra_params: dict[str, Any]
    config_hash: str


@dataclasses.dataclass
class _PlannedCell:
    cell: Cell
    params: dict[str, Any]
    changed: dict[str, Any]
    object_info: dict[str, Any] | None
    engine_info: dict[str, Any]
    trial_config: dict[str, Any]
    trial_config_hash: str
    first_idx: int


def package_versions() -> dict[str, str]:
    """Versions of the packages a run depends on, and of the recorder's channel meaning
    (``"recorder"``, :data:`pedictl.execution.recorder.RECORDER_VERSION`)."""
    from pedictl.execution.recorder import RECORDER_VERSION

    out = {}
    for name in VERSIONED:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "absent"
    out["recorder"] = str(RECORDER_VERSION)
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


#: Keys of a backend's engine_info that say which connection ran a trial, not how: the robot's
#: session id and address, its lifecycle state and the link figures measured so far. Recorded
#: (run config, trial params) but not hashed: two runs on one robot are one configuration.
ENGINE_PROVENANCE = ("session", "robot", "lifecycle", "link")


def engine_identity(info: dict[str, Any]) -> dict[str, Any]:
    """The part of a backend's engine_info that determines a trial (hashed)."""
    return {k: v for k, v in info.items() if k not in ENGINE_PROVENANCE}


def fresh_seed() -> int:
    """A run seed drawn from the OS's entropy (recorded with the run, so it reproduces)."""
    return secrets.randbits(FRESH_SEED_BITS)


# --------------------------------------------------------------------------- objects


def snapshot_object(name_or_path: str) -> tuple[str, dict[str, Any]]:
    """Read an object file ONCE for the whole run and freeze it.

    Returns (what to pass as the case's ``object`` parameter, {"source", "sha256"}). A user
    file is copied, content-addressed, into the temp directory, so that editing it while the
    run goes on cannot mix two objects under one configuration hash; a built-in name stays
    a name (its data ship with pedictl), hashed all the same. Raises ObjectFileError.
    """
    from importlib import resources

    from objects import BUILTIN_OBJECTS, ObjectFileError, load_object
    from common.tempfiles import write_once

    if name_or_path in BUILTIN_OBJECTS:
        data = resources.files("objects").joinpath("data", f"{name_or_path}.toml").read_bytes()
        return name_or_path, {"source": name_or_path,
                              "sha256": hashlib.sha256(data).hexdigest()}
    if not str(name_or_path).strip():
        raise ObjectFileError(f"object: empty; give a built-in object "
                              f"({', '.join(sorted(BUILTIN_OBJECTS))}) or a TOML file")
    path = Path(name_or_path)
    try:
        data = path.read_bytes()
        text = data.decode("utf-8")
    except FileNotFoundError:
        load_object(name_or_path)  # raises the loader's own one-line message
        raise
    except (OSError, UnicodeDecodeError) as exc:
        raise ObjectFileError(f"{path}: cannot read: {exc}") from None
    if not text.strip():
        raise ObjectFileError(f"{path}: the file is empty (an object file is TOML: see README, Objects)")
    digest = hashlib.sha256(data).hexdigest()
    frozen = write_once(text, f"pedictl-object-{path.stem}", ".toml")
    try:
        load_object(frozen)  # validate the frozen copy: the one every trial will load
    except ObjectFileError as exc:  # named as the user's file, not the temporary copy
        raise ObjectFileError(str(exc).replace(str(frozen), str(path))) from None
    return str(frozen), {"source": str(path.resolve()), "sha256": digest}


# --------------------------------------------------------------------------- planning


def _plan_cell(cell: Cell, settings: TrialSettings, first_idx: int,
               engine_infos: dict[str, dict[str, Any]], backend_options: dict[str, Any],
               parallel: bool = False) -> _PlannedCell:
    from pedictl.execution.catalog import BadOverride

    from pedictl.execution.backends import BACKENDS
    from pedictl.execution.catalog import UnknownCase

    if cell.n_trials < 1:
        raise CampaignError(f"{cell.case}: the number of trials must be at least 1")
    try:
        case = get_case(cell.case)
    except UnknownCase as exc:
        raise CampaignError(str(exc)) from None
    if cell.backend not in BACKENDS:
        raise CampaignError(f"unknown backend {cell.backend!r}; valid backends: {', '.join(sorted(BACKENDS))}")
    sets = dict(cell.overrides)
    object_info = None
    if "object" in case.params:
        from objects import ObjectFileError

        try:
            frozen, object_info = snapshot_object(str(sets.get("object", case.params["object"])))
        except ObjectFileError as exc:
            raise CampaignError(str(exc)) from None
        if "object" in sets:
            sets["object"] = frozen
    try:
        params = case.resolve(sets)
        check_params(params, keys=list(sets), declared=case.bounds)
    except (BadOverride, BadParameterValue) as exc:
        raise CampaignError(str(exc)) from None
    changed = {k: v for k, v in params.items() if v != case.params[k]}
    from pedictl.execution.backends import SIMULATED
    from controllers.behaviors.randomization import components
    from robots.mismatch import FIELDS as MISMATCH_FIELDS

    departed = [k for k in MISMATCH_FIELDS if k in changed]
    drawn = [c for c in components(params.get("randomize", "none")) if c in ("objects", "lab")]
    if drawn and cell.backend not in SIMULATED:
        # A real object cannot be redrawn, nor a real robot's motors: the simulator's draws only.
        raise CampaignError(f"--randomize {params['randomize']}: the {' and '.join(drawn)} draws are the "
                            f"simulator's, not backend {cell.backend}'s (on the robot emulator use emulate-robot "
                            f"--motor-strength, --mass-scale, ...)")
    if departed and cell.backend not in SIMULATED:
        raise CampaignError(f"{', '.join(departed)}: model mismatch is a simulator setting, not one of backend "
                            f"{cell.backend} (on the robot emulator use emulate-robot --motor-strength, --mass-scale, ...)")
    if cell.backend not in engine_infos:
        # Built once here for its engine_info (part of the trial's identity) and kept for
        # the serial trials that follow (execute_task reuses it); a pool closes it first.
        key = (cell.backend, json.dumps(backend_options, sort_keys=True, default=str))
        backend = _worker_backends.get(key)
        if backend is None:
            backend = _worker_backends[key] = make_backend(cell.backend, **backend_options)
        engine_infos[cell.backend] = backend.engine_info()
    if parallel and getattr(_worker_backends.get(
            (cell.backend, json.dumps(backend_options, sort_keys=True, default=str))), "clocked", False):
        # A wall-clock backend is one physical robot: two workers cannot both drive it.
        raise CampaignError(f"backend {cell.backend} advances with the wall clock (a real robot); "
                            f"it cannot run with --jobs or --executor")
    shown = _legacy_randomize(dict(params), case)
    if object_info is not None:
        # The content, not where the file is (recorded in object_info["source"]) nor where the
        # frozen copy happens to be: one object at two paths is one configuration.
        shown["object"] = {"sha256": object_info["sha256"]}
    trial_config = {
        "case": case.name, "behavior_params": shown,
        "backend": engine_identity(engine_infos[cell.backend]),
        "trial_settings": dataclasses.asdict(settings), "seed_derivation": SEED_DERIVATION,
    }
    return _PlannedCell(cell, params, changed, object_info, engine_infos[cell.backend],
                        trial_config, config_hash(trial_config), first_idx)


def _legacy_randomize(shown: dict[str, Any], case: Any) -> dict[str, Any]:
    """The hashed parameters with the profiles the former boolean ``randomize`` meant written as it
    was (``none`` False, ``placement`` True; a case without an object had no such key), so that
    those configurations keep their hash: a trial's key, a run to resume and a report row stay
    what they were before profiles existed (``placement`` trials are bit-identical to them)."""
    legacy = {"none": False, "placement": True}
    value = shown.get("randomize")
    if value in legacy:
        if "object" in case.params:
            shown["randomize"] = legacy[value]
        elif value == "none":
            del shown["randomize"]
    return shown


def _run_config(planned: Sequence[_PlannedCell], seed: int, seed_given: bool,
                settings: TrialSettings, backend_options: dict[str, Any], name: str | None,
                paired: bool = False) -> dict[str, Any]:
    cells = []
    for p in planned:
        cells.append({
            "case": p.cell.case, "backend": p.cell.backend, "n_trials": p.cell.n_trials,
            "overrides_text": {k: v for k, v in p.cell.overrides.items() if k != "object"},
            "object": p.object_info, "overrides": {k: v for k, v in p.changed.items() if k != "object"},
            "first_idx": p.first_idx, "trial_config_hash": p.trial_config_hash,
        })
    config: dict[str, Any] = {
        "campaign": name, "cells": cells, "n_trials": sum(p.cell.n_trials for p in planned),
        "seed": seed, "seed_given": seed_given, "trial_settings": dataclasses.asdict(settings),
        "backend_options": {k: v for k, v in backend_options.items() if not callable(v)},
        "seed_derivation": PAIRED_SEED_DERIVATION if paired else SEED_DERIVATION,
    }
    if paired:  # absent on an unpaired run: its configuration reads as before
        config["paired"] = True
    if len(planned) == 1:  # a one-case run reads as before: case, params, overrides, backend
        p = planned[0]
        config.update(case=p.cell.case, behavior_params=p.trial_config["behavior_params"],
                      overrides=cells[0]["overrides"], backend=p.engine_info)
    return config


# --------------------------------------------------------------------------- signals


# The handlers live in pedictl.execution.signals (the CLI installs them at start-up); these
# names stay importable from here.
interrupt_signals = _signals.interrupt_signals
shielded = _signals.shielded


class _Heartbeat:
    """A daemon thread that tells the store the writer is alive every HEARTBEAT_S."""

    def __init__(self, store: Any, run_id: int, every_s: float = HEARTBEAT_S) -> None:
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._beat, args=(store, run_id, every_s),
                                   name=f"pedictl-heartbeat-{run_id}", daemon=True)

    def _beat(self, store: Any, run_id: int, every_s: float) -> None:
        while not self._stop.wait(every_s):
            try:
                store.heartbeat(run_id)
            except Exception:  # a busy database: the next beat (or trial commit) will do
                pass

    def __enter__(self) -> _Heartbeat:
        self._t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._t.join(timeout=5)


# --------------------------------------------------------------------------- trials

_worker_backends: dict[tuple[str, str], Any] = {}  # one world per process, reused by its trials


def execute_task(task: TrialTask) -> TrialRecord:
    """Run one trial (in this process or a pool worker); the backend is built once per
    process and kept for its next trials (a fresh pybullet world is built per trial anyway)."""
    key = (task.backend, json.dumps(task.backend_options, sort_keys=True, default=str))
    backend = _worker_backends.get(key)
    if backend is None:
        backend = _worker_backends[key] = make_backend(task.backend, **task.backend_options)
    behavior = get_case(task.case).make(task.changed)
    return run_trial(backend, behavior, task.case, task.idx, task.seed, task.settings,
                     extra_params=task.extra_params)


def close_worker_backends() -> None:
    """Close the backends :func:`execute_task` opened in this process."""
    while _worker_backends:
        _, b = _worker_backends.popitem()
        with contextlib.suppress(Exception):
            b.close()


# --------------------------------------------------------------------------- running


@dataclasses.dataclass
class Plan:
    """A validated run, ready to execute: nothing has been written yet."""

    planned: list[_PlannedCell]
    tasks: list[TrialTask]  # the trials still to run, in index order
    config: dict[str, Any]
    seed: int
    name: str | None
    resume: int | None = None
    skipped: int = 0  # trials already saved (resume)

    @property
    def n_trials(self) -> int:
        return self.config["n_trials"]


def prepare(
    cells: Sequence[Cell],
    seed: int | None = None,
    *,
    settings: TrialSettings | None = None,
    backend_options: dict[str, Any] | None = None,
    name: str | None = None,
    parallel: bool = False,
    resume_from: Any | None = None,
    done: set[int] | None = None,
    paired: bool = False,
) -> Plan:
    """Validate a run completely, before anything is written: cells (case, overrides with
    their range checks, backend), the object files (read once, hashed), the per-trial time
    limit, the seed (None: a fresh one). ``resume_from``: the stored RunSummary of a run to
    complete (its cells, seed and settings are taken from it; ``done`` its saved indexes).
    ``paired``: every cell's trial j uses the seed of trial j of the first cell (module docstring).

    Raises :class:`CampaignError` with a one-line message."""
    settings = settings or TrialSettings()
    backend_options = dict(backend_options or {})
    seed_given = seed is not None
    done = set(done or ())
    if resume_from is not None:
        run = resume_from
        if run.shown_status == RunStatus.RUNNING.value:
            raise CampaignError(f"run {run.id} is still running (pid {run.pid} on {run.host}, alive, "
                                f"perhaps stopped); end that process first (kill -CONT {run.pid} to "
                                f"let it go on, or kill {run.pid}), or resume it once it shows as abandoned")
        cfg = run.config
        if "cells" not in cfg:
            raise CampaignError(f"run {run.id} was recorded by an older pedictl and cannot be resumed")
        cells = [Cell(c["case"], int(c["n_trials"]), dict(c.get("overrides_text", {})), c["backend"])
                 for c in cfg["cells"]]
        for c, stored in zip(cells, cfg["cells"]):
            obj = stored.get("object")  # the same object as then (its hash is checked below)
            if obj and obj["source"] != get_case(c.case).params.get("object"):
                c.overrides["object"] = obj["source"]
        seed, seed_given = int(cfg["seed"]), bool(cfg.get("seed_given", True))
        settings = TrialSettings(**cfg["trial_settings"])
        backend_options = dict(cfg.get("backend_options", {}))
        name = cfg.get("campaign")
        paired = bool(cfg.get("paired", False))
    try:
        check_settings(settings.max_time_s, MAX_TIME_S)
    except BadParameterValue as exc:
        raise CampaignError(str(exc).replace("max_time_s", "--max-time")) from None
    if parallel and backend_options.get("gui"):
        raise CampaignError("--gui shows one world: it cannot be combined with --jobs or --executor")
    if not cells:
        raise CampaignError("a campaign needs at least one cell")
    if seed is None:
        seed = fresh_seed()
    if not 0 <= seed <= MAX_SEED:
        raise CampaignError(f"seed {seed} is outside 0..{MAX_SEED}")

    engine_infos: dict[str, dict[str, Any]] = {}
    planned: list[_PlannedCell] = []
    first = 0
    try:
        for cell in cells:
            planned.append(_plan_cell(cell, settings, first, engine_infos, backend_options, parallel))
            first += cell.n_trials
    except BaseException:
        close_worker_backends()  # the worlds built for engine_info: no run will use them
        raise
    if resume_from is not None:
        for p, stored in zip(planned, resume_from.config["cells"]):
            obj = stored.get("object")
            if obj and p.object_info and p.object_info["sha256"] != obj["sha256"]:
                raise CampaignError(f"run {resume_from.id}: object {obj['source']} changed since "
                                    f"the run started (its sha256 differs); its trials would mix two objects")
            if p.trial_config_hash != stored["trial_config_hash"]:
                raise CampaignError(
                    f"run {resume_from.id}: the configuration of {p.cell.case} no longer hashes "
                    f"the same (pedictl, its defaults or the backend changed); start a new run")
    config = _run_config(planned, seed, seed_given, settings, backend_options, name, paired)

    tasks: list[TrialTask] = []
    for ci, p in enumerate(planned):
        extra = {"object_file": p.object_info} if p.object_info else {}
        for j in range(p.cell.n_trials):
            idx = p.first_idx + j
            if idx not in done:
                tasks.append(TrialTask(idx, ci, trial_seed(seed, j if paired else idx), p.cell.case, p.changed,
                                       p.cell.backend, backend_options, settings, extra,
                                       p.trial_config_hash))
    return Plan(planned, tasks, config, seed, name,
                resume=None if resume_from is None else resume_from.id,
                skipped=len(done & set(range(first))))


def execute(
    store: Any,
    plan: Plan,
    *,
    command: str = "",
    on_trial: Callable[[TrialRecord, int], None] | None = None,
    jobs: int = 1,
    executor: str = "local",
    scheduler: str | None = None,
) -> RunResult:
    """Record the run (or reopen the resumed one) and run the plan's trials, saving each
    as it ends. ``jobs`` > 1: a local process pool; ``executor="dask"``: the Dask cluster at
    ``scheduler``. Results are written here, in the order they finish.

    KeyboardInterrupt (Ctrl-C, SIGTERM, SIGHUP) marks the run interrupted and propagates;
    any other exception marks it failed and propagates."""
    from pedictl.execution import executors

    planned, config = plan.planned, plan.config
    # Reach the cluster before recording anything: an unreachable scheduler leaves no run.
    client = executors.open_dask(scheduler) if executor == "dask" else None
    if plan.resume is None:
        cases = sorted({p.cell.case for p in planned})
        backends = sorted({p.cell.backend for p in planned})
        label = cases[0] if len(cases) == 1 else (f"campaign {plan.name}" if plan.name else "+".join(cases))
        info = RunInfo(command=command, case=label[:200], backend="+".join(backends)[:50],
                       seed=plan.seed, n_trials=plan.n_trials, config=config,
                       config_hash=config_hash(config), versions=package_versions(),
                       git_commit=git_commit(), host=socket.gethostname(), started_at=time.time())
        try:
            run_id = store.begin_run(info)
        except BaseException:
            if client is not None:
                client.close()
            raise
    else:
        run_id = plan.resume
        store.reopen_run(run_id)
    result = RunResult(run_id, RunStatus.RUNNING, [], [], skipped=plan.skipped)
    taken_over = False
    _signals.rearm()  # a new run: the next signal interrupts it, whatever came before

    def commit(task: TrialTask, rec: TrialRecord) -> None:
        with shielded():
            try:
                tid = store.save_trial(run_id, rec, cell=task.cell, config_hash=task.config_hash)
            except Exception:  # the store's own error; execution does not import the store
                if task.idx in store.saved_indexes(run_id):  # the unique (run, idx): not our data
                    raise RunTakenOver(
                        f"run {run_id}: trial index {task.idx} was saved meanwhile by another "
                        f"writer (the run was resumed while this process was stopped or silent); "
                        f"this trial is dropped and the run left to that writer") from None
                raise
            result.trials.append(rec)
            result.trial_ids.append(tid)
        if on_trial:
            on_trial(rec, tid)

    try:
        with interrupt_signals(), _Heartbeat(store, run_id):
            if executor == "dask":
                close_worker_backends()
                executors.run_dask(plan.tasks, execute_task, commit, client)
            elif jobs > 1 and len(plan.tasks) > 1:
                close_worker_backends()  # workers build their own worlds
                executors.run_pool(plan.tasks, execute_task, commit, jobs)
            else:
                for task in plan.tasks:
                    commit(task, execute_task(task))
        result.status = RunStatus.COMPLETED
    except KeyboardInterrupt:
        result.status = RunStatus.INTERRUPTED
        raise
    except RunTakenOver:
        taken_over = True
        raise
    except BaseException:
        result.status = RunStatus.FAILED
        raise
    finally:
        close_worker_backends()
        # Shielded: a second Ctrl-C waits until the run's end is recorded.
        with interrupt_signals(), shielded():
            try:
                if not taken_over:  # a run another writer took over is its to end (maybe complete)
                    store.end_run(run_id, result.status, time.time())
            except Exception:
                # The run stays "running"; its pid and heartbeat make it "abandoned" once this
                # process is gone. Do not mask the exception that ended the run.
                if result.status is RunStatus.COMPLETED:
                    raise
    return result


def run_cells(store: Any, cells: Sequence[Cell], seed: int | None = None, *,
              settings: TrialSettings | None = None, backend_options: dict[str, Any] | None = None,
              command: str = "", name: str | None = None,
              on_trial: Callable[[TrialRecord, int], None] | None = None, jobs: int = 1,
              executor: str = "local", scheduler: str | None = None,
              resume: int | None = None) -> RunResult:
    """:func:`prepare` then :func:`execute`: every trial of ``cells``, or with
    ``resume=RUN_ID`` the trials of that run that are not saved yet."""
    resume_from = done = None
    if resume is not None:
        resume_from, done = store.get_run(resume), store.saved_indexes(resume)
    plan = prepare(cells, seed, settings=settings, backend_options=backend_options, name=name,
                   parallel=jobs > 1 or executor != "local", resume_from=resume_from, done=done)
    return execute(store, plan, command=command, on_trial=on_trial, jobs=jobs,
                   executor=executor, scheduler=scheduler)


def run_campaign(
    store: Any,
    case_name: str,
    n_trials: int,
    seed: int | None,
    backend_name: str = "pybullet",
    backend_options: dict[str, Any] | None = None,
    settings: TrialSettings | None = None,
    command: str = "",
    on_trial: Callable[[TrialRecord, int], None] | None = None,
    overrides: Mapping[str, str] | None = None,
    jobs: int = 1,
) -> RunResult:
    """Run ``n_trials`` of ``case_name`` (a one-cell :func:`run_cells`) and save each to
    ``store`` as it ends. KeyboardInterrupt marks the run interrupted and propagates."""
    if n_trials < 1:
        raise ValueError("the number of trials must be at least 1")
    return run_cells(store, [Cell(case_name, n_trials, dict(overrides or {}), backend_name)],
                     seed, settings=settings, backend_options=backend_options,
                     command=command, on_trial=on_trial, jobs=jobs)
