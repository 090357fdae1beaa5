"""The paper's Fig. 6 for recorded trials: pitch, x_dot and z_dot through the take-off.

One figure, three stacked axes sharing time (pitch phi [rad], x_dot [m/s], z_dot [m/s]).
Every trial of a case is one line per axis, all of a case's trials in one colour (a family
of traces). Time is measured from the trial's entry into the take-off mode (DSG for hop: the
first transition whose dst is that mode), so repetitions overlay. On each axis the case's
task-target basin of guard (5), target +- eps, is a horizontal band in the case's colour.
The behavior's termination, the exit from the take-off mode (whichever guard fired), is a
dot on each trace, and the span of those exit times over the case's trials is a cyan
vertical band (widened to a minimum visible width when the exits coincide, as they do in
simulation).

What a behavior records in its trial params (so that later behaviors -- mount, leap --
plot without changes here):

``takeoff_mode``  name of the take-off mode (default ``"DSG"``);
``basin_keys``    {channel: [target_key, eps_key]} naming the params that hold the basin's
                  target and half-width for each of the channels "phi", "xd", "zd" (dotted
                  keys reach into nested params); missing channels fall back to hop's names
                  (phi_target_rad/eps_phi_rad, xd_target_mps/eps_x_mps, zd_target_mps/eps_z_mps);
``basin_guard``   name of the basin guard (default: any guard named ``G_<mode>_...``, the
                  paper's guard sets). Exits on another guard (stroke_end, early_liftoff, ...)
                  are drawn as crosses instead of dots.

Use :func:`plot_case` to write a file, or :func:`load_cases` + :func:`build_figure` to get
the matplotlib Figure without writing anything. Figures are built on matplotlib's
object API (no pyplot, no GUI backend): rendering uses Agg (png) or the pdf/svg canvases.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from pedictl.records import Outcome
from pedictl.store import NoTrajectory, Store

DEFAULT_WINDOW_S = (-0.05, 0.35)
DEFAULT_TAKEOFF_MODE = "DSG"
FORMATS = ("png", "pdf", "svg")

# channel -> (axis label, default params keys of the basin's target and half-width)
CHANNELS: dict[str, tuple[str, tuple[str, str]]] = {
    "phi": ("pitch φ [rad]", ("phi_target_rad", "eps_phi_rad")),
    "xd": ("ẋ [m/s]", ("xd_target_mps", "eps_x_mps")),
    "zd": ("ż [m/s]", ("zd_target_mps", "eps_z_mps")),
}
_SYMBOL = {"phi": "φ*", "xd": "ẋ*", "zd": "ż*"}
_UNIT = {"phi": "rad", "xd": "m/s", "zd": "m/s"}

TERMINATION_COLOR = "cyan"
# tab10 without its cyan (kept for termination) and grey (reads as "background").
CASE_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
               "#bcbd22"]
MIN_BAND_FRAC = 0.006  # the termination band is at least this fraction of the window wide


class NoTrialsForCase(LookupError):
    """A case asked for has no trials (in the run, if one was given).

    ``present``: the cases that do have trials (in that run), sorted.
    """

    def __init__(self, case: str, present: Sequence[str], run_id: int | None = None) -> None:
        super().__init__(case)
        self.case = case
        self.present = sorted(present)
        self.run_id = run_id

    def __str__(self) -> str:
        where = f" in run {self.run_id}" if self.run_id is not None else ""
        have = ", ".join(self.present) if self.present else "none"
        return f"no trials of case {self.case!r}{where}; cases present{where}: {have}"


@dataclasses.dataclass
class TrialTrace:
    """One trial's channels around its take-off, time relative to the take-off mode entry.

    t: [s] from the mode entry, only samples inside the window; series: channel -> values.
    exit_t: [s] from the entry when the take-off mode was left (None if it never was);
    exit_guard: the guard that fired; exit_values: channel -> value at exit_t.
    """

    trial_id: int
    idx: int
    outcome: Outcome
    t: np.ndarray
    series: dict[str, np.ndarray]
    exit_t: float | None
    exit_guard: str | None
    exit_values: dict[str, float]
    basin_exit: bool  # the exit was through the basin guard (5)


@dataclasses.dataclass
class SkippedTrial:
    trial_id: int
    case: str
    reason: str


@dataclasses.dataclass
class CaseTraces:
    """Everything drawn for one case.

    basin: channel -> (target, eps) from the first drawn trial's params; ``basin_varies``
    is True when some trial of the case had other values (only the first are drawn).
    """

    case: str
    takeoff_mode: str
    basin: dict[str, tuple[float, float]]
    basin_varies: bool
    traces: list[TrialTrace]
    skipped: list[SkippedTrial]

    @property
    def successes(self) -> int:
        return sum(tr.outcome is Outcome.SUCCESS for tr in self.traces)

    def exit_span(self) -> tuple[float, float] | None:
        """(first, last) exit time [s] from the mode entry over the drawn trials."""
        ts = [tr.exit_t for tr in self.traces if tr.exit_t is not None]
        return (min(ts), max(ts)) if ts else None


@dataclasses.dataclass
class PlotSummary:
    """What :func:`plot_case` drew and where."""

    cases: list[str]
    trials_drawn: int
    trials_skipped: int
    path: Path
    skipped: list[SkippedTrial] = dataclasses.field(default_factory=list)


# --------------------------------------------------------------------------- loading


def _param(params: dict[str, Any], key: str) -> Any:
    """params[key], with dotted keys reaching into nested dicts (KeyError if absent)."""
    if key in params:
        return params[key]
    cur: Any = params
    for part in key.split("."):
        if not isinstance(cur, dict) or part not in cur:
            raise KeyError(key)
        cur = cur[part]
    return cur


def basin_from_params(params: dict[str, Any]) -> dict[str, tuple[float, float]]:
    """channel -> (target, eps) of guard (5), read through ``basin_keys`` (or hop's names).

    Channels whose target or eps is not in the params are left out (no band drawn).
    """
    keys = params.get("basin_keys") or {}
    out: dict[str, tuple[float, float]] = {}
    for ch, (_, default) in CHANNELS.items():
        tkey, ekey = keys.get(ch, default)
        try:
            target, eps = float(_param(params, tkey)), float(_param(params, ekey))
        except (KeyError, TypeError, ValueError):
            continue
        out[ch] = (target, eps)
    return out


def _is_basin_guard(guard: str, mode: str, params: dict[str, Any]) -> bool:
    named = params.get("basin_guard")
    if named:
        return guard == named
    return guard.startswith(f"G_{mode}_")


def _cases_present(store: Store, run_id: int | None) -> list[str]:
    return sorted({c.case for c in store.count_outcomes(run_id=run_id)})


def load_cases(
    store: Store,
    case: str | Sequence[str],
    run_id: int | None = None,
    window_s: tuple[float, float] = DEFAULT_WINDOW_S,
) -> list[CaseTraces]:
    """Read every trial of each case (of ``run_id`` if given) and cut its take-off window.

    Raises :class:`NoTrialsForCase` for a case without trials, :class:`ValueError` for an
    empty window, and the store's errors (e.g. RunNotFound) as they come. Trials without a
    trajectory, without the channels, or that never entered the take-off mode are skipped
    and listed in the case's ``skipped``.
    """
    t0, t1 = _check_window(window_s)
    cases = [case] if isinstance(case, str) else list(dict.fromkeys(case))
    if not cases:
        raise ValueError("no case to plot")
    if run_id is not None:
        store.get_run(run_id)  # RunNotFound for a run that does not exist
    rows = {c: store.list_trials(case=c, run_id=run_id) for c in cases}
    for c in cases:
        if not rows[c]:
            raise NoTrialsForCase(c, _cases_present(store, run_id), run_id)

    out: list[CaseTraces] = []
    for c in cases:
        ct = CaseTraces(c, DEFAULT_TAKEOFF_MODE, {}, False, [], [])
        first = True
        for row in rows[c]:
            detail = store.get_trial(row.id)
            params = detail.params or {}
            mode = str(params.get("takeoff_mode") or DEFAULT_TAKEOFF_MODE)

            def skip(reason: str) -> None:
                ct.skipped.append(SkippedTrial(row.id, c, reason))

            trs = detail.transitions
            i_in = next((i for i, tr in enumerate(trs) if tr.dst == mode), None)
            if i_in is None:
                skip(f"never entered {mode}")
                continue
            t_in = trs[i_in].t_s
            exit_tr = next((tr for tr in trs[i_in + 1:] if tr.src == mode), None)
            try:
                traj = store.get_trajectory(row.id)
            except NoTrajectory:
                skip("no trajectory")
                continue
            missing = [n for n in ("t", *CHANNELS) if n not in traj.names()]
            if missing:
                skip(f"trajectory lacks channel(s) {', '.join(missing)}")
                continue
            t_abs = np.asarray(traj.get("t"), dtype=float)
            rel = t_abs - t_in
            keep = (rel >= t0 - 1e-9) & (rel <= t1 + 1e-9)
            series_all = {ch: np.asarray(traj.get(ch), dtype=float) for ch in CHANNELS}
            exit_t = exit_guard = None
            exit_values: dict[str, float] = {}
            if exit_tr is not None:
                exit_t, exit_guard = exit_tr.t_s - t_in, exit_tr.guard
                exit_values = {ch: float(np.interp(exit_tr.t_s, t_abs, y))
                               for ch, y in series_all.items()}
            basin = basin_from_params(params)
            if first:
                ct.takeoff_mode, ct.basin, first = mode, basin, False
            elif basin != ct.basin or mode != ct.takeoff_mode:
                ct.basin_varies = True
            ct.traces.append(TrialTrace(
                trial_id=row.id, idx=row.idx, outcome=detail.outcome, t=rel[keep],
                series={ch: y[keep] for ch, y in series_all.items()},
                exit_t=exit_t, exit_guard=exit_guard, exit_values=exit_values,
                basin_exit=exit_guard is not None and _is_basin_guard(exit_guard, mode, params),
            ))
        out.append(ct)
    return out


def _check_window(window_s: tuple[float, float]) -> tuple[float, float]:
    t0, t1 = (float(v) for v in window_s)
    if not (np.isfinite(t0) and np.isfinite(t1) and t0 < t1):
        raise ValueError(f"window must be T0 < T1, got ({t0:g}, {t1:g})")
    return t0, t1


# --------------------------------------------------------------------------- drawing


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def _legend_label(ct: CaseTraces) -> str:
    targets = ", ".join(f"{_SYMBOL[ch]} = {_fmt(tg)} ± {eps:g} {_UNIT[ch]}"
                        for ch, (tg, eps) in ct.basin.items())
    n = len(ct.traces)
    extra = f", {len(ct.skipped)} skipped" if ct.skipped else ""
    varies = " (targets vary; first shown)" if ct.basin_varies else ""
    return (f"{ct.case}: {targets}{varies}\n"
            f"    {n} trial{'s' * (n != 1)}, {ct.successes} success{'es' * (ct.successes != 1)}"
            f"{extra}")


def build_figure(
    cases: Sequence[CaseTraces],
    window_s: tuple[float, float] = DEFAULT_WINDOW_S,
    title: str | None = None,
) -> Figure:
    """The Fig. 6 figure of already-loaded cases (pure: reads nothing, writes nothing).

    Artists carry a ``gid`` for inspection: ``trace:<case>:<trial id>`` (lines),
    ``exit:<case>:<trial id>`` (exit markers), ``basin:<case>`` (horizontal bands) and
    ``termination:<case>`` (cyan vertical bands).
    """
    t0, t1 = _check_window(window_s)
    fig = Figure(figsize=(8.0, 8.6), layout="constrained")
    axes = fig.subplots(len(CHANNELS), 1, sharex=True)
    modes = sorted({ct.takeoff_mode for ct in cases})
    mode_txt = modes[0] if len(modes) == 1 else "take-off mode"
    min_w = MIN_BAND_FRAC * (t1 - t0)
    n_cases = len(cases)

    other_guards: set[str] = set()
    for k, ct in enumerate(cases):
        color = CASE_COLORS[k % len(CASE_COLORS)]
        span = ct.exit_span()
        for ax, ch in zip(axes, CHANNELS):
            if ch in ct.basin:
                tg, eps = ct.basin[ch]
                ax.axhspan(tg - eps, tg + eps, color=color, alpha=0.16, lw=0,
                           gid=f"basin:{ct.case}", zorder=0.5)
                # Edges dashed with a per-case offset: where cases share a basin the fills
                # blend, but the edges still show every case's colour in turn.
                dash = (3.0 * (k % 2), (3.0, 3.0)) if n_cases > 1 else "-"
                for y in (tg - eps, tg + eps):
                    ax.axhline(y, color=color, lw=0.9, ls=dash, alpha=0.9, zorder=0.6)
            if span is not None:
                lo, hi = span
                if hi - lo < min_w:
                    mid = 0.5 * (lo + hi)
                    lo, hi = mid - 0.5 * min_w, mid + 0.5 * min_w
                ax.axvspan(lo, hi, color=TERMINATION_COLOR, alpha=0.35, lw=0,
                           gid=f"termination:{ct.case}", zorder=0.4)
            for tr in ct.traces:
                ls = "-" if tr.outcome is Outcome.SUCCESS else "--"
                ax.plot(tr.t, tr.series[ch], color=color, lw=1.1, ls=ls, alpha=0.85,
                        gid=f"trace:{ct.case}:{tr.trial_id}", zorder=2)
                if tr.exit_t is not None and t0 <= tr.exit_t <= t1:
                    if not tr.basin_exit:
                        other_guards.add(str(tr.exit_guard))
                    ax.plot([tr.exit_t], [tr.exit_values[ch]], ls="none",
                            marker="o" if tr.basin_exit else "X", ms=5, mfc=color, mec="black",
                            mew=0.6, gid=f"exit:{ct.case}:{tr.trial_id}", zorder=3)

    for ax, (ch, (label, _)) in zip(axes, CHANNELS.items()):
        ax.set_ylabel(label)
        ax.axvline(0.0, color="0.4", lw=0.7, ls="--", zorder=1)
        ax.grid(True, lw=0.4, alpha=0.5)
    axes[0].set_xlim(t0, t1)
    axes[-1].set_xlabel(f"time since {mode_txt} entry [s]")

    handles: list[Any] = [Line2D([], [], color=CASE_COLORS[k % len(CASE_COLORS)], lw=2,
                                 label=_legend_label(ct)) for k, ct in enumerate(cases)]
    handles += [
        Patch(color="0.5", alpha=0.3, lw=0, label="basin of guard (5): target ± ε"),
        Patch(color=TERMINATION_COLOR, alpha=0.35, lw=0,
              label=f"behavior termination ({mode_txt} exit, span over trials)"),
        Line2D([], [], ls="none", marker="o", mfc="white", mec="black",
               label=f"{mode_txt} exit on guard (5)"),
    ]
    if other_guards:
        handles.append(Line2D([], [], ls="none", marker="X", mfc="white", mec="black",
                              label=f"{mode_txt} exit on another guard "
                                    f"({', '.join(sorted(other_guards))})"))
    if any(tr.outcome is not Outcome.SUCCESS for ct in cases for tr in ct.traces):
        handles.append(Line2D([], [], color="black", ls="--", lw=1, label="unsuccessful trial"))
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=7.5,
               frameon=False)
    names = ", ".join(ct.case for ct in cases)
    fig.suptitle(title or f"Take-off ({mode_txt}) of {names}: pitch, ẋ and ż per trial",
                 fontsize=11)
    return fig


# --------------------------------------------------------------------------- file


def output_format(out: Path) -> str:
    """The figure format named by the file's suffix (ValueError if not png/pdf/svg)."""
    fmt = Path(out).suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ValueError(f"unsupported output format {Path(out).suffix or '(no suffix)'!r} "
                         f"of {str(out)!r}; use one of .{', .'.join(FORMATS)}")
    return fmt


def plot_case(
    store: Store,
    case: str | list[str],
    out: Path,
    run_id: int | None = None,
    window_s: tuple[float, float] = DEFAULT_WINDOW_S,
) -> PlotSummary:
    """Write Fig. 6 of ``case`` (one or more case names) to ``out`` (.png, .pdf or .svg).

    Raises ValueError (bad suffix or window), FileNotFoundError (the output's directory does
    not exist), :class:`NoTrialsForCase`, and the store's errors.
    """
    out = Path(out)
    fmt = output_format(out)
    if not out.parent.is_dir():
        raise FileNotFoundError(f"output directory {str(out.parent)!r} does not exist")
    cases = load_cases(store, case, run_id=run_id, window_s=window_s)
    fig = build_figure(cases, window_s)
    fig.savefig(out, format=fmt, dpi=150)
    skipped = [s for ct in cases for s in ct.skipped]
    return PlotSummary(
        cases=[ct.case for ct in cases],
        trials_drawn=sum(len(ct.traces) for ct in cases),
        trials_skipped=len(skipped),
        path=out,
        skipped=skipped,
    )


# --------------------------------------------------------------------------- Fig. 10 (leap)

#: Fig. 10's panels: channel, axis label (the COM's velocity: the templates' state).
FIG10_CHANNELS = (("com_xd", "ẋ [m/s]"), ("com_zd", "ż [m/s]"), ("phi", "pitch φ [rad]"), ("z", "z [m]"))
#: Fig. 10's mode colours (the paper's caption): DSG magenta, SSG green, A1 cyan, DSS yellow, A2 white.
FIG10_MODE_COLOURS = {"DSG": "magenta", "SSG": "green", "A1": "cyan", "DSS": "yellow", "A2": "white"}


def build_fig10(store: Store, case: str, run_id: int | None = None, out: Path | None = None) -> Figure:
    """Paper Fig. 10 for one leap case: ẋ, ż, φ and z against time (from the trial's start)
    for every repetition with a trajectory; the DSG and DSS basins of ẋ and ż shaded (target
    ± eps, from each trial's params); vertical bands for the modes of Fig. 5 between their
    mean entry and mean exit times over the trials. Artists carry gids ``trace:<id>:<ch>``,
    ``basin:<mode>:<ch>`` and ``mode:<name>``. Written to ``out`` if given (format by suffix).
    Raises :class:`NoTrialsForCase` when the case has no trials."""
    rows = store.list_trials(case=case, run_id=run_id)
    if not rows:
        raise NoTrialsForCase(case, _cases_present(store, run_id), run_id)
    fig = Figure(figsize=(8.0, 9.0))
    axes = [fig.add_subplot(4, 1, i + 1) for i in range(4)]
    enter: dict[str, list[float]] = {}
    leave: dict[str, list[float]] = {}
    basins: dict[tuple[str, str], tuple[float, float]] = {}
    drawn = 0
    for row in rows:
        d = store.get_trial(row.id)
        try:
            traj = store.get_trajectory(row.id)
        except NoTrajectory:
            continue
        if any(ch not in traj.names() for ch, _ in FIG10_CHANNELS):
            continue
        t = np.asarray(traj.get("t"), dtype=float)
        style = "-" if d.backend == "hardware" else ":"  # hardware solid, simulation dotted
        for ax, (ch, _) in zip(axes, FIG10_CHANNELS):
            ax.plot(t, np.asarray(traj.get(ch), dtype=float), style, lw=0.9, gid=f"trace:{row.id}:{ch}")
        drawn += 1
        seen: set[str] = set()
        for tr in d.transitions:
            if tr.dst in FIG10_MODE_COLOURS and tr.dst not in seen:
                enter.setdefault(tr.dst, []).append(tr.t_s)
                seen.add(tr.dst)
            if tr.src in FIG10_MODE_COLOURS and tr.src in seen and len(leave.get(tr.src, [])) < len(enter[tr.src]):
                leave.setdefault(tr.src, []).append(tr.t_s)
        p = d.params or {}
        tg = p.get("targets", {})
        for mode, xd, zd in (("DSG", "xd_target_mps", "zd_target_mps"), ("DSS", "dss_xd_target_mps", "dss_zd_target_mps")):
            if xd in tg and zd in tg:
                basins[(mode, "com_xd")] = (float(tg[xd]), float(tg.get("eps_x_mps", 0.1)))
                basins[(mode, "com_zd")] = (float(tg[zd]), float(tg.get("eps_z_mps", 0.1)))
    for (mode, ch), (c, e) in basins.items():
        ax = axes[[n for n, _ in FIG10_CHANNELS].index(ch)]
        ax.axhspan(c - e, c + e, color=FIG10_MODE_COLOURS[mode], alpha=0.25, gid=f"basin:{mode}:{ch}")
    for mode, ts in enter.items():
        t0 = float(np.mean(ts))
        t1 = float(np.mean(leave[mode])) if leave.get(mode) else t0
        for i, ax in enumerate(axes):
            ax.axvspan(t0, max(t1, t0 + 1e-3), color=FIG10_MODE_COLOURS[mode], alpha=0.15,
                       gid=f"mode:{mode}" if i == 0 else None, label=mode if i == 0 else None)
    for ax, (_, label) in zip(axes, FIG10_CHANNELS):
        ax.set_ylabel(label)
    axes[-1].set_xlabel("time since trial start [s]")
    axes[0].legend(loc="upper right", fontsize="small", ncol=5)
    fig.suptitle(f"{case}: {drawn} repetition(s) (Fig. 10)")
    if out is not None:
        fig.savefig(out, format=output_format(out))
    return fig
