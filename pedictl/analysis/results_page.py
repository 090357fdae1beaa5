"""``pedictl report --format html -o DIR``: a self-contained results page of a trial database.

``DIR/index.html`` holds the header (the database, the command, the runs with their commands,
seeds, dates and git commits), the rate table and the key-metric medians (the same content as
``--format md``, :mod:`pedictl.analysis.report_formats`); the paper's figures per case family
(:mod:`pedictl.analysis.plot`: Fig. 6 for the hop and the mount take-offs, Fig. 8 for the
dismount tasks, Fig. 10 for the leaps) and one snapshot strip per case
(:mod:`pedictl.analysis.render`: one stored trial, a frame at its start, each mode transition and
its end). The images are PNG files beside ``index.html`` (``fig-<family>.png``,
``snapshots-<case>.png``), linked by relative paths: the page loads nothing from the network (no
scripts, no web fonts, its style inline) and renders offline, from any copy of the directory.

Everything is drawn in memory before the first file is written; each file is then written through
a temporary file renamed into place. A figure or strip that cannot be drawn (no trial of the
family has the channels it needs, a trial without the robot's recorded state) is a line of text
on the page in place of the image, not an error.
"""

from __future__ import annotations

import dataclasses
import html
import io
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from common.tempfiles import write_atomic
from pedictl.analysis.report_formats import (
    COUNTING_NOTE,
    ReportRow,
    median_cells,
    rate_cells,
    run_cells,
    runs_of,
)
from pedictl.store.reader import NoTrajectory, ReadQueries

SNAPSHOT_SIZE = (200, 150)  # one snapshot frame [px]
FIGURE_DPI = 100  # the figures' resolution on the page [dots per inch]
#: The figure of each family, in page order; a family is the behavior (or task) of its cases.
FIGURE_TITLES = {"6": "Fig. 6: take-off (pitch, ẋ, ż from the DSG entry)",
                 "8": "Fig. 8: dismount (the front hip's height and its limit)",
                 "10": "Fig. 10: leap (ẋ, ż, φ, z; the DSG and DSS basins)",
                 "push": "push: the object's displacement along the heading and its yaw (goal band)"}


@dataclasses.dataclass
class Image:
    """One image of the page: its file name in the page's directory and its PNG bytes."""

    name: str
    png: bytes
    alt: str


@dataclasses.dataclass
class Section:
    """A figure or a snapshot strip: its heading, the image (None: not drawn) and a caption
    (what is drawn, or why nothing is)."""

    title: str
    image: Image | None
    caption: str


@dataclasses.dataclass
class PageSummary:
    """What :func:`write_results_page` wrote: the directory, its files and the sections."""

    out_dir: Path
    files: list[str]
    figures: list[Section]
    snapshots: list[Section]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "x"


def _png(fig: Any, dpi: int) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _family(params: dict[str, Any]) -> str:
    """The family a trial's case belongs to: its behavior, or its task's behaviors chained."""
    if params.get("behaviors"):
        return " → ".join(str(b) for b in params["behaviors"])
    return str(params.get("behavior") or "other")


def case_families(store: ReadQueries, cases: Sequence[str],
                  run_id: int | None = None) -> dict[tuple[str, str], list[str]]:
    """(figure, family) -> its cases, in the order given: each case by its first trial (of
    ``run_id`` if given), as :func:`pedictl.analysis.plot.figure_for` picks the figure."""
    from pedictl.analysis import plot

    out: dict[tuple[str, str], list[str]] = {}
    for case in cases:
        found = store.list_trials(case=case, run_id=run_id, limit=None)
        if not found:
            continue
        d = store.get_trial(found[0].id)
        params = d.params or {}
        out.setdefault((plot.figure_for(params, d.segments), _family(params)), []).append(case)
    return dict(sorted(out.items(), key=lambda kv: (int(kv[0][0]) if kv[0][0].isdigit() else 99, kv[0][1])))


def figure_section(store: ReadQueries, figure: str, family: str, cases: Sequence[str],
                   run_id: int | None = None) -> Section:
    """The paper figure of one family's cases, drawn by :mod:`pedictl.analysis.plot`."""
    from pedictl.analysis import plot

    title = f"{family}: {FIGURE_TITLES[figure]}"
    names = ", ".join(cases)
    if figure == "6":
        loaded = plot.load_cases([store], list(cases), run_id=run_id)
        drawn = sum(len(ct.traces) for ct in loaded)
        fig = plot.build_figure(loaded) if drawn else None
    elif figure == "8":
        dcs = plot.load_dismount_cases([store], list(cases), run_id)
        drawn = sum(len(dc.traces) for dc in dcs)
        fig = plot.build_fig8(dcs) if drawn else None
    elif figure == "push":
        traces, _ = plot.load_push_cases([store], list(cases), run_id)
        drawn = sum(len(v) for v in traces.values())
        fig = plot.build_push_figure(traces) if drawn else None
    else:
        fig = plot.build_fig10([store], list(cases), run_id=run_id)
        drawn = sum(1 for ax in fig.get_axes() for ln in ax.lines
                    if (ln.get_gid() or "").endswith(f":{plot.FIG10_CHANNELS[0][0]}"))
    if not drawn or fig is None:
        return Section(title, None, f"Not drawn: no trial of {names} has the channels and "
                                    f"transitions Fig. {figure} needs.")
    img = Image(f"fig-{figure}-{_slug(family)}.png", _png(fig, FIGURE_DPI),
                f"Fig. {figure} of {names}")
    return Section(title, img, f"{names}: {drawn} trial(s) drawn; simulation dotted, robot solid.")


def snapshot_section(store: ReadQueries, case: str, backend: str | None = None,
                     run_id: int | None = None) -> Section:
    """A strip of one stored trial of ``case`` (its first success, else its first trial with
    a trajectory) drawn by :mod:`pedictl.analysis.render` at the start, every mode transition
    and the end."""
    from pedictl.analysis import render

    trials = store.list_trials(case=case, backend=backend, run_id=run_id)
    order = sorted(trials, key=lambda t: (t.outcome.value != "success", t.id))
    reasons = []
    for t in order:
        if t.n_ticks == 0:
            continue
        try:
            detail, traj = store.get_trial(t.id), store.get_trajectory(t.id)
            frames, _ = render.render_frames(detail, traj, "png", SNAPSHOT_SIZE)
        except NoTrajectory:
            continue
        except render.RenderError as exc:
            reasons.append(str(exc))
            break  # the case's trials record the same channels: one reason is enough
        cols = render.default_columns(len(frames))
        png = _png(render.strip_figure(frames, SNAPSHOT_SIZE, cols), render.DPI)
        caption = (f"trial {t.id} ({t.outcome.value}, {t.backend}, run {t.run_id}, index {t.idx}): "
                   f"{len(frames)} frames at its start, mode transitions and end")
        return Section(case, Image(f"snapshots-{_slug(case)}.png", png, f"snapshots of trial {t.id}"),
                       caption)
    why = reasons[0] if reasons else "no trial with a trajectory"
    return Section(case, None, f"Not drawn: {why}.")


def _table(head: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    e = html.escape
    rows = "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>\n" for r in body)
    return (f"<div class=\"wide\"><table>\n<thead><tr>{''.join(f'<th>{e(h)}</th>' for h in head)}</tr></thead>\n"
            f"<tbody>\n{rows}</tbody>\n</table></div>")


def _section_html(s: Section, level: int) -> str:
    e = html.escape
    img = (f'<img src="{e(s.image.name)}" alt="{e(s.image.alt)}">' if s.image is not None else "")
    return (f"<figure>\n<h{level}>{e(s.title)}</h{level}>\n{img}\n"
            f"<figcaption>{e(s.caption)}</figcaption>\n</figure>\n")


_STYLE = """body{font-family:sans-serif;margin:1.5em;color:#222;max-width:100em}
.wide{overflow-x:auto}table{border-collapse:collapse;font-size:0.85em;margin:0.5em 0}
td,th{border:1px solid #bbb;padding:0.2em 0.5em;text-align:left;vertical-align:top}
th{background:#eee}code{background:#f4f4f4;padding:0 0.2em}
figure{margin:1em 0}img{max-width:100%;height:auto;border:1px solid #ddd}
figcaption{font-size:0.85em;color:#555}"""


def page_html(rows: Sequence[ReportRow], runs: Sequence[Any], db: str, command: str,
              figures: Sequence[Section], snapshots: Sequence[Section]) -> str:
    """index.html: the same header and tables as the md document, then the images."""
    e = html.escape
    used = runs_of(rows, runs)
    parts = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             "<title>pedictl results</title>", '<link rel="icon" href="data:,">', f"<style>{_STYLE}</style>", "</head>", "<body>",
             "<h1>Measured results</h1>",
             f"<p>Generated from the trial database <code>{e(db)}</code> by <code>{e(command)}</code>; "
             "regenerate it rather than edit it.</p>"]
    if used:
        parts += ["<h2>Runs</h2>", _table(*run_cells(used))]
    parts += ["<h2>Success rates</h2>"]
    parts += [_table(*rate_cells(rows)), f"<p>{e(COUNTING_NOTE)}</p>"] if rows else ["<p>No trials match.</p>"]
    med = median_cells(rows)
    if med is not None:
        parts += ["<h2>Key-metric medians</h2>", _table(*med)]
    if figures:
        parts += ["<h2>Figures</h2>"] + [_section_html(s, 3) for s in figures]
    if snapshots:
        parts += ["<h2>Snapshots</h2>"] + [_section_html(s, 3) for s in snapshots]
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)


def write_results_page(store: ReadQueries, rows: Sequence[ReportRow], out_dir: str | os.PathLike[str],
                       db: str, command: str, backend: str | None = None,
                       run_id: int | None = None) -> PageSummary:
    """Draw the page of ``rows`` (from :func:`pedictl.analysis.report_formats.report_rows`) and
    write it into ``out_dir`` (created if absent; its parent must exist): index.html and its
    PNGs. The figures draw every backend's trials of the rows' cases (as ``pedictl plot``
    does); the snapshots are of ``backend``'s trials if given. Raises OSError when a file
    cannot be written."""
    out = Path(out_dir)
    cases = list(dict.fromkeys(r.group["case"] for r in rows if "case" in r.group))
    figures = [figure_section(store, fig, fam, cs, run_id)
               for (fig, fam), cs in case_families(store, cases, run_id).items()]
    snapshots = [snapshot_section(store, c, backend, run_id) for c in cases]
    text = page_html(rows, store.list_runs(), db, command, figures, snapshots)
    out.mkdir(exist_ok=True)
    files = []
    for s in [*figures, *snapshots]:
        if s.image is not None:
            write_atomic(out / s.image.name, s.image.png)
            files.append(s.image.name)
    write_atomic(out / "index.html", text.encode("utf-8"))  # last: the page never names a missing image
    return PageSummary(out, files + ["index.html"], figures, snapshots)
