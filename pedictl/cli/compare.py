"""``pedictl compare`` (two selections of trials, e.g. simulation vs the robot) and
``pedictl import`` (physical trials logged elsewhere, as CSV, into the store).

Each command validates, calls one library function (:mod:`pedictl.analysis.compare`,
:mod:`pedictl.analysis.importer`) and formats. Exit codes: 0 done · 2 usage error (an empty selection,
selections sharing no mode graph, a malformed import file: one line on stderr) · 3 database or
I/O error.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import click
from rich.console import Console
from rich.table import Table
from rich.text import Text

from pedictl.cli.common import (
    DEFAULT_DB,
    EXIT_BAD_REFERENCE,
    HarnessError,
    _jsonable,
    open_readonly,
    refuse_in_memory,
    store_errors,
)


class UsageProblem(click.ClickException):
    """Bad input found past click's own parsing: one line on stderr, exit 2."""

    exit_code = EXIT_BAD_REFERENCE


def _print_sections(res: object) -> None:
    from pedictl.analysis import compare as compare_lib

    console = Console(highlight=False, soft_wrap=False)
    if not console.is_terminal:
        console = Console(highlight=False, soft_wrap=False, width=200)
    for title, head, rows in compare_lib.sections(res):
        t = Table(title=Text(title), title_justify="left")
        for h in head:
            t.add_column(Text(h))
        for r in rows:
            t.add_row(*[Text(c) for c in r])
        console.print(t)
    if res.skipped:
        console.print(Text("not traced: " + "; ".join(res.skipped)))


@click.command("compare")
@click.option("--a", "sel_a", multiple=True, metavar="KEY=VALUE",
              help="Selection A: backend=, case=, run=, outcome=, trial=ID[,ID...]. Repeat to "
                   "combine keys (trial= ids accumulate; another key twice is refused).")
@click.option("--b", "sel_b", multiple=True, metavar="KEY=VALUE",
              help="Selection B, likewise. Required on one database: B is never 'everything "
                   "else', and A and B must not share a trial.")
@click.option("--case", help="Case of both selections (unless one names its own).")
@click.option("--db", default=DEFAULT_DB, show_default=True, metavar="PATH|URL",
              help="Trial database of both selections.")
@click.option("--db-a", metavar="PATH|URL", help="Database of selection A (default --db).")
@click.option("--db-b", metavar="PATH|URL", help="Database of selection B (default --db).")
@click.option("--channel", "channels", multiple=True, metavar="NAME",
              help="Channel to compare (repeatable; default: body and COM state).")
@click.option("--json", "as_json", is_flag=True, help="Print plain JSON.")
@click.option("--md", "as_md", is_flag=True, help="Print Markdown tables.")
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False, path_type=Path), metavar="FILE",
              help="Draw the overlay (hardware solid, simulation dotted): .png, .pdf or .svg.")
def compare_command(sel_a: tuple[str, ...], sel_b: tuple[str, ...], case: str | None, db: str,
                    db_a: str | None, db_b: str | None, channels: tuple[str, ...], as_json: bool,
                    as_md: bool, plot_file: Path | None) -> None:
    """Compare trials of selection A with selection B, aligned on their mode transitions.

    Example: pedictl compare --case mount-cart --a backend=pybullet --b backend=hardware
    """
    from pedictl.analysis import compare as compare_lib  # lazy: numpy and matplotlib only when used

    if as_json and as_md:
        raise UsageProblem("--json and --md exclude each other")
    if plot_file is not None:
        if plot_file.suffix.lower() not in (".png", ".pdf", ".svg"):
            raise UsageProblem(f"--plot {str(plot_file)!r}: use a .png, .pdf or .svg file")
        if not plot_file.parent.is_dir():
            raise HarnessError(f"cannot write {str(plot_file)!r}: directory "
                               f"{str(plot_file.parent)!r} does not exist")
    try:
        fa = compare_lib.parse_selection(sel_a, case)
        fb = compare_lib.parse_selection(sel_b, case)
    except compare_lib.SelectionError as exc:
        raise UsageProblem(str(exc)) from None
    same_db = _same_database(db_a or db, db_b or db)
    if same_db and (not sel_a or not sel_b):
        missing = " and ".join(o for o, sel in (("--a", sel_a), ("--b", sel_b)) if not sel)
        raise UsageProblem(f"give two selections: {missing} missing (on one database B is "
                           f"not 'everything else'; or name two with --db-a/--db-b)")
    with open_readonly(db_a or db) as store_a, open_readonly(db_b or db) as store_b:
        with store_errors():
            try:
                res = compare_lib.compare_stores(store_a, fa, store_b, fb, channels or None,
                                                 same_store=same_db)
            except compare_lib.SelectionError as exc:
                raise UsageProblem(str(exc)) from None
    if plot_file is not None:
        try:
            compare_lib.plot_overlay(res, plot_file, channels or None)
        except OSError as exc:
            raise HarnessError(f"cannot write {str(plot_file)!r}: {exc.strerror or exc}") from None
    if as_json:
        click.echo(json.dumps(_jsonable(res.to_dict()), indent=2, allow_nan=False))
    elif as_md:
        click.echo(compare_lib.to_markdown(res))
    else:
        _print_sections(res)
    if plot_file is not None:
        click.echo(f"wrote {plot_file}", err=True)


def _same_database(a: str, b: str) -> bool:
    """Whether two --db values name one database (the same file, or the same URL)."""
    if a == b:
        return True
    try:
        return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)
    except OSError:
        return False


COMMANDS: list[click.Command] = [compare_command]


def export_mcap_cli(db: str, trial_ids: list[int], out: object, run_id: int | None = None,
                    single_file: bool = False) -> None:
    """``pedictl export TRIAL [TRIAL ...] --format mcap [-o FILE|DIR] [--run RUN_ID]
    [--single-file]``. Called by ``export`` in cli/read.py.

    One trial: one MCAP file (to stdout when no -o is given). Several (or -o an existing
    directory, or one ending in /): one ``trial_<id>.mcap`` per trial into the directory -o, created if absent;
    with ``--single-file`` one file whose topics are prefixed ``/trial_<id>``. Every trial is
    checked (exists, has a trajectory) before anything is written."""
    from pedictl.analysis import export as export_lib
    from pedictl.analysis import mcap_export
    from pedictl.store.connect import database_files

    name = out if isinstance(out, str) else getattr(out, "name", "-")
    to_stdout = name in ("-", "<stdout>")
    with store_errors():
        protected = [] if to_stdout else database_files(db)

    def refuse_database(path: str | Path) -> None:
        # The CSV export's check: neither the database read nor any SQLite file is overwritten.
        try:
            export_lib.check_output(path, protected)
        except export_lib.OutputRefused as exc:
            raise UsageProblem(str(exc)) from None
    with open_readonly(db) as store:
        with store_errors():
            ids = list(dict.fromkeys(trial_ids))
            if run_id is not None:
                store.get_run(run_id)  # RunNotFound
                ids += [t.id for t in store.list_trials(run_id=run_id) if t.id not in ids]
            if not ids:
                raise UsageProblem(f"run {run_id} has no trials")
            mcap_export.check_trials(store, ids)
        as_dir = not to_stdout and (Path(name).is_dir() or name.endswith(("/", os.sep)))
        per_trial = not single_file and (len(ids) > 1 or as_dir)
        if per_trial:
            if to_stdout:
                raise UsageProblem(f"{len(ids)} trials: give -o DIR (one file per trial) or "
                                   f"--single-file")
            d = Path(name)
            if d.exists() and not d.is_dir():
                raise UsageProblem(f"-o {name!r} is a file; several trials go into a directory "
                                   f"(or use --single-file)")
            if not d.parent.is_dir():
                raise HarnessError(f"cannot write into {name!r}: directory {str(d.parent)!r} does not exist")
            for tid in ids:
                refuse_database(d / f"trial_{tid}.mcap")
            try:
                d.mkdir(exist_ok=True)
                paths = mcap_export.export_mcap_per_trial(store, ids, d)
            except OSError as exc:
                raise HarnessError(f"cannot write into {name!r}: {exc.strerror or exc}") from None
            click.echo(f"wrote {len(paths)} files to {name}: "
                       + ", ".join(p.name for p in paths), err=True)
            return
        if to_stdout:
            mcap_export.export_mcap(store, ids, click.get_binary_stream("stdout"))
            return
        if Path(name).is_dir():
            raise UsageProblem(f"-o {name!r} is a directory; --single-file writes one file")
        refuse_database(name)
        try:
            n = mcap_export.export_mcap(store, ids, name)
        except OSError as exc:
            raise HarnessError(f"cannot write {name!r}: {exc.strerror or exc}") from None
    what = f" of {len(ids)} trials (topics /trial_<id>/...)" if len(ids) > 1 else ""
    click.echo(f"wrote {n} messages{what} to {name}", err=True)


@click.command("import")
@click.argument("file", type=click.Path(exists=True, dir_okay=False))
@click.option("--case", required=True, help="The catalog case the trials ran (its criteria judge them).")
@click.option("--backend", default="hardware", show_default=True,
              help="Backend label of the trials (not a simulator's: pybullet is refused).")
@click.option("--db", default=DEFAULT_DB, show_default=True, metavar="PATH|URL",
              help="Trial database (created if absent).")
@click.option("--json", "as_json", is_flag=True, help="Print the imported trials as JSON.")
def import_command(file: str, case: str, backend: str, db: str, as_json: bool) -> None:
    """Import physical trials logged elsewhere from a CSV (docs/compare.md: the format) as one
    run, judged by CASE's criteria; a malformed file imports nothing (exit 2)."""
    from pedictl.execution.catalog import CASES
    from pedictl.analysis.importer import ImportFormatError, check_backend_label, import_csv
    from pedictl.store.writer import check_location

    if case not in CASES:
        raise UsageProblem(f"unknown case {case!r}; cases: {', '.join(sorted(CASES))}")
    try:
        check_backend_label(backend)
    except ValueError as exc:
        raise UsageProblem(str(exc)) from None
    refuse_in_memory(db, "would lose every imported trial when pedictl exits")
    with store_errors():
        check_location(db)  # a bad URL or directory: before the file is read
        try:
            # The database is opened (and created if absent) only to save the parsed and
            # judged trials: a malformed file creates nothing.
            res = import_csv(_OpenOnSave(db), file, case, backend)
        except ImportFormatError as exc:
            raise UsageProblem(str(exc)) from None
    rows = [{"trial_id": tid, "index": r.index, "outcome": r.outcome.value, "reason": r.reason}
            for tid, r in zip(res.trial_ids, res.records)]
    if as_json:
        click.echo(json.dumps({"run_id": res.run_id, "trials": rows}, indent=2))
        return
    for r in rows:
        click.echo(f"trial {r['trial_id']} ({case} #{r['index']}): {r['outcome']}"
                   + (f" — {r['reason']}" if r["reason"] else ""))
    click.echo(f"run {res.run_id}: imported {len(rows)} trial(s) into {db}", err=True)


class _OpenOnSave:
    """The store of ``import``, opened (created if absent) when the trials are saved."""

    def __init__(self, db: str) -> None:
        self.db = db

    def save_run_atomic(self, *args: object, **kwargs: object) -> object:
        from pedictl.store.writer import Store

        with Store.open(self.db, create=True) as store:
            return store.save_run_atomic(*args, **kwargs)


COMMANDS.append(import_command)
