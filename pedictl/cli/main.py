"""The ``pedictl`` command line: each command validates, calls one library function, formats.

Exit codes: 0 done (and any --min-success gate passed) · 1 a gate failed · 2 usage error ·
3 harness or backend error · 130 interrupted (finished trials are kept).
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from pedictl.execution.backends import BACKENDS
from pedictl.cli.compare import COMMANDS as COMPARE_COMMANDS
from pedictl.cli.emulate import backend_options_for_run, emulate_robot
from pedictl.cli.plot import plot_command
from pedictl.cli.read import COMMANDS as READ_COMMANDS
from pedictl.cli.render import render_command
from pedictl.cli.tune import tune_command
from pedictl.cli.common import (
    DEFAULT_DB,
    ID_TYPE,
    BadInput,
    FiniteFloat,
    Fraction,
    HarnessError,
    stderr_console as _stderr_console,
    store_errors,
)
from pedictl.execution.validate import MAX_SEED, MAX_TIME_S

if TYPE_CHECKING:  # numpy, rich.progress, the controllers: imported when a command runs
    from pedictl.execution.campaign import RunResult
    from pedictl.execution.run_plan import RunPlan, RunRequest
    from pedictl.records import TrialRecord

EXIT_INTERRUPTED = 130


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="pedictl")
def cli() -> None:
    """pedictl: run, record and report Minitaur pedipulation trials."""


for _cmd in READ_COMMANDS + COMPARE_COMMANDS:
    cli.add_command(_cmd)
cli.add_command(plot_command)
cli.add_command(render_command)
cli.add_command(emulate_robot)
cli.add_command(tune_command)


def _trial_line(rec: TrialRecord, tid: int) -> str:
    from rich.markup import escape

    m = rec.metrics
    mark = {"success": "[green]success[/]", "failure": "[red]failure[/]"}.get(rec.outcome.value, f"[yellow]{rec.outcome.value}[/]")
    errs = ""
    if "takeoff_err_xd_mps" in m:
        errs = (f" take-off err (phi, xd, zd) = ({m['takeoff_err_phi_rad']:+.3f} rad, "
                f"{m['takeoff_err_xd_mps']:+.3f}, {m['takeoff_err_zd_mps']:+.3f} m/s)")
    why = f" — {escape(rec.reason)}" if rec.reason else ""  # reasons and paths may hold [...]
    return f"trial {tid} ({escape(rec.case)} #{rec.index}): {mark}{errs}{why}"


class CaseName(click.ParamType):
    """A case of the catalog, looked up when the command runs (so ``--help`` does not
    import the controllers); an unknown name lists the valid ones."""

    name = "CASE"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> str:
        from pedictl.execution.catalog import CASES

        if value not in CASES:
            self.fail(f"{value!r} is not a case; valid cases: {', '.join(sorted(CASES))}", param, ctx)
        return value


class BackendName(click.ParamType):
    """A backend of :data:`pedictl.execution.backends.BACKENDS`, looked up when the command runs."""

    name = "BACKEND"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> str:
        if value not in BACKENDS:
            self.fail(f"{value!r} is not a backend; valid backends: {', '.join(sorted(BACKENDS))}", param, ctx)
        return value


def _given(ctx: click.Context, name: str) -> bool:
    from click.core import ParameterSource

    return ctx.get_parameter_source(name) not in (ParameterSource.DEFAULT, None)


def _parse_sets(overrides: tuple[str, ...]) -> dict[str, str]:
    sets: dict[str, str] = {}
    for item in overrides:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise click.BadParameter(f"{item!r} is not KEY=VALUE", param_hint="'--set'")
        sets[key.strip()] = value.strip()
    return sets


@cli.command()
@click.argument("case", type=CaseName(), default="hop-level", metavar="CASE")
@click.option("--trials", "n_trials", type=click.IntRange(min=1, max=100_000), default=5, show_default=True,
              help="Number of trials.")
@click.option("--seed", type=click.IntRange(min=0, max=MAX_SEED), default=None,
              help="Run seed; trial i uses SeedSequence([seed, i]). Default: a fresh seed, recorded.")
@click.option("--db", default=DEFAULT_DB, show_default=True, help="Database path or SQLAlchemy URL.")
@click.option("--backend", type=BackendName(), default="pybullet", show_default=True,
              help="Where trials run: " + ", ".join(sorted(BACKENDS)) + ".")
@click.option("--robot", default=None, metavar="URL",
              help="--backend hardware: the robot bridge or emulator, udp://HOST:PORT.")
@click.option("--yes", is_flag=True, help="--backend hardware: arm the motors without asking.")
@click.option("--gui", is_flag=True, help="Show the pybullet GUI (needs a screen; runs in real time).")
@click.option("--max-time", "max_time_s", type=FiniteFloat(0.1, MAX_TIME_S), default=6.0,
              help="Per-trial limit of simulated time [s]; reaching it truncates the trial (default: the "
                   "case's, 6 s; a rearrangement's 30 s).")
@click.option("--min-success", type=Fraction(), default=None,
              help="Exit 1 unless at least this fraction of the judged trials succeeded.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a case parameter, e.g. --set ground_friction=0.8 (repeatable).")
@click.option("--object-file", type=click.Path(dir_okay=False), default=None,
              help="A TOML file describing the object to mount (see README: Objects).")
@click.option("--randomize", "randomize", is_flag=False, flag_value="placement", default=None, metavar="[PROFILE]",
              help="Per-trial draws from the trial's seed: placement (alone: object placement, friction and "
                   "mass), objects (its geometry), lab (motors, masses, latency, noise, ground friction), all.")
@click.option("--campaign", "campaign_file", type=click.Path(dir_okay=False), default=None,
              metavar="FILE", help="Run a campaign file (TOML: cases x trials x overrides x backends).")
@click.option("--resume", "resume", type=ID_TYPE, default=None, metavar="RUN",
              help="Run only the missing trials of run RUN (interrupted, abandoned or failed).")
@click.option("--jobs", "-j", type=click.IntRange(min=1, max=256), default=1, show_default=True,
              help="Trials run at once in local worker processes.")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True,
              help="Where trials run: this machine, or a Dask cluster (--scheduler).")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              help="The Dask scheduler of --executor dask.")
@click.option("--json", "as_json", is_flag=True, help="Print the run's summary as JSON on stdout.")
@click.pass_context
def run(ctx: click.Context, case: str, n_trials: int, seed: int | None, db: str, backend: str,
        robot: str | None, yes: bool, gui: bool, max_time_s: float, min_success: float | None, overrides: tuple[str, ...],
        object_file: str | None, randomize: str | None, campaign_file: str | None, resume: int | None,
        jobs: int, executor: str, scheduler: str | None, as_json: bool) -> None:
    """Run TRIALS trials of CASE (default hop-level) and record them in the database.

    With --campaign FILE, run every cell of a campaign file instead; with --resume RUN,
    run the trials of RUN that are not in the database yet."""
    from pedictl.execution.run_plan import plan_run
    from pedictl.store.writer import Store

    request = _parse_run(ctx, case, n_trials, seed, db, backend, robot, yes, gui, max_time_s, min_success,
                         overrides, object_file, randomize, campaign_file, resume, jobs, executor, scheduler)
    err = _stderr_console()
    if request.resume is None:
        with _planning_errors(request.campaign_file):
            # Everything is checked (and the world built once) before the database is touched.
            run_plan = plan_run(request)
    with _planning_errors(), store_errors():
        if request.resume is not None:
            # A run to resume is in an existing database: opened read-only first, so a missing
            # or mistyped --db is refused without creating an empty one.
            Store.open(db, create=False).close()
        store = Store.open(db, create=True)
    with store:
        if request.resume is not None:
            with _planning_errors(), store_errors():
                run_plan = plan_run(request, store)
            if run_plan.nothing_to_run:
                # Nothing to run, but the run's trials are still judged by the gate (and --json).
                with store_errors():
                    run_counts, run_row = _run_counts(store, resume), store.get_run(resume)
                err.print(f"run {resume}: nothing to resume, all {run_plan.plan.n_trials} trials are saved",
                          markup=False)
                _report_nothing_to_resume(run_counts, run_row, request, run_plan, as_json)
                return
        with _execution_errors(err):
            result = _execute_run(store, run_plan, jobs, executor, scheduler, as_json, err)
        # The gate judges the whole run: a resumed run's earlier trials count as much as these.
        with store_errors():
            run_counts = _run_counts(store, result.run_id) if request.resume is not None else result.counts()
    _report_run(result, request, run_plan, run_counts, as_json, err)


def _parse_run(ctx: click.Context, case: str, n_trials: int, seed: int | None, db: str, backend: str,
               robot: str | None, yes: bool, gui: bool, max_time_s: float, min_success: float | None,
               overrides: tuple[str, ...], object_file: str | None, randomize: str | None, campaign_file: str | None,
               resume: int | None, jobs: int, executor: str, scheduler: str | None) -> RunRequest:
    """``pedictl run``'s options checked against each other (usage errors, exit 2) and the
    database's location checked, before any work."""
    import os

    from pedictl.execution import campaign as camp
    from pedictl.execution.catalog import CASES, default_max_time
    from pedictl.execution.run_plan import RunRequest
    from pedictl.execution.runner import TrialSettings
    from pedictl.store.writer import check_location, is_in_memory

    with store_errors():
        if is_in_memory(db):
            raise BadInput(f"--db {db!r} is an in-memory database: every trial would be lost "
                           f"when pedictl exits; give a file path or a server URL")
        check_location(db)  # a bad URL, a missing driver, an unwritable directory: before any work
    if executor == "dask" and not scheduler:
        raise click.BadParameter("--executor dask needs --scheduler tcp://HOST:PORT", param_hint="'--scheduler'")
    if scheduler is not None and executor != "dask":
        raise click.UsageError("--scheduler goes with --executor dask (trials run on this machine otherwise)")
    if campaign_file is not None and not campaign_file.strip():
        raise BadInput("--campaign '': give the campaign file's path")
    case_opts = [n for n in ("case", "n_trials", "overrides", "object_file", "randomize", "max_time_s", "backend")
                 if _given(ctx, n)]
    if resume is not None and (case_opts or _given(ctx, "seed") or campaign_file or robot is not None or gui):
        # (a resumed run's backend options, --robot and --gui included, are the run's own)
        raise click.UsageError("--resume takes the run's own case, trials, seed and settings; "
                               "give only --db, --jobs, --executor, --scheduler, --min-success, --json")
    if gui and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise BadInput("--gui needs a display (DISPLAY is not set); run without --gui")
    if campaign_file and case_opts and case_opts != ["max_time_s"]:
        raise click.UsageError("--campaign FILE defines its own cases, trials and overrides; "
                               "give only --seed, --max-time, --db, --jobs and the output options")

    sets = _parse_sets(overrides)
    if object_file is not None and "object" in sets:
        raise click.UsageError("--object-file and --set object=... both name the object; give one")
    the_case = CASES[case]
    for flag, key, value in (("--object-file", "object", object_file), ("--randomize", "randomize", randomize)):
        if value is None:
            continue
        if key not in the_case.params:
            raise click.BadParameter(f"{case} takes no {flag}", param_hint=f"'{flag}'")
        sets[key] = value
    if randomize is not None and not campaign_file:
        from pedictl.execution.catalog import BadOverride

        try:  # a bad profile name, or one the case cannot draw: one line, before any work
            sets["randomize"] = the_case.resolve({"randomize": randomize})["randomize"]
        except BadOverride as exc:
            hint = f" (give the case before --randomize: pedictl run {randomize} --randomize)" if randomize in CASES else ""
            raise BadInput(f"{exc}{hint}") from None
    name, paired = None, False
    if campaign_file:
        from pedictl.execution.campaign_file import CampaignFileError, load_campaign

        try:
            spec = load_campaign(campaign_file)
        except CampaignFileError as exc:
            raise BadInput(str(exc)) from None
        cells, name, paired = spec.cells, spec.name, spec.paired
        seed = seed if _given(ctx, "seed") else spec.seed
        if not _given(ctx, "max_time_s"):
            max_time_s = spec.max_time_s if spec.max_time_given else default_max_time([c.case for c in cells])
        backend = _campaign_backend(campaign_file, cells, robot, yes)
    else:
        cells = [camp.Cell(case, n_trials, sets, backend)]
        if not _given(ctx, "max_time_s"):
            max_time_s = default_max_time([case])
    # A resumed run takes its backend's options from the run itself.
    backend_options = backend_options_for_run(backend, robot, yes, gui) if resume is None else {}
    return RunRequest(cells=cells, seed=seed, settings=TrialSettings(max_time_s=max_time_s),
                      backend_options=backend_options, parallel=jobs > 1 or executor != "local", db=db,
                      case=case, n_trials=n_trials, backend=backend, sets=sets, name=name,
                      campaign_file=campaign_file, resume=resume, robot=robot, yes=yes, gui=gui,
                      min_success=min_success, paired=paired)


def _campaign_backend(campaign_file: str, cells: list[Any], robot: str | None, yes: bool) -> str:
    """The backend whose options --robot/--yes/--gui give for a campaign file's cells: the
    hardware backend when the file runs on it (then only on it: one robot's options cannot
    apply to another backend's cells), else the simulator's. Exit 2 for what does not fit."""
    used = sorted({c.backend for c in cells})
    if "hardware" not in used:
        return used[0] if len(used) == 1 else "pybullet"
    if len(used) > 1:
        others = ", ".join(b for b in used if b != "hardware")
        raise BadInput(f"{campaign_file}: the hardware backend cannot share a campaign with {others} "
                       f"(--robot and --yes are one robot's options); put its cells in a file of their own")
    if robot is None:
        raise BadInput(f"{campaign_file} runs on the hardware backend: give --robot udp://HOST:PORT "
                       f"(and --yes where stdin is not a terminal)")
    return "hardware"


@contextlib.contextmanager
def _planning_errors(campaign_file: str | None = None) -> Iterator[None]:
    """Planning failures: a campaign that cannot run as asked is bad input (exit 2, naming the
    campaign file it came from); a backend that cannot be built, or any other failure, the
    harness's (exit 3)."""
    from pedictl.execution.campaign import CampaignError

    try:
        yield
    except CampaignError as exc:
        msg = str(exc)
        if campaign_file and not msg.startswith(campaign_file):
            msg = f"{campaign_file}: {msg}"
        raise BadInput(msg) from None
    except (click.ClickException, KeyboardInterrupt):
        raise
    except Exception as exc:
        raise HarnessError(_failure_text(exc)) from exc


def _failure_text(exc: BaseException) -> str:
    """One line for a failure: our own errors (a backend's, an executor's) say what is wrong
    themselves; a foreign one is named by its type as well."""
    own = type(exc).__module__.split(".")[0] in ("pedictl", "robots", "controllers", "objects", "common")
    return str(exc) if own and str(exc) else f"{type(exc).__name__}: {exc}"


@contextlib.contextmanager
def _execution_errors(err: Any) -> Iterator[None]:
    """Failures while trials run: Ctrl-C exits 130 (the finished trials are kept), a database
    or harness failure outside any trial exits 3."""
    from pedictl.execution.campaign import RunTakenOver
    from pedictl.store.writer import StoreError

    try:
        yield
    except KeyboardInterrupt:
        from pedictl.execution import signals

        signals.ignore_all()  # the run's end is recorded: nothing may cut the last line
        err.print("interrupted: finished trials are kept; the run is marked interrupted")
        sys.exit(EXIT_INTERRUPTED)
    except (StoreError, RunTakenOver) as exc:
        raise HarnessError(str(exc)) from exc
    except click.ClickException:
        raise
    except Exception as exc:  # a harness or backend failure outside any trial
        raise HarnessError(_failure_text(exc)) from exc


def _execute_run(store: Any, run_plan: RunPlan, jobs: int, executor: str, scheduler: str | None,
                 as_json: bool, err: Any) -> RunResult:
    """Run the plan's trials into ``store`` with a progress bar (on a terminal) and one line
    per trial on stderr (unless ``--json``)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from pedictl.execution import campaign as camp

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=err, transient=False,
                  disable=not err.is_terminal) as progress:
        task = progress.add_task(run_plan.label, total=len(run_plan.plan.tasks))

        def on_trial(rec: TrialRecord, tid: int) -> None:
            progress.advance(task)
            if not as_json:
                progress.console.print(_trial_line(rec, tid))

        return camp.execute(store, run_plan.plan, command=run_plan.command, on_trial=on_trial, jobs=jobs,
                            executor=executor, scheduler=scheduler)


def _report_run(result: RunResult, request: RunRequest, run_plan: RunPlan, run_counts: dict[str, int],
                as_json: bool, err: Any) -> None:
    """The run's summary (JSON on stdout, or one line on stderr), then the --min-success gate
    over ``run_counts`` (every trial of a resumed run, not only the ones run now)."""
    counts = result.counts()
    resume = request.resume
    judged = counts["success"] + counts["failure"] + counts["truncated"]
    rate = counts["success"] / judged if judged else 0.0
    seed = run_plan.plan.seed
    summary: dict[str, Any] = {
        "run_id": result.run_id, "case": request.case if not request.name else None, "campaign": request.name,
        "backend": request.backend, "db": request.db, "seed": seed, "trials": run_plan.plan.n_trials,
        "resumed": request.resume is not None, "skipped": result.skipped,
        "counts": counts, "success_rate": rate, "trial_ids": result.trial_ids,
    }
    if resume is not None:
        summary.update(run_counts=run_counts, run_success_rate=_rate(run_counts))
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        resumed = ""
        if resume is not None:
            whole = run_counts["success"] + run_counts["failure"] + run_counts["truncated"]
            resumed = (f" (resumed; {result.skipped} already saved; the whole run: "
                       f"{run_counts['success']}/{whole} successes)")
        err.print(f"run {result.run_id}: {counts['success']}/{judged} successes "
                  f"({counts['error']} errors) recorded in {request.db}{resumed}; seed {seed}", markup=False)
    _gate(request.min_success, run_counts, f"run {result.run_id}" if resume is not None else "")


def _report_nothing_to_resume(run_counts: dict[str, int], run_row: Any, request: RunRequest, run_plan: RunPlan,
                              as_json: bool) -> None:
    """A resumed run with every trial saved: its summary (``--json``) and the gate over them."""
    plan, resume = run_plan.plan, request.resume
    if as_json:
        summary = {
            "run_id": resume, "case": run_row.case, "campaign": plan.name, "backend": run_row.backend,
            "db": request.db, "seed": plan.seed, "trials": plan.n_trials, "resumed": True,
            "skipped": plan.skipped, "counts": {k: 0 for k in run_counts}, "success_rate": None,
            "trial_ids": [], "run_counts": run_counts, "run_success_rate": _rate(run_counts),
        }
        click.echo(json.dumps(summary, indent=2))
    _gate(request.min_success, run_counts, f"run {resume}")


def _run_counts(store: Any, run_id: int) -> dict[str, int]:
    """Outcome counts over every saved trial of run ``run_id`` (resumed or not)."""
    from pedictl.records import Outcome

    out = {o.value: 0 for o in Outcome}
    for t in store.list_trials(run_id=run_id):
        out[getattr(t.outcome, "value", t.outcome)] += 1
    return out


def _rate(counts: dict[str, int]) -> float | None:
    """Successes over judged trials (errors left out, as in report); None when none was judged."""
    judged = counts["success"] + counts["failure"] + counts["truncated"]
    return counts["success"] / judged if judged else None


def _gate(min_success: float | None, counts: dict[str, int], what: str) -> None:
    """``--min-success``: exit 1 unless the judged trials of ``counts`` reach it."""
    if min_success is None:
        return
    rate = _rate(counts)
    if rate is None or rate < min_success:
        judged = counts["success"] + counts["failure"] + counts["truncated"]
        scope = f" ({what}, all {judged} judged trials)" if what else ""
        raise click.ClickException(f"success rate {rate or 0.0:.2f}{scope} is below "
                                   f"--min-success {min_success:.2f}")


@cli.command()
@click.option("--trials", "n_trials", type=click.IntRange(min=1), default=3, show_default=True)
@click.option("--case", "case_names", type=CaseName(), multiple=True, default=("hop-level",), show_default=True,
              metavar="CASE", help="The case whose trials are timed; repeat it to time several, one after "
                                   "the other (--process and --campaign take one).")
@click.option("--json", "as_json", is_flag=True,
              help="Print the figures as JSON: one object, or a list of them for several --case.")
@click.option("--process", is_flag=True,
              help="Instead: `pedictl run CASE --trials N` as a whole process against a plain loop of "
                   "pybullet_envs' Minitaur, in ticks per wall second (3 alternations, median).")
@click.option("--campaign", "campaign", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              metavar="FILE", help="Instead: the campaign FILE serial and with --jobs; wall-time ratio and "
                                   "whether both recorded the same trials bit for bit.")
@click.option("--jobs", type=click.IntRange(min=2), default=2, show_default=True, help="With --campaign.")
@click.option("--cell-trials", type=click.IntRange(min=1), default=None,
              help="With --campaign: this many trials per cell instead of the file's.")
def bench(n_trials: int, case_names: tuple[str, ...], as_json: bool, process: bool = False,
          campaign: Path | None = None, jobs: int = 2, cell_trials: int | None = None) -> None:
    """Benchmark the trial loop of CASE against bare stepping of the same world, with each tick
    split into phases (or, with --process / --campaign, whole processes)."""
    from rich.console import Console

    ctx = click.get_current_context()
    for name, flag in (("jobs", "--jobs"), ("cell_trials", "--cell-trials")):
        if campaign is None and _given(ctx, name):
            raise click.UsageError(f"{flag} goes with --campaign FILE")
    if process or campaign is not None:
        from pedictl.bench import process as bench_process

        if process and campaign is not None:
            raise click.UsageError("--process and --campaign are two benchmarks; give one")
        if len(case_names) > 1:
            raise click.UsageError("--process and --campaign take one --case")
        case_name = case_names[0]
        if campaign is not None:
            _check_campaign_file(campaign)
        with _bench_children():
            res = (bench_process.process_bench(case_name, n_trials=max(n_trials, 5)) if process
                   else bench_process.campaign_bench(campaign, jobs=jobs, trials=cell_trials))
        if as_json:
            click.echo(json.dumps(res, indent=2))
        elif process:
            click.echo(f"pedictl run {case_name} --trials {res['trials']} as a whole process: "
                       f"{res['pedictl_ticks_per_s']:.0f} ticks/s; plain pybullet_envs Minitaur loop (same "
                       f"{res['ticks']} ticks, whole process): {res['plain_ticks_per_s']:.0f} ticks/s; ratio "
                       f"{res['ratio_median']:.2f} (median of {res['repeats']}: "
                       + ", ".join(f"{r:.2f}" for r in res["ratios"]) + f"); in CPU time {res['cpu_ratio_median']:.2f}")
        else:
            click.echo(f"{Path(res['campaign']).name}: {res['trials']} trials; serial {res['serial_s']:.1f} s, "
                       f"--jobs {jobs} {res['pooled_s']:.1f} s, ratio {res['ratio']:.2f}; "
                       f"same trials bit for bit: {res['same_trials']}")
        return
    from pedictl.bench.loop import run_bench

    results = []
    for case_name in dict.fromkeys(case_names):  # each case once, in the order given
        results.append(run_bench(n_trials=n_trials, case_name=case_name))
    if as_json:
        click.echo(json.dumps(results[0] if len(results) == 1 else results, indent=2))
        return
    c = Console()
    for res in results:
        _print_bench(c, res)


def _print_bench(c, res: dict) -> None:
    """One case's loop bench as text: the loop against bare stepping, then the per-phase table."""
    from rich.table import Table

    c.print(f"{res['case']}, {res['trials']} trials, {res['ticks']} control ticks")
    c.print(f"  simulated seconds per wall second: {res['realtime_factor_median']:.2f} (median of trials)")
    c.print(f"  control-tick compute p50 / p99: {res['tick_p50_us']:.0f} / {res['tick_p99_us']:.0f} µs "
            f"(state read + controller + QP + motor model + record)")
    c.print(f"  trial loop {res['loop_steps_per_s']:.0f} steps/s vs bare stepping "
            f"{res['bare_steps_per_s']:.0f} steps/s: ratio {res['ratio']:.2f} "
            f"(median of per-trial ratios {res['ratio_median_of_trials']:.2f}; "
            f"in CPU time {res['cpu_ratio_median_of_trials']:.2f})")
    if res.get("peer_steps_per_s"):
        c.print(f"  pybullet_envs Minitaur loop (same ticks, its own process): {res['peer_steps_per_s']:.0f} "
                f"steps/s; the trial loop runs at {res['loop_vs_peer']:.2f} times its rate")
    c.print(f"  successes: {res['successes']}/{res['trials']}")
    prof = res["profile"]
    t = Table(title=f"  {res['case']}: a tick by phase ({prof['ticks']} ticks; QP on {prof['qp_ticks']}, "
                    f"median there {prof['qp_p50_us_on_qp_ticks']:.1f} µs)", title_justify="left")
    for col in ("phase", "p50 [µs]", "p99 [µs]", "share of tick"):
        t.add_column(col, justify="left" if col == "phase" else "right")
    for name, ph in prof["phases"].items():
        t.add_row(name, f"{ph['p50_us']:.1f}", f"{ph['p99_us']:.1f}", f"{100 * ph['share']:.1f} %")
    c.print(t)


def _check_campaign_file(path: Path) -> None:
    """A campaign file that does not load is refused (one line, exit 2) before any child runs."""
    from pedictl.execution.campaign_file import CampaignFileError, load_campaign

    try:
        load_campaign(path)
    except CampaignFileError as exc:
        raise BadInput(str(exc)) from None


@contextlib.contextmanager
def _bench_children() -> Iterator[None]:
    """The benchmarks' child processes and scratch files: a child that fails is reported in
    one line (its own last line of stderr; exit 2 if it refused its input, else 3), and the
    scratch directory it was given is removed then (kept after a success: its databases)."""
    import shutil
    import subprocess
    import tempfile

    scratch = tempfile.mkdtemp(prefix="pedictl-bench-")
    saved, tempfile.tempdir = tempfile.tempdir, scratch  # the benchmarks' mkdtemp lands inside
    try:
        yield
    except BaseException as exc:
        tempfile.tempdir = saved
        shutil.rmtree(scratch, ignore_errors=True)
        if isinstance(exc, subprocess.CalledProcessError):
            text = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else (exc.stderr or "")
            last = next((ln.strip() for ln in reversed(text.splitlines()) if ln.strip()), "")
            last = last.removeprefix("Error: ")
            what = " ".join(str(a) for a in exc.cmd[-8:]) if isinstance(exc.cmd, list) else str(exc.cmd)
            msg = f"the benchmark's child process failed (exit {exc.returncode}): {last or what}"
            raise (BadInput(msg) if exc.returncode == 2 else HarnessError(msg)) from None
        raise
    finally:
        tempfile.tempdir = saved


def main() -> None:
    """Console entry point. Ctrl-C, SIGTERM or SIGHUP anywhere (not only inside the trial loop:
    while opening the database, building the world, importing) prints one line and exits 130,
    never 1 (the gate's code) nor 143/129 (killed by the signal)."""
    from pedictl.execution import signals

    # SIGTERM and SIGHUP end a command as Ctrl-C does, from the first instruction on (opening
    # the database, building the world), and only the first of several signals counts.
    signals.install()
    try:
        cli.main(standalone_mode=False)
    except (click.exceptions.Abort, KeyboardInterrupt):  # Abort: click's spelling of Ctrl-C
        signals.ignore_all()  # on the way out: a later signal must not cut this line
        click.echo("interrupted", err=True)
        sys.exit(EXIT_INTERRUPTED)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except BrokenPipeError:  # `pedictl trials | head`: the reader left; not an error of ours
        sys.exit(0)
    except OSError as exc:  # e.g. stdout on a full disk
        click.echo(f"Error: {exc.strerror or exc}", err=True)
        sys.exit(3)
    except Exception as exc:  # a bug of ours: still one line; PEDICTL_TRACEBACK=1 shows where
        import os

        if os.environ.get("PEDICTL_TRACEBACK"):
            raise
        signals.ignore_all()
        first = (str(exc).splitlines() or [""])[0]
        click.echo(f"Error: internal error, {type(exc).__name__}: {first} "
                   f"(PEDICTL_TRACEBACK=1 shows where; please report it)", err=True)
        sys.exit(3)


if __name__ == "__main__":
    main()
