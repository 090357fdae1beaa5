"""The ``pedictl`` command line: each command validates, calls one library function, formats.

Exit codes: 0 done (and any --min-success gate passed) · 1 a gate failed · 2 usage error ·
3 harness or backend error · 130 interrupted (finished trials are kept).
"""

from __future__ import annotations

import json
import shlex
import sys
from typing import Any

import click
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from pedictl.backends import BACKENDS
from pedictl.catalog import CASES
from pedictl.cli_compare import COMMANDS as COMPARE_COMMANDS
from pedictl.cli_emulate import backend_options_for_run, emulate_robot
from pedictl.cli_plot import plot_command
from pedictl.cli_read import COMMANDS as READ_COMMANDS
from pedictl.cli_read import DEFAULT_DB, HarnessError, store_errors
from pedictl.records import TrialRecord
from pedictl.runner import TrialSettings

EXIT_INTERRUPTED = 130


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="pedictl")
def cli() -> None:
    """pedictl: run, record and report Minitaur pedipulation trials."""


for _cmd in READ_COMMANDS + COMPARE_COMMANDS:
    cli.add_command(_cmd)
cli.add_command(plot_command)
cli.add_command(emulate_robot)


def _trial_line(rec: TrialRecord, tid: int) -> str:
    m = rec.metrics
    mark = {"success": "[green]success[/]", "failure": "[red]failure[/]"}.get(rec.outcome.value, f"[yellow]{rec.outcome.value}[/]")
    errs = ""
    if "takeoff_err_xd_mps" in m:
        errs = (f" take-off err (phi, xd, zd) = ({m['takeoff_err_phi_rad']:+.3f} rad, "
                f"{m['takeoff_err_xd_mps']:+.3f}, {m['takeoff_err_zd_mps']:+.3f} m/s)")
    why = f" — {rec.reason}" if rec.reason else ""
    return f"trial {tid} ({rec.case} #{rec.index}): {mark}{errs}{why}"


@cli.command()
@click.argument("case", type=click.Choice(sorted(CASES)), default="hop-level", metavar="CASE")
@click.option("--trials", "n_trials", type=click.IntRange(min=1), default=5, show_default=True,
              help="Number of trials.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Run seed; trial i uses SeedSequence([seed, i]).")
@click.option("--db", default=DEFAULT_DB, show_default=True, help="Database path or SQLAlchemy URL.")
@click.option("--backend", type=click.Choice(sorted(BACKENDS)), default="pybullet", show_default=True)
@click.option("--robot", default=None, metavar="URL",
              help="--backend hardware: the robot bridge or emulator, udp://HOST:PORT.")
@click.option("--yes", is_flag=True, help="--backend hardware: arm the motors without asking.")
@click.option("--gui", is_flag=True, help="Show the pybullet GUI (needs a screen; runs in real time).")
@click.option("--max-time", "max_time_s", type=click.FloatRange(min=0.1), default=6.0, show_default=True,
              help="Per-trial limit of simulated time [s]; reaching it truncates the trial.")
@click.option("--min-success", type=click.FloatRange(0.0, 1.0), default=None,
              help="Exit 1 unless at least this fraction of the judged trials succeeded.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a case parameter, e.g. --set ground_friction=0.8 (repeatable).")
@click.option("--object-file", type=click.Path(dir_okay=False), default=None,
              help="A TOML file describing the object to mount (see README: Objects).")
@click.option("--randomize", is_flag=True,
              help="Per-trial draws of object placement, friction and mass (mount cases).")
@click.option("--json", "as_json", is_flag=True, help="Print the run's summary as JSON on stdout.")
def run(case: str, n_trials: int, seed: int, db: str, backend: str, robot: str | None, yes: bool, gui: bool,
        max_time_s: float,
        min_success: float | None, overrides: tuple[str, ...], object_file: str | None,
        randomize: bool, as_json: bool) -> None:
    """Run TRIALS trials of CASE (default hop-level) and record them in the database."""
    from pedictl.campaign import run_campaign
    from pedictl.catalog import BadOverride, get_case
    from pedictl.store import Store

    sets: dict[str, str] = {}
    for item in overrides:
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise click.BadParameter(f"{item!r} is not KEY=VALUE", param_hint="'--set'")
        sets[key.strip()] = value.strip()
    backend_options = backend_options_for_run(backend, robot, yes, gui)
    the_case = get_case(case)
    for flag, key, value in (("--object-file", "object", object_file), ("--randomize", "randomize", "true" if randomize else None)):
        if value is None:
            continue
        if key not in the_case.params:
            raise click.BadParameter(f"{case} takes no {flag}", param_hint=f"'{flag}'")
        sets[key] = value
    try:
        the_case.resolve(sets)
    except BadOverride as exc:
        raise click.BadParameter(str(exc), param_hint="'--set'") from None
    if "object" in sets:
        from objects import ObjectFileError, load_object

        try:
            load_object(sets["object"])
        except ObjectFileError as exc:
            raise click.BadParameter(str(exc), param_hint="'--object-file'") from None
    err = Console(stderr=True)
    with store_errors():
        store = Store.open(db, create=True)
    # The command as it resolved (every option spelled out), so it reproduces the run.
    parts = ["pedictl", "run", case, "--trials", str(n_trials), "--seed", str(seed), "--db", db,
             "--backend", backend, "--max-time", repr(max_time_s)]
    parts += ["--robot", robot] * (robot is not None) + ["--yes"] * yes
    parts += ["--gui"] * gui + (["--min-success", repr(min_success)] if min_success is not None else [])
    for key, value in sets.items():
        parts += ["--set", f"{key}={value}"]
    command = " ".join(shlex.quote(a) for a in parts)
    lines: list[str] = []
    result = None
    try:
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), console=err, transient=False) as progress:
            task = progress.add_task(f"{case} on {backend}", total=n_trials)

            def on_trial(rec: TrialRecord, tid: int) -> None:
                progress.advance(task)
                line = _trial_line(rec, tid)
                lines.append(line)
                if not as_json:
                    progress.console.print(line)

            result = run_campaign(
                store, case, n_trials, seed, backend_name=backend, backend_options=backend_options,
                settings=TrialSettings(max_time_s=max_time_s), command=command, on_trial=on_trial,
                overrides=sets,
            )
    except KeyboardInterrupt:
        err.print("interrupted: finished trials are kept; the run is marked interrupted")
        store.close()
        sys.exit(EXIT_INTERRUPTED)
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
        "run_id": result.run_id, "case": case, "backend": backend, "db": db, "trials": n_trials,
        "counts": counts, "success_rate": rate, "trial_ids": result.trial_ids,
    }
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        err.print(f"run {result.run_id}: {counts['success']}/{judged} successes "
                  f"({counts['error']} errors) recorded in {db}")
    if min_success is not None and (judged == 0 or rate < min_success):
        raise click.ClickException(f"success rate {rate:.2f} is below --min-success {min_success:.2f}")


@cli.command()
@click.option("--trials", "n_trials", type=click.IntRange(min=1), default=3, show_default=True)
@click.option("--case", "case_name", type=click.Choice(sorted(CASES)), default="hop-level", show_default=True,
              metavar="CASE", help="The case whose trials are timed.")
@click.option("--json", "as_json", is_flag=True)
def bench(n_trials: int, case_name: str, as_json: bool) -> None:
    """Benchmark the trial loop of CASE against bare stepping of the same world."""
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
    """Console entry point."""
    try:
        cli.main(standalone_mode=True)
    except KeyboardInterrupt:
        sys.exit(EXIT_INTERRUPTED)


if __name__ == "__main__":
    main()
