"""``pedictl report --format ...``: its options and its output, rows from
:mod:`pedictl.analysis.report_formats`, then the ``--min-success`` gate on every row."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import click

from pedictl.analysis.report_formats import DEFAULT_BY, FORMATS, GROUP_KEYS, format_rows, report_rows
from pedictl.cli.common import open_readonly


def format_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--format`` and ``--by`` of ``pedictl report`` (one decorator: cli/read.py stays small)."""
    f = click.option("--by", "by", multiple=True, type=click.Choice(GROUP_KEYS),
                     help="With --format: group by these keys (repeatable; default case, "
                          "segment, backend, overrides).")(f)
    return click.option("--format", "fmt", type=click.Choice(FORMATS), default=None,
                        help="Per-group rows with key-metric medians: table, json, csv or md.")(f)


def report_cli(db: str, case: str | None, backend: str | None, run_id: int | None,
               min_success: float | None, fmt: str, by: Sequence[str]) -> None:
    """``pedictl report --format ...``: print the rows, then apply ``--min-success`` (exit 1)
    to every row, whatever the format."""
    with open_readonly(db) as store:
        rows = report_rows(store, case=case, backend=backend, run_id=run_id, by=tuple(by) or DEFAULT_BY)
    if rows or fmt in ("json", "csv"):
        click.echo(format_rows(rows, fmt))
    else:
        click.echo("No trials match.")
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
