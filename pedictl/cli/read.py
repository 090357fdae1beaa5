"""Read-only CLI commands over the trial database: ``trials``, ``show``, ``report``, ``export``.

Each command validates its options, opens the store read-only (``create=False``: nothing is
created or written), calls one library function and formats the result: rich tables on
stdout, or plain JSON with ``--json``. Errors are one line on stderr.

Exit codes: 0 done (and any ``--min-success`` gate passed); 1 a gate failed; 2 usage error
(click's own), an asked-for trial/run that does not exist or has no trajectory, an output that
would overwrite a database; 3 database or harness error (missing or foreign database, schema
too new, I/O, an output file that cannot be written).

The commands are plain ``click.Command`` objects; register them on the main group with
``register(group)`` or ``group.add_command(cmd)`` for ``cmd`` in ``COMMANDS``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import sys
from typing import TYPE_CHECKING, Any

import os

import click
from rich.console import Console
from rich.table import Table
from rich.text import Text

if TYPE_CHECKING:  # the store (SQLAlchemy) and numpy are imported when a command runs
    from pedictl.analysis import report as report_lib
    from pedictl.store.reader import RunSummary, TrialDetail

# Outcome values, spelled here so that building the CLI imports no numpy (pedictl.records
# does); a test keeps them equal to pedictl.records.Outcome.
OUTCOMES = ("success", "failure", "truncated", "error")
from pedictl.cli.common import (
    ID_TYPE,
    BadInput,
    Fraction,
    HarnessError,
    _jsonable,
    db_option,
    json_option,
    open_readonly,
    store_errors,
)
from pedictl.cli.report_formats import format_options

def _echo_json(obj: Any) -> None:
    click.echo(json.dumps(_jsonable(obj), indent=2, allow_nan=False))


def _console() -> Console:
    # Built per call so it writes to the current sys.stdout (click's CliRunner swaps it).
    # Piped output gets a wide virtual terminal instead of rich's 80 columns, so that tables
    # are not cut into ellipses for grep/less; tables only grow as wide as their content.
    console = Console(highlight=False, soft_wrap=False)
    if not console.is_terminal:
        console = Console(highlight=False, soft_wrap=False, width=200)
    return console


def _num(v: Any, fmt: str = "{:.6g}") -> str:
    """A number for a table cell; None (unknown) as a dash, non-numbers as their text."""
    if v is None:
        return "—"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    return fmt.format(v)


def _time(unix_s: float | None) -> str:
    if unix_s is None:
        return "—"
    return _dt.datetime.fromtimestamp(unix_s).astimezone().strftime("%Y-%m-%d %H:%M:%S %z")


_OUTCOME_STYLE = {"success": "green", "failure": "red", "truncated": "yellow", "error": "magenta"}


def _outcome(o: Any) -> Text:
    value = getattr(o, "value", o)
    return Text(value, style=_OUTCOME_STYLE.get(value, ""))


def _t(v: Any) -> Text:
    """Cell text taken literally (units like "[m]" must not be read as rich markup)."""
    return Text(str(v))


def _flatten(d: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """{"target": {"x_m": 0.4}} -> [("target.x_m", 0.4)] for a two-column params table."""
    out: list[tuple[str, Any]] = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.extend(_flatten(v, key + "."))
        else:
            out.append((key, v))
    return out


# --------------------------------------------------------------------------- trials


@click.command("trials")
@click.option("--case", help="Only this case (catalog name).")
@click.option("--outcome", type=click.Choice(OUTCOMES), help="Only this outcome.")
@click.option("--run", "run_id", type=ID_TYPE, metavar="RUN_ID", help="Only trials of this run.")
@click.option("--backend", help="Only this backend (pybullet, hardware).")
@click.option("--limit", type=click.IntRange(min=1), metavar="N", help="Only the newest N.")
@click.option("--metric", "metrics", multiple=True, metavar="NAME",
              help="Add a column with this metric (repeatable).")
@json_option
@db_option
def trials_command(
    case: str | None, outcome: str | None, run_id: int | None, backend: str | None,
    limit: int | None, metrics: tuple[str, ...], as_json: bool, db: str,
) -> None:
    """List trials, oldest first, with their outcome and reason."""
    with open_readonly(db) as store:
        if run_id is not None:
            store.get_run(run_id)  # a run that does not exist is bad input, not "no trials"
        rows = store.list_trials(case=case, outcome=outcome, run_id=run_id, backend=backend,
                                 limit=limit, metrics=metrics)
    if as_json:
        _echo_json([r.to_dict() for r in rows])
        return
    console = _console()
    if not rows:
        console.print("No trials match.")
        return
    table = Table(title=_t(f"{len(rows)} trial(s) in {db}"), title_justify="left")
    for col, just in [("id", "right"), ("run", "right"), ("case", "left"), ("backend", "left"),
                      ("idx", "right"), ("seed", "right"), ("outcome", "left"),
                      ("wall [s]", "right")]:
        table.add_column(_t(col), justify=just)  # type: ignore[arg-type]
    for m in metrics:
        table.add_column(_t(m), justify="right")
    table.add_column("reason", overflow="fold")
    for r in rows:
        table.add_row(
            str(r.id), str(r.run_id), _t(r.case), _t(r.backend), str(r.idx), str(r.seed),
            _outcome(r.outcome), f"{r.duration_s:.2f}",
            *[_num(r.metrics.get(m)) for m in metrics], _t(r.reason),
        )
    console.print(table)


# --------------------------------------------------------------------------- show


@click.command("show")
@click.argument("trial_id", metavar="TRIAL", type=ID_TYPE)
@json_option
@db_option
def show_command(trial_id: int, as_json: bool, db: str) -> None:
    """Show one trial: outcome, provenance, metrics, params, transitions, predictions."""
    with open_readonly(db) as store:
        detail = store.get_trial(trial_id)
    notes = _recording_notes(detail)
    if as_json:
        _echo_json({**detail.to_dict(), **({"notes": notes} if notes else {})})
        return
    _print_detail(_console(), detail)
    for note in notes:
        click.echo(f"Note: {note}", err=True)


# The recorder version (pedictl.execution.recorder.RECORDER_VERSION) from which a task's later segments
# record their own driver's QP channels; runs recorded before have no "recorder" version.
_TASK_DRIVER_FIXED = 2


def _recording_notes(d: TrialDetail) -> list[str]:
    """What is known to be wrong in a trial's recorded channels (fixed since, not repairable)."""
    reached = [sg for sg in d.segments[1:] if sg.t0_s is not None and math.isfinite(sg.t0_s)]
    if not reached or not d.channels:
        return []
    try:
        version = int(d.run.versions.get("recorder", 1))
    except (TypeError, ValueError):
        version = 1
    if version >= _TASK_DRIVER_FIXED:
        return []
    return [f"recorded before recorder version {_TASK_DRIVER_FIXED}: the cmd_*, f_* and qp_* "
            f"channels after the first segment ({d.segments[0].name}; from t = "
            f"{reached[0].t0_s:.3f} s) repeat the first segment's last values, not what "
            f"{', '.join(sg.name for sg in reached)} commanded"]


def _print_detail(console: Console, d: TrialDetail) -> None:
    head = Table.grid(padding=(0, 2))
    head.add_column(style="bold")
    head.add_column()
    run = d.run
    for k, v in [
        ("trial", f"{d.id}  ({d.case} / {d.backend}, index {d.idx} of run {d.run_id})"),
        ("outcome", _outcome(d.outcome)),
        ("reason", _t(d.reason or "—")),
        ("seed", str(d.seed)),
        ("started", _time(d.started_at)),
        ("wall time [s]", f"{d.duration_s:.3f}"),
        ("sim time [s]", f"{d.sim_time_s:.3f}"),
        ("trajectory", f"{d.n_ticks} ticks x {len(d.channels)} channels" if d.channels else "—"),
        ("command", _t(run.command)),
        ("run", f"{run.id}  {run.shown_status}, {run.n_saved}/{run.n_trials} trials saved"),
        ("git commit", run.git_commit or "—"),
        ("host", _t(run.host)),
        ("config hash", run.config_hash),
        ("versions", _t(", ".join(f"{k} {v}" for k, v in sorted(run.versions.items())))),
    ]:
        head.add_row(k, v if isinstance(v, Text) else _t(v))
    console.print(head)

    if d.metrics:
        t = Table(title="metrics", title_justify="left")
        t.add_column("name")
        t.add_column("value", justify="right")
        for name, value in d.metrics.items():
            t.add_row(_t(name), _num(value))
        console.print(t)

    if d.params:
        t = Table(title="params", title_justify="left")
        t.add_column("name")
        t.add_column("value")
        for name, value in _flatten(d.params):
            t.add_row(_t(name), _t(json.dumps(_jsonable(value))))
        console.print(t)

    task = len(d.segments) > 1
    if task:
        t = Table(title="segments (behaviors of the task, each judged on its own span)", title_justify="left")
        for col, just in [("#", "right"), ("behavior", "left"), ("outcome", "left"), ("t0 [s]", "right"),
                          ("t1 [s]", "right"), ("transitions", "right"), ("reason", "left")]:
            t.add_column(_t(col), justify=just)  # type: ignore[arg-type]
        for i, sg in enumerate(d.segments):
            t.add_row(str(i), _t(sg.name), _outcome(sg.outcome), _num(sg.t0_s, "{:.4f}"),
                      _num(sg.t1_s, "{:.4f}"), str(len(sg.transitions)), _t(sg.reason or "—"))
        console.print(t)

    if d.transitions:
        t = Table(title="transitions", title_justify="left")
        cols = [("#", "right"), ("t [s]", "right")] + ([("segment", "left")] if task else [])
        for col, just in cols + [("from", "left"), ("to", "left"), ("guard", "left"), ("state", "left")]:
            t.add_column(_t(col), justify=just)  # type: ignore[arg-type]
        owner = {id(tr): sg.name for sg in d.segments for tr in sg.transitions}
        for i, tr in enumerate(d.transitions):
            state = ", ".join(f"{k}={_num(v, '{:.4g}')}" for k, v in tr.state.items())
            seg = [_t(owner.get(id(tr), "?"))] if task else []
            t.add_row(str(i), f"{tr.t_s:.4f}", *seg, _t(tr.src), _t(tr.dst), _t(tr.guard), _t(state))
        console.print(t)

    if d.predictions:
        t = Table(title="predictions (error = actual - predicted)", title_justify="left")
        for col, just in [("name", "left"), ("t [s]", "right"), ("quantity", "left"),
                          ("unit", "left"), ("predicted", "right"), ("actual", "right"),
                          ("error", "right")]:
            t.add_column(_t(col), justify=just)  # type: ignore[arg-type]
        for p in d.predictions:
            err = None if p.actual is None else p.actual - p.predicted
            t.add_row(_t(p.name), f"{p.t_s:.4f}", _t(p.quantity), _t(p.unit),
                      _num(p.predicted), _num(p.actual), _num(err))
        console.print(t)


# --------------------------------------------------------------------------- report


@click.command("report")
@click.option("--case", help="Only this case.")
@click.option("--backend", help="Only this backend.")
@click.option("--run", "run_id", type=ID_TYPE, metavar="RUN_ID", help="Only trials of this run.")
@click.option("--min-success", type=Fraction(), metavar="R",
              help="Exit 1 if any group's success rate is below R (0..1), or nothing was judged.")
@json_option
@format_options
@db_option
def report_command(
    case: str | None, backend: str | None, run_id: int | None, min_success: float | None,
    as_json: bool, db: str, fmt: str | None = None, by: tuple[str, ...] = (),
    out: str | None = None,
) -> None:
    """Success rate per (case, segment, backend, configuration) with 95 % Wilson intervals.

    Error trials (harness failures) are counted but left out of the rate; truncated trials
    count as not successful. Trials with other objects or --set values are other rows; a task
    has a row for the whole and one per behavior segment.
    """
    if by and fmt is None:
        raise BadInput("--by groups the rows of --format (table, json, csv or md); add --format")
    if out is not None and fmt is None:
        raise BadInput("-o writes the output of --format (md, html, ...); add --format")
    if as_json and fmt is not None:
        raise BadInput(f"--json and --format {fmt} are two outputs; give one (--format json for "
                       f"per-group rows as JSON)")
    if fmt is not None:  # per-group rows with key metrics: pedictl/cli/report_formats.py
        from pedictl.cli.report_formats import report_cli

        return report_cli(db, case, backend, run_id, min_success, fmt, by, out)
    from pedictl.analysis import report as report_lib

    with open_readonly(db) as store:
        if run_id is not None:
            store.get_run(run_id)  # a run that does not exist is bad input (exit 2)
        groups = report_lib.success_table(store, case=case, backend=backend, run_id=run_id)
        unfinished_ids = sorted({r for g in groups for r in g.unfinished_runs})
        states = {r.id: r.shown_status for r in store.list_runs() if r.id in set(unfinished_ids)}
    failing = report_lib.below_threshold(groups, min_success) if min_success is not None else []
    duplicates = sum(g.duplicates for g in groups)
    unfinished = [{"run": r, "status": states.get(r, "?")} for r in unfinished_ids]

    if as_json:
        _echo_json({
            "groups": [g.to_dict() for g in groups],
            "duplicates_ignored": duplicates,
            "unfinished_runs": unfinished,
            "min_success": min_success,
            "below_min_success": [g.label for g in failing],
        })
    else:
        _print_report(_console(), groups, db)
        notes = []
        if duplicates:
            notes.append(f"{duplicates} duplicate trial(s) ignored: same case, configuration, "
                         f"seed and index as a trial counted above")
        if unfinished:
            notes.append("includes trials of runs that did not complete: " + ", ".join(
                f"run {u['run']} ({u['status']})" for u in unfinished))
        for note in notes:
            click.echo(f"Note: {note}", err=True)

    if min_success is None:
        return
    if not groups:
        raise click.ClickException(f"no trials to judge against --min-success {min_success:g}")
    if failing:
        raise click.ClickException(
            f"success rate below {min_success:g} in {len(failing)} group(s): "
            + "; ".join(
                f"{g.label} "
                + (f"{g.rate:.3f} ({g.successes}/{g.n})" if g.rate is not None
                   else "no judged trials")
                for g in failing
            )
        )


def _print_report(console: Console, groups: list[report_lib.GroupStats], db: str) -> None:
    if not groups:
        console.print("No trials match.")
        return
    table = Table(title=_t(f"Success rates in {db} (errors excluded from n; each trial key once; "
                           f"different configurations never pooled)"), title_justify="left")
    tasks = any(g.segment == "task" or g.not_reached for g in groups)
    cols = [("case", "left"), ("segment", "left"), ("backend", "left"), ("variant", "left"), ("n", "right"),
            ("success", "right"), ("failure", "right"), ("truncated", "right"), ("error", "right")]
    cols += [("not reached", "right")] if tasks else []
    cols += [("rate", "right"), ("95% CI", "right")]
    for col, just in cols:
        table.add_column(_t(col), justify=just)  # type: ignore[arg-type]
    for g in groups:
        row = [_t(g.case), _t(g.segment), _t(g.backend), _t(g.variant), str(g.n), str(g.successes),
               str(g.failures), str(g.truncated), str(g.errors)]
        row += [str(g.not_reached)] if tasks else []
        row += [_num(g.rate, "{:.3f}"), _t(f"[{g.lower:.3f}, {g.upper:.3f}]")]
        table.add_row(*row)
    console.print(table)


# --------------------------------------------------------------------------- export


@click.command("export")
@click.argument("trial_ids", metavar="TRIAL [TRIAL ...]", type=ID_TYPE, nargs=-1)
@click.option("--format", "fmt", type=click.Choice(["csv", "mcap"]), default="csv", show_default=True,
              help="Output format.")
@click.option("-o", "--output", "out", type=click.Path(allow_dash=True),
              default="-", metavar="FILE|DIR",
              help="Write here instead of stdout; several trials in MCAP: a directory, one "
                   "trial_<id>.mcap per trial (created if absent).")
@click.option("--run", "run_id", type=ID_TYPE, metavar="RUN_ID",
              help="MCAP: every trial of this run (besides any TRIAL given).")
@click.option("--single-file", is_flag=True,
              help="MCAP: all trials in one file, each trial's topics under /trial_<id>.")
@db_option
def export_command(trial_ids: tuple[int, ...], fmt: str, out: str, run_id: int | None,
                   single_file: bool, db: str) -> None:
    """Export trials: CSV (one trial: one column per channel, "name [unit]", one row per tick)
    or MCAP (one or several trials: one file each into a directory, or --single-file)."""
    from pedictl.analysis import export as export_lib
    from pedictl.store.connect import database_files

    if not out.strip():
        raise BadInput("-o '': give a file name (or - for stdout)")
    suffix = os.path.splitext(out)[1].lower() if out != "-" else ""
    if suffix in (".mcap", ".csv") and suffix != f".{fmt}":
        raise BadInput(f"-o {out!r} ends in {suffix} but the format is {fmt}; "
                       f"add --format {suffix[1:]} or name the file .{fmt}")
    if fmt == "mcap":  # binary: pedictl/analysis/mcap_export.py (the CLI glue is in cli/compare.py)
        from pedictl.cli.compare import export_mcap_cli

        if not trial_ids and run_id is None:
            raise BadInput("name a TRIAL (or several, or --run RUN_ID) to export")
        # The output files are checked not to be databases (export.check_output, as for CSV)
        # by export_mcap_cli, before anything is written.
        return export_mcap_cli(db, list(trial_ids), out, run_id=run_id, single_file=single_file)
    if single_file or run_id is not None:
        raise BadInput("--single-file and --run go with --format mcap (CSV exports one trial)")
    if len(trial_ids) != 1:
        raise BadInput("CSV exports one trial at a time; name one TRIAL (several: --format mcap)")
    (trial_id,) = trial_ids
    if out != "-" and os.path.isdir(out):
        raise BadInput(f"-o {out!r} is a directory; CSV writes one file")
    # The trajectory is read before anything is opened for writing, so a bad TRIAL leaves
    # no file behind; the output is checked not to be a database (the one read, or any).
    with open_readonly(db) as store:
        traj = store.get_trajectory(trial_id)
    if out == "-":
        try:
            export_lib.write_csv(traj, sys.stdout)
            sys.stdout.flush()
        except BrokenPipeError:  # `export 1 | head -1`: the reader has what it wanted
            _drop_stdout()
            return
        except OSError as exc:
            raise HarnessError(f"cannot write to stdout: {exc.strerror or exc}") from None
        return
    with store_errors():
        protected = database_files(db)
    try:
        n_rows = export_lib.write_csv_file(traj, out, protected)
    except export_lib.OutputRefused as exc:
        raise BadInput(str(exc)) from None
    except export_lib.OutputFailed as exc:
        raise HarnessError(str(exc.strerror)) from None
    click.echo(f"wrote {n_rows} rows to {out}", err=True)


def _drop_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so that Python's flush at exit does
    not report the pipe again."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


# --------------------------------------------------------------------------- runs


_STATUS_STYLE = {"completed": "green", "running": "cyan", "interrupted": "yellow",
                 "failed": "red", "abandoned": "magenta"}


@click.command("runs")
@click.option("--status", type=click.Choice(sorted(_STATUS_STYLE)), help="Only runs shown with this status.")
@click.option("--limit", type=click.IntRange(min=1), metavar="N", help="Only the newest N.")
@json_option
@db_option
def runs_command(status: str | None, limit: int | None, as_json: bool, db: str) -> None:
    """List runs, oldest first: status (a run left running by a dead process is shown as
    abandoned), trials saved of planned, seed, host and command."""
    with open_readonly(db) as store:
        runs = store.list_runs()
    if status is not None:
        runs = [r for r in runs if r.shown_status == status]
    if limit is not None:
        runs = runs[-limit:]
    if as_json:
        _echo_json([_run_json(r) for r in runs])
        return
    console = _console()
    if not runs:
        console.print("No runs match.")
        return
    table = Table(title=_t(f"{len(runs)} run(s) in {db}"), title_justify="left")
    for col, just in [("id", "right"), ("status", "left"), ("case", "left"), ("backend", "left"),
                      ("saved", "right"), ("seed", "right"), ("started", "left"),
                      ("host / pid", "left"), ("command", "left")]:
        table.add_column(_t(col), justify=just)  # type: ignore[arg-type]
    for r in runs:
        table.add_row(
            str(r.id), Text(r.shown_status, style=_STATUS_STYLE.get(r.shown_status, "")),
            _t(r.case), _t(r.backend), f"{r.n_saved}/{r.n_trials}", str(r.seed),
            _time(r.started_at), _t(f"{r.host} / {r.pid if r.pid is not None else '—'}"),
            _t(r.command),
        )
    console.print(table)


def _run_json(r: RunSummary) -> dict[str, Any]:
    return {"id": r.id, "status": r.shown_status, "stored_status": r.status.value,
            "case": r.case, "backend": r.backend, "n_saved": r.n_saved, "n_trials": r.n_trials,
            "seed": r.seed, "config_hash": r.config_hash, "host": r.host, "pid": r.pid,
            "started_at": r.started_at, "ended_at": r.ended_at, "heartbeat_at": r.heartbeat_at,
            "command": r.command, "git_commit": r.git_commit}


COMMANDS: list[click.Command] = [trials_command, show_command, report_command, export_command,
                                 runs_command]


def register(group: click.Group) -> None:
    """Add every read command to ``group``."""
    for cmd in COMMANDS:
        group.add_command(cmd)
