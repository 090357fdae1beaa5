"""The ``pedictl`` command line: each command validates, calls one library function, formats.

Exit codes: 0 done (and any --min-success gate passed) · 1 a gate failed · 2 usage error ·
3 harness or backend error · 130 interrupted (finished trials are kept).
"""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from pedictl.backends import BACKENDS
from pedictl.cli_compare import COMMANDS as COMPARE_COMMANDS
from pedictl.cli_emulate import backend_options_for_run, emulate_robot
from pedictl.cli_plot import plot_command
from pedictl.cli_read import COMMANDS as READ_COMMANDS
from pedictl.cli_render import render_command
from pedictl.cli_tune import tune_command
from pedictl.cli_read import (
    DEFAULT_DB,
    ID_TYPE,
    BadInput,
    FiniteFloat,
    Fraction,
    HarnessError,
    stderr_console as _stderr_console,
    store_errors,
)
from pedictl.validate import MAX_SEED, MAX_TIME_S

if TYPE_CHECKING:  # numpy, rich.progress, the controllers: imported when a command runs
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
        from pedictl.catalog import CASES

        if value not in CASES:
            self.fail(f"{value!r} is not a case; valid cases: {', '.join(sorted(CASES))}", param, ctx)
        return value


class BackendName(click.ParamType):
    """A backend of :data:`pedictl.backends.BACKENDS`, looked up when the command runs."""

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
@click.option("--max-time", "max_time_s", type=FiniteFloat(0.1, MAX_TIME_S), default=6.0, show_default=True,
              help="Per-trial limit of simulated time [s]; reaching it truncates the trial.")
@click.option("--min-success", type=Fraction(), default=None,
              help="Exit 1 unless at least this fraction of the judged trials succeeded.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a case parameter, e.g. --set ground_friction=0.8 (repeatable).")
@click.option("--object-file", type=click.Path(dir_okay=False), default=None,
              help="A TOML file describing the object to mount (see README: Objects).")
@click.option("--randomize", is_flag=True,
              help="Per-trial draws of object placement, friction and mass (mount cases).")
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
        object_file: str | None, randomize: bool, campaign_file: str | None, resume: int | None,
        jobs: int, executor: str, scheduler: str | None, as_json: bool) -> None:
    """Run TRIALS trials of CASE (default hop-level) and record them in the database.

    With --campaign FILE, run every cell of a campaign file instead; with --resume RUN,
    run the trials of RUN that are not in the database yet."""
    import os

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from pedictl import campaign as camp
    from pedictl.catalog import CASES
    from pedictl.runner import TrialSettings
    from pedictl.store import Store, StoreError, check_location, is_in_memory

    with store_errors():
        if is_in_memory(db):
            raise BadInput(f"--db {db!r} is an in-memory database: every trial would be lost "
                           f"when pedictl exits; give a file path or a server URL")
        check_location(db)  # a bad URL, a missing driver, an unwritable directory: before any work
    if gui and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise BadInput("--gui needs a display (DISPLAY is not set); run without --gui")
    if executor == "dask" and not scheduler:
        raise click.BadParameter("--executor dask needs --scheduler tcp://HOST:PORT", param_hint="'--scheduler'")
    case_opts = [n for n in ("case", "n_trials", "overrides", "object_file", "randomize", "max_time_s", "backend")
                 if _given(ctx, n)]
    if resume is not None and (case_opts or _given(ctx, "seed") or campaign_file):
        raise click.UsageError("--resume takes the run's own case, trials, seed and settings; "
                               "give only --db, --jobs, --executor, --scheduler, --min-success, --json")
    if campaign_file and case_opts and case_opts != ["max_time_s"]:
        raise click.UsageError("--campaign FILE defines its own cases, trials and overrides; "
                               "give only --seed, --max-time, --db, --jobs and the output options")

    sets = _parse_sets(overrides)
    the_case = CASES[case]
    for flag, key, value in (("--object-file", "object", object_file), ("--randomize", "randomize", "true" if randomize else None)):
        if value is None:
            continue
        if key not in the_case.params:
            raise click.BadParameter(f"{case} takes no {flag}", param_hint=f"'{flag}'")
        sets[key] = value
    name = None
    if campaign_file:
        from pedictl.campaign_file import CampaignFileError, load_campaign

        try:
            spec = load_campaign(campaign_file)
        except CampaignFileError as exc:
            raise BadInput(str(exc)) from None
        cells, name = spec.cells, spec.name
        seed = seed if _given(ctx, "seed") else spec.seed
        max_time_s = max_time_s if _given(ctx, "max_time_s") else spec.max_time_s
    else:
        cells = [camp.Cell(case, n_trials, sets, backend)]
    settings = TrialSettings(max_time_s=max_time_s)
    parallel = jobs > 1 or executor != "local"
    err = _stderr_console()
    store = None
    try:
        if resume is None:
            # Everything is checked (and the world built once) before the database is touched.
            plan = camp.prepare(cells, seed, settings=settings,
                                backend_options=backend_options_for_run(backend, robot, yes, gui),
                                name=name, parallel=parallel)
            with store_errors():
                store = Store.open(db, create=True)
        else:
            with store_errors():
                store = Store.open(db, create=True)
                plan = camp.prepare([], None, resume_from=store.get_run(resume),
                                    done=store.saved_indexes(resume), parallel=parallel)
    except camp.CampaignError as exc:
        if store is not None:
            store.close()
        raise BadInput(str(exc)) from None
    except (click.ClickException, KeyboardInterrupt):
        if store is not None:
            store.close()
        raise
    except Exception as exc:  # the backend could not be built, ...
        if store is not None:
            store.close()
        raise HarnessError(f"{type(exc).__name__}: {exc}") from exc
    seed = plan.seed
    # The command as it resolved (every option spelled out), so it reproduces the run.
    if campaign_file:
        parts = ["pedictl", "run", "--campaign", campaign_file, "--seed", str(seed), "--db", db,
                 "--max-time", repr(max_time_s)]
    else:
        parts = ["pedictl", "run", case, "--trials", str(n_trials), "--seed", str(seed), "--db", db,
                 "--backend", backend, "--max-time", repr(max_time_s)]
        parts += ["--robot", robot] * (robot is not None) + ["--yes"] * yes
        parts += ["--gui"] * gui
        for key, value in sets.items():
            parts += ["--set", f"{key}={value}"]
    parts += ["--min-success", repr(min_success)] if min_success is not None else []
    command = " ".join(shlex.quote(a) for a in parts)
    if resume is not None:
        run_row = store.get_run(resume)
        command = run_row.command
        if not plan.tasks:
            store.close()
            err.print(f"run {resume}: nothing to resume, all {plan.n_trials} trials are saved", markup=False)
            return
    lines: list[str] = []
    result = None
    try:
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), console=err, transient=False,
                      disable=not err.is_terminal) as progress:
            label = f"campaign {name}" if name else (f"run {resume}" if resume is not None else f"{case} on {backend}")
            task = progress.add_task(label, total=len(plan.tasks))

            def on_trial(rec: TrialRecord, tid: int) -> None:
                progress.advance(task)
                line = _trial_line(rec, tid)
                lines.append(line)
                if not as_json:
                    progress.console.print(line)

            result = camp.execute(store, plan, command=command, on_trial=on_trial, jobs=jobs,
                                  executor=executor, scheduler=scheduler)
    except KeyboardInterrupt:
        err.print("interrupted: finished trials are kept; the run is marked interrupted")
        store.close()
        sys.exit(EXIT_INTERRUPTED)
    except StoreError as exc:
        store.close()
        raise HarnessError(str(exc)) from exc
    except Exception as exc:  # a harness or backend failure outside any trial
        store.close()
        if isinstance(exc, click.ClickException):
            raise
        raise HarnessError(f"{type(exc).__name__}: {exc}") from exc
    store.close()
    counts = result.counts()
    judged = counts["success"] + counts["failure"] + counts["truncated"]
    rate = counts["success"] / judged if judged else 0.0
    summary: dict[str, Any] = {
        "run_id": result.run_id, "case": case if not name else None, "campaign": name,
        "backend": backend, "db": db, "seed": seed, "trials": plan.n_trials,
        "resumed": resume is not None, "skipped": result.skipped,
        "counts": counts, "success_rate": rate, "trial_ids": result.trial_ids,
    }
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        resumed = f" (resumed; {result.skipped} already saved)" if resume is not None else ""
        err.print(f"run {result.run_id}: {counts['success']}/{judged} successes "
                  f"({counts['error']} errors) recorded in {db}{resumed}; seed {seed}", markup=False)
    if min_success is not None and (judged == 0 or rate < min_success):
        raise click.ClickException(f"success rate {rate:.2f} is below --min-success {min_success:.2f}")


@cli.command()
@click.option("--trials", "n_trials", type=click.IntRange(min=1), default=3, show_default=True)
@click.option("--case", "case_name", type=CaseName(), default="hop-level", show_default=True,
              metavar="CASE", help="The case whose trials are timed.")
@click.option("--json", "as_json", is_flag=True)
@click.option("--process", is_flag=True,
              help="Instead: `pedictl run CASE --trials N` as a whole process against a plain loop of "
                   "pybullet_envs' Minitaur, in ticks per wall second (3 alternations, median).")
@click.option("--campaign", "campaign", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              metavar="FILE", help="Instead: the campaign FILE serial and with --jobs; wall-time ratio and "
                                   "whether both recorded the same trials bit for bit.")
@click.option("--jobs", type=click.IntRange(min=2), default=2, show_default=True, help="With --campaign.")
@click.option("--cell-trials", type=click.IntRange(min=1), default=None,
              help="With --campaign: this many trials per cell instead of the file's.")
def bench(n_trials: int, case_name: str, as_json: bool, process: bool = False, campaign: Path | None = None,
          jobs: int = 2, cell_trials: int | None = None) -> None:
    """Benchmark the trial loop of CASE against bare stepping of the same world (or, with
    --process / --campaign, whole processes)."""
    from rich.console import Console

    if process or campaign is not None:
        from pedictl import bench_process

        if process and campaign is not None:
            raise click.UsageError("--process and --campaign are two benchmarks; give one")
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
    from pedictl.bench import run_bench

    res = run_bench(n_trials=n_trials, case_name=case_name)
    if as_json:
        click.echo(json.dumps(res, indent=2))
        return
    c = Console()
    c.print(f"{case_name}, {n_trials} trials, {res['ticks']} control ticks")
    c.print(f"  simulated seconds per wall second: {res['realtime_factor_median']:.2f} (median of trials)")
    c.print(f"  control-tick compute p50 / p99: {res['tick_p50_us']:.0f} / {res['tick_p99_us']:.0f} µs "
            f"(state read + controller + QP + record)")
    c.print(f"  trial loop {res['loop_steps_per_s']:.0f} steps/s vs bare stepping "
            f"{res['bare_steps_per_s']:.0f} steps/s: ratio {res['ratio']:.2f} "
            f"(median of per-trial ratios {res['ratio_median_of_trials']:.2f}; "
            f"in CPU time {res['cpu_ratio_median_of_trials']:.2f})")
    c.print(f"  successes: {res['successes']}/{n_trials}")


def main() -> None:
    """Console entry point. Ctrl-C anywhere (not only inside the trial loop: while opening
    the database, building the world, importing) exits 130, never 1 (the gate's code)."""
    try:
        cli.main(standalone_mode=False)
    except click.exceptions.Abort:  # click's own spelling of a KeyboardInterrupt
        click.echo("interrupted", err=True)
        sys.exit(EXIT_INTERRUPTED)
    except KeyboardInterrupt:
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


if __name__ == "__main__":
    main()
