"""``pedictl render TRIAL -o FILE``: snapshots of a stored trial drawn off-screen (paper Figs. 7,
9, 11): a strip of frames at the mode transitions (.png, .pdf) or an animated GIF (.gif).

Read-only like the other read commands. The options are checked before the store is opened;
:func:`pedictl.analysis.render.render_trial` (imported when the command runs: it loads pybullet and
matplotlib) draws and writes; one summary line goes to stdout.

Exit codes: 0 written; 2 bad input (an unknown trial, a trial without trajectory or without the
robot's recorded state, an unsupported suffix, a missing output directory, a bad --size,
--frames, --at or --columns, an output that is a database); 3 database or I/O error (the output
cannot be written).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import click

from pedictl.cli.common import (
    DEFAULT_DB,
    EXIT_BAD_REFERENCE,
    ID_TYPE,
    HarnessError,
    open_readonly,
    store_errors,
)

#: Spelled here so that ``pedictl --help`` imports no pybullet; a test keeps them equal to
#: pedictl.analysis.render's.
FORMATS = ("png", "pdf", "gif")
DEFAULT_SIZE = (320, 240)


class BadRender(click.ClickException):
    """Bad input for render: one line on stderr, exit 2."""

    exit_code = EXIT_BAD_REFERENCE


class _Size(click.ParamType):
    """WIDTHxHEIGHT in pixels, e.g. 320x240."""

    name = "WxH"

    def convert(self, value: object, param: click.Parameter | None,
                ctx: click.Context | None) -> tuple[int, int]:
        if isinstance(value, tuple):
            return value
        text = str(value).lower().replace("×", "x")
        try:
            w, h = (int(v) for v in text.split("x"))
        except ValueError:
            self.fail(f"{value!r} is not WIDTHxHEIGHT in pixels (e.g. 320x240)", param, ctx)
        return w, h


def _times(values: tuple[str, ...]) -> list[float] | None:
    if not values:
        return None
    out: list[float] = []
    for v in values:
        for part in v.split(","):
            part = part.strip()
            if not part:
                continue
            try:
                out.append(float(part))
            except ValueError:
                raise BadRender(f"--at {v!r}: {part!r} is not a time in seconds") from None
    return out


@click.command("render")
@click.argument("trial_id", metavar="TRIAL", type=ID_TYPE)
@click.option("-o", "--output", "out", required=True, metavar="FILE",
              type=click.Path(dir_okay=False, path_type=Path),
              help="Strip of frames (.png, .pdf) or animation (.gif); the format follows the suffix.")
@click.option("--frames", "n_frames", type=int, metavar="N",
              help="N frames evenly spaced over the trial (default: the start, every mode "
                   "transition and the end; a GIF: every 50 ms).")
@click.option("--at", "at", multiple=True, metavar="T[,T...]",
              help="Frames at these trial times [s] (repeatable or comma-separated).")
@click.option("--size", type=_Size(), default="x".join(map(str, DEFAULT_SIZE)), show_default=True,
              help="Size of one frame in pixels.")
@click.option("--columns", type=int, metavar="K",
              help="Frames per row of a strip (default: one row up to 8 frames).")
@click.option("--db", default=DEFAULT_DB, show_default=True, metavar="PATH|URL",
              help="Trial database: a file path or an SQLAlchemy URL.")
def render_command(trial_id: int, out: Path, n_frames: int | None, at: tuple[str, ...],
                   size: tuple[int, int], columns: int | None, db: str) -> None:
    """Draw a stored trial off-screen: its recorded robot and object states put back into a
    pybullet world, as a strip of captioned frames at the mode transitions (.png/.pdf) or an
    animated GIF (.gif). No display is needed; nothing is simulated again."""
    times = _times(at)
    if n_frames is not None and times is not None:
        raise BadRender("--frames and --at exclude each other")
    if n_frames is not None and n_frames < 1:
        raise BadRender(f"--frames must be at least 1, got {n_frames}")
    bad = [t for t in times or [] if not (math.isfinite(t) and t >= 0.0)]
    if bad:
        raise BadRender(f"--at {bad[0]:g}: trial times are finite and >= 0 s")
    suffix = out.suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise BadRender(f"unsupported output format {out.suffix or '(no suffix)'!r} of "
                        f"{str(out)!r}; use one of .{', .'.join(FORMATS)}")
    if not out.parent.is_dir():
        # An output that cannot be written is the harness's error (exit 3), as for every -o.
        raise HarnessError(f"cannot write {str(out)!r}: directory {str(out.parent)!r} does not exist")
    from pedictl.analysis.export import OutputRefused, check_output
    from pedictl.store.writer import database_files

    with store_errors():
        protected = database_files(db)
    try:
        check_output(out, protected)
    except OutputRefused as exc:
        raise BadRender(str(exc)) from None
    if out.exists() and not os.access(out, os.W_OK):
        raise HarnessError(f"cannot write {str(out)!r}: permission denied")

    from pedictl.analysis import render as render_lib

    with open_readonly(db) as store:
        with store_errors():
            try:
                summary = render_lib.render_trial(store, trial_id, out, size=size,
                                                  frames=n_frames, at=times, columns=columns)
            except render_lib.RenderError as exc:
                raise BadRender(str(exc)) from None
            except OSError as exc:
                raise HarnessError(f"cannot write {str(out)!r}: {exc.strerror or exc}") from None
    w, h = summary.size
    what = "animation" if summary.fmt == "gif" else f"strip ({summary.columns} per row)"
    click.echo(f"wrote {summary.path}: trial {trial_id}, {len(summary.times_s)} frame(s) of "
               f"{w}x{h} px, {what}")


COMMANDS: list[click.Command] = [render_command]
