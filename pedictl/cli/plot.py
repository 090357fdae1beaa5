"""``pedictl plot``: the paper's figures of recorded cases, trials of every backend together
(robot solid, simulation dotted): Fig. 6 (take-off: pitch, x_dot, z_dot; hop and mount cases),
Fig. 8 (dismount: the front hip's height and its limit), Fig. 10 (leap) and the push's figure
(rearrangement: the object's displacement and yaw against the goal band). The figure follows
the cases' behavior (``--figure`` picks one).

Read-only like the other read commands: the store is opened with ``create=False``, one
library call (:func:`pedictl.analysis.plot.plot_figure`) draws and writes the file, and a one-line
summary goes to stdout (skipped trials, one line each, to stderr).

Exit codes: 0 written; 2 bad input (a case without trials, a missing run, a missing output
directory, an unsupported suffix, an empty window, cases that call for different figures);
3 database or I/O error.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

import click

from pedictl.cli.common import (
    DEFAULT_DB,
    EXIT_BAD_REFERENCE,
    ID_TYPE,
    BadReference,
    HarnessError,
    open_readonly,
)


class _LazyPlot:
    """pedictl.analysis.plot, imported when the command runs: it pulls in matplotlib (~1 s), which
    ``pedictl --help`` and every other command do not need. The two constants the options
    show are repeated here (a test keeps them equal to pedictl.analysis.plot's)."""

    FORMATS = ("png", "pdf", "svg")
    DEFAULT_WINDOW_S = (-0.05, 0.35)
    FIGURES = ("6", "8", "10", "push", "envelope")

    def __getattr__(self, name: str):
        from pedictl.analysis import plot

        return getattr(plot, name)


plot_lib = _LazyPlot()


class BadOutput(click.ClickException):
    """An output file or window that cannot be used: one line on stderr, exit 2 (click's
    own usage errors would print the usage block too)."""

    exit_code = EXIT_BAD_REFERENCE


@click.command("plot")
@click.argument("cases", metavar="CASE [CASE ...]", nargs=-1, required=True)
@click.option("--run", "run_id", type=ID_TYPE, metavar="RUN_ID", help="Only trials of this run.")
@click.option("-o", "--output", "out", required=True, metavar="FILE",
              type=click.Path(dir_okay=False, path_type=Path),
              help="Figure file; the format follows the suffix: "
                   + ", ".join(f".{f}" for f in plot_lib.FORMATS) + ".")
@click.option("--db", "dbs", multiple=True, default=(DEFAULT_DB,), show_default=True,
              metavar="PATH|URL",
              help="Trial database: a file path or an SQLAlchemy URL. Repeatable: the trials "
                   "of several databases (a simulation's, a lab's) drawn together.")
@click.option("--window", "window_s", type=(float, float), metavar="T0 T1",
              default=plot_lib.DEFAULT_WINDOW_S, show_default=True,
              help="Fig. 6: time window [s] around the take-off mode entry.")
@click.option("--figure", type=click.Choice(plot_lib.FIGURES), metavar="6|8|10|push|envelope",
              help="The figure to draw (default: the one the cases' behavior calls for: "
                   "6 take-off (hop, mount), 8 dismount, 10 leap, push rearrangement); envelope: "
                   "success against each mismatch axis alone (campaigns/envelopes.toml).")
@click.option("--fig10", is_flag=True, help="The same as --figure 10.")
def plot_command(cases: tuple[str, ...], run_id: int | None, out: Path, dbs: tuple[str, ...],
                 window_s: tuple[float, float], figure: str | None = None,
                 fig10: bool = False) -> None:
    """Plot the paper's figure of every trial of each CASE, trials of every backend together:
    robot (hardware) solid, simulation dotted.

    Fig. 6 (hop, mount): pitch, ẋ and ż around take-off, time from each trial's entry into the
    take-off mode (DSG); shaded bands are each case's basin of guard (5), dots the exits from
    the mode, the cyan band spans them (--window). Fig. 8 (mount → dismount tasks): the front
    hip's height over the dismount, the case's limit of guard (13) in red. Fig. 10 (leap): ẋ,
    ż, φ and z, the DSG and DSS basins, the modes' mean spans. push (mount → push → dismount
    tasks): the object's displacement along the heading and its yaw change over the push, the
    goal band ± 5 cm and ± 10°. envelope: each case's success rate against each mismatch axis
    alone (motor strength, ground friction, latency, robot mass; 95 % Wilson), from every run in
    the database, and per axis the level at which it falls below 80 %.
    """
    try:
        plot_lib.output_format(out)
    except ValueError as exc:
        raise BadOutput(str(exc)) from None
    if not out.parent.is_dir():
        # An output that cannot be written is the harness's error (exit 3), as for every -o.
        raise HarnessError(f"cannot write {str(out)!r}: directory {str(out.parent)!r} does not exist")
    if not all(math.isfinite(v) for v in window_s):
        raise BadOutput(f"--window needs finite times [s], got {window_s[0]:g} {window_s[1]:g}")
    if window_s[0] >= window_s[1]:
        raise BadOutput(f"--window needs T0 < T1, got {window_s[0]:g} {window_s[1]:g}")
    if fig10:
        if figure not in (None, "10"):
            raise BadOutput(f"--fig10 and --figure {figure} disagree")
        figure = "10"
    if run_id is not None and len(set(dbs)) > 1:
        raise BadOutput("--run names a run of one database; give one --db with it")
    with contextlib.ExitStack() as stack:
        stores = [stack.enter_context(open_readonly(db)) for db in dict.fromkeys(dbs)]
        try:
            summary = plot_lib.plot_figure(stores, list(cases), out, run_id=run_id,
                                           window_s=window_s, figure=figure)
        except plot_lib.NoTrialsForCase as exc:
            raise BadReference(str(exc)) from None
        except ValueError as exc:
            raise BadOutput(str(exc)) from None
        except OSError as exc:
            raise HarnessError(f"cannot write {str(out)!r}: {exc.strerror or exc}") from None
    for s in summary.skipped:
        click.echo(f"skipped trial {s.trial_id} ({s.case}): {s.reason}", err=True)
    fig_txt = {"6": "", "push": " (push)", "envelope": " (envelope)"}.get(summary.figure, f" (Fig. {summary.figure})")
    for case, rows in summary.envelope_rows.items():
        for r in rows:
            if r["levels"]:
                held = "holds at every level" if r["breakdown"] is None else f"below 80 % at {r['breakdown']:g}"
                click.echo(f"{case} {r['axis']}: {held} (levels {', '.join(f'{v:g}' for v in r['levels'])}; "
                           f"{', '.join(f'{s}/{n}' for s, n in zip(r['successes'], r['n']))})")
    click.echo(
        f"wrote {summary.path}: {', '.join(summary.cases)}{fig_txt}; {summary.trials_drawn} "
        f"trial(s) drawn, {summary.trials_skipped} skipped"
    )


COMMANDS: list[click.Command] = [plot_command]
