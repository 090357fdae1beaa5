"""``pedictl report --format ...``: its options and its output, rows from
:mod:`pedictl.analysis.report_formats`, then the ``--min-success`` gate on every row.

``-o FILE`` writes the text formats to a file (``md``: the results document, e.g.
docs/results.md); ``--format html -o DIR`` writes a results page into a directory
(:mod:`pedictl.analysis.results_page`). Every output is checked before the database is read:
bad input (``-o`` without ``--format``, html without ``-o``, a file where a directory is wanted
or the reverse, a missing parent directory, an output that is or holds a database) is one line,
exit 2, and nothing is written.
"""

from __future__ import annotations

import re
import shlex
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import click

from pedictl.analysis.report_formats import (
    DEFAULT_BY,
    FORMATS,
    GROUP_KEYS,
    format_rows,
    markdown_document,
    report_rows,
)
from pedictl.cli.common import BadInput, HarnessError, open_readonly, store_errors


def format_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--format``, ``--by`` and ``-o`` of ``pedictl report`` (one decorator: cli/read.py
    stays small)."""
    f = click.option("-o", "--output", "out", metavar="FILE|DIR", default=None,
                     help="With --format: write to FILE instead of stdout (md: the results "
                          "document, e.g. docs/results.md); html: into the directory DIR "
                          "(index.html and its PNGs; created if absent).")(f)
    f = click.option("--by", "by", multiple=True, type=click.Choice(GROUP_KEYS),
                     help="With --format: group by these keys (repeatable; default case, "
                          "segment, backend, overrides).")(f)
    return click.option("--format", "fmt", type=click.Choice(FORMATS), default=None,
                        help="Per-group rows with key-metric medians: table, json, csv, md (a "
                             "document: provenance, rates, seeds) or html (a page with the "
                             "figures and snapshots; needs -o DIR).")(f)


def shown_db(db: str) -> str:
    """The database as the document names it: a URL's password is hidden."""
    return re.sub(r"^([a-z0-9+.-]+://[^:/@]*):[^@]*@", r"\1:***@", db, flags=re.I)


def command_line(db: str, case: str | None, backend: str | None, run_id: int | None,
                 min_success: float | None, fmt: str, by: Sequence[str], out: str | None) -> str:
    """The command that writes this output, spelled from its options (not from sys.argv: the
    same options always give the same line)."""
    args = ["pedictl", "report", "--db", shown_db(db)]
    for name, value in (("--case", case), ("--backend", backend), ("--run", run_id),
                        ("--min-success", min_success)):
        if value is not None:
            args += [name, f"{value:g}" if isinstance(value, float) else str(value)]
    for k in by:
        args += ["--by", k]
    args += ["--format", fmt] + (["-o", out] if out is not None else [])
    return shlex.join(args)


def _holds_database(d: Path, protected: Sequence[Path]) -> Path | None:
    """A database in directory ``d``: one of ``protected`` or any SQLite file directly in it."""
    from pedictl.analysis.export import SQLITE_HEADER

    for p in protected:
        try:
            if p.exists() and p.resolve().parent == d.resolve():
                return p
        except OSError:
            continue
    try:
        entries = list(d.iterdir())
    except OSError as exc:
        raise HarnessError(f"cannot read directory {str(d)!r}: {exc.strerror or exc}") from None
    for p in sorted(entries):
        try:
            if p.is_file():
                with open(p, "rb") as fh:
                    if fh.read(16) == SQLITE_HEADER:
                        return p
        except OSError:
            continue
    return None


def check_output(db: str, fmt: str, out: str | None) -> None:
    """Refuse an output that cannot be used, before anything is read or written (exit 2)."""
    if out is None:
        if fmt == "html":
            raise BadInput("--format html writes a page of several files; give -o DIR")
        return
    from pedictl.analysis.export import OutputRefused
    from pedictl.analysis.export import check_output as refuse_database
    from pedictl.store.connect import database_files

    with store_errors():
        protected = database_files(db)
    p = Path(out)
    parent = p.resolve().parent
    if not parent.is_dir():
        raise HarnessError(f"cannot write {out!r}: directory {str(parent)!r} does not exist")
    if fmt == "html":
        if p.exists() and not p.is_dir():
            raise BadInput(f"-o {out!r} exists and is not a directory; --format html writes "
                           f"a directory (index.html and its images)")
        if p.is_dir():
            found = _holds_database(p, protected)
            if found is not None:
                raise BadInput(f"-o {out!r} holds a database ({found.name}); give the page a "
                               f"directory of its own")
        return
    if p.is_dir():
        raise BadInput(f"-o {out!r} is a directory; --format {fmt} writes one file")
    try:
        refuse_database(p, protected)
    except OutputRefused as exc:
        raise BadInput(str(exc)) from None


def _write_text(out: str, text: str) -> None:
    """``text`` into ``out`` through a temporary file beside it, renamed into place; a device
    or pipe (/dev/null, /dev/stdout, a FIFO) is written directly, never replaced by a file."""
    from common.tempfiles import write_atomic

    p = Path(out)
    try:
        if p.exists() and not p.is_file():
            with open(p, "w", encoding="utf-8") as fh:
                fh.write(text)
            return
        write_atomic(p, text.encode("utf-8"))
    except OSError as exc:
        raise HarnessError(f"cannot write {out!r}: {exc.strerror or exc}") from None


def report_cli(db: str, case: str | None, backend: str | None, run_id: int | None,
               min_success: float | None, fmt: str, by: Sequence[str], out: str | None = None) -> None:
    """``pedictl report --format ...``: print (or write, with ``-o``) the rows, then apply
    ``--min-success`` (exit 1) to every row, whatever the format."""
    check_output(db, fmt, out)
    command = command_line(db, case, backend, run_id, min_success, fmt, by, out)
    with open_readonly(db) as store:
        if run_id is not None:
            store.get_run(run_id)  # a run that does not exist is bad input (exit 2)
        rows = report_rows(store, case=case, backend=backend, run_id=run_id, by=tuple(by) or DEFAULT_BY)
        if fmt == "html":
            from pedictl.analysis.results_page import write_results_page

            with store_errors():
                try:
                    page = write_results_page(store, rows, out, shown_db(db), command,
                                              backend=backend, run_id=run_id)
                except OSError as exc:
                    raise HarnessError(f"cannot write into {out!r}: {exc.strerror or exc}") from None
            drawn = sum(s.image is not None for s in [*page.figures, *page.snapshots])
            click.echo(f"wrote {Path(str(out)) / 'index.html'}: {len(rows)} row(s), "
                       f"{drawn} image(s)", err=True)
        elif fmt == "md":
            text = markdown_document(rows, store.list_runs(), shown_db(db), command)
        else:
            text = format_rows(rows, fmt) if rows or fmt in ("json", "csv") else "No trials match."
    if fmt != "html":
        if out is None:
            click.echo(text.rstrip("\n"))
        else:
            _write_text(out, text.rstrip("\n") + "\n")
            click.echo(f"wrote {out}: {len(rows)} row(s)", err=True)
    if min_success is None:
        return
    if not rows:
        raise click.ClickException(f"no trials to judge against --min-success {min_success:g}")
    failing = [r for r in rows if r.rate is None or r.rate < min_success]
    if failing:
        raise click.ClickException(
            f"success rate below {min_success:g} in {len(failing)} group(s): " + "; ".join(
                "/".join(r.group.values()) + (f" {r.rate:.3f} ({r.successes}/{r.n})" if r.rate is not None
                                              else " no judged trials") for r in failing))
