"""The paper's figures of recorded trials, from both backends at once: Fig. 6 (take-off: hop,
mount), Fig. 8 (dismount: the front hip's height) and Fig. 10 (leap).

In every figure, as in the paper, trials from a robot are drawn solid and trials from a
simulator dotted (:func:`is_simulated`: the pybullet backend; every other backend label, e.g.
``hardware`` or an imported lab's, is a physical robot). :func:`figure_for` picks the figure a
case's trials call for (:func:`plot_figure` writes it); ``pedictl plot`` uses them.

**Fig. 6.** One figure, three stacked axes sharing time (pitch phi [rad], x_dot [m/s], z_dot
[m/s]). Every trial of a case is one line per axis, all of a case's trials in one colour (a
family of traces; unsuccessful trials faded). Time is measured from the trial's entry into the
take-off mode (DSG for hop: the first transition whose dst is that mode), so repetitions
overlay. On each axis the case's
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
the matplotlib Figure without writing anything.

**Fig. 8** (:func:`load_dismount_cases`, :func:`build_fig8`): the front hip's height [m]
against time from the dismount segment's start, one panel per case (object), every repetition
a line (robot: the case's colour, solid; simulation: black, dotted), and the case's limit of
guard (12) as a red horizontal line. The trials are tasks whose behavior segments the store
keeps (:attr:`pedictl.store.writer.TrialDetail.segments`); the dismount segment's
span [t0_s, t1_s] is cut from the trajectory, the height is that of the front hip from the
recorded base x, z, phi (:meth:`robots.sagittal.SagittalState.hip`), the limit is the metric
``<segment>.front_hip_limit_m``.

**Fig. 10** (:func:`build_fig10`): ẋ, ż, φ, z against time, one column per leap case.

Every loader takes one store or several (:data:`Stores`: a simulation's database and a lab's
drawn together). Figures are built on matplotlib's object API (no pyplot, no GUI backend):
rendering uses Agg (png) or the pdf/svg canvases.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from pedictl.records import Outcome
from pedictl.store.writer import NoTrajectory, Store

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
    backend: str = "pybullet"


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
    figure: str = "6"  # the figure drawn: "6", "8", "10", "push" or "envelope"
    #: ``envelope``: per case, one row per mismatch axis (pedictl.analysis.envelope.envelope_rows)
    envelope_rows: dict[str, list[dict[str, Any]]] = dataclasses.field(default_factory=dict)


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


#: One trial store, or several (e.g. a simulation database and a lab's): their trials are
#: drawn together; trial ids are each database's own.
Stores = Store | Sequence[Store]


def _store_list(store: Stores) -> list[Store]:
    return [store] if isinstance(store, Store) else list(store)


def takeoff_params(params: dict[str, Any]) -> dict[str, Any]:
    """The params that describe a trial's take-off: its own, or for a task (behaviors chained,
    e.g. mount → dismount) its first behavior's, which takes off."""
    behaviors = params.get("behaviors")
    if "takeoff_mode" not in params and behaviors and isinstance(params.get(behaviors[0]), dict):
        return params[behaviors[0]]
    return params


def case_rows(store: Stores, cases: Sequence[str],
              run_id: int | None = None) -> dict[str, list[tuple[Store, Any]]]:
    """case -> [(store, trial summary), ...] of every trial of the case in the stores (of run
    ``run_id`` if given: only with one store, whose run it names).

    Raises :class:`NoTrialsForCase` for a case with no trial in any store, ValueError for a
    run id with several stores, and the store's errors (RunNotFound)."""
    stores = _store_list(store)
    if not stores:
        raise ValueError("no trial database to read")
    if run_id is not None:
        if len(stores) > 1:
            raise ValueError("a run id names a run of one database; give one database with --run")
        stores[0].get_run(run_id)  # RunNotFound for a run that does not exist
    rows = {c: [(st, r) for st in stores for r in st.list_trials(case=c, run_id=run_id)]
            for c in cases}
    for c in cases:
        if not rows[c]:
            present = sorted({x for st in stores for x in _cases_present(st, run_id)})
            raise NoTrialsForCase(c, present, run_id)
    return rows


def load_cases(
    store: Stores,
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
    rows = case_rows(store, cases, run_id)

    out: list[CaseTraces] = []
    for c in cases:
        ct = CaseTraces(c, DEFAULT_TAKEOFF_MODE, {}, False, [], [])
        first = True
        for st, row in rows[c]:
            detail = st.get_trial(row.id)
            params = takeoff_params(detail.params or {})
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
                traj = st.get_trajectory(row.id)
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
                backend=row.backend,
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


#: Backends that simulate (drawn dotted); any other label is a physical robot (solid).
SIMULATED_BACKENDS = ("pybullet", "fake")


def is_simulated(backend: str) -> bool:
    """Whether trials of ``backend`` come from a simulator (the paper draws them dotted)."""
    return backend in SIMULATED_BACKENDS


def line_style(backend: str) -> str:
    """The paper's line style: robot (hardware) solid, simulation dotted."""
    return ":" if is_simulated(backend) else "-"


def backend_handles(backends: set[str], sim_color: str = "black",
                    robot_color: str = "black") -> list[Line2D]:
    """Legend entries for the line styles of the backends drawn."""
    robot = sorted(b for b in backends if not is_simulated(b))
    sim = sorted(b for b in backends if is_simulated(b))
    out = []
    if robot:
        out.append(Line2D([], [], color=robot_color, ls="-", lw=1.1,
                          label=f"robot ({', '.join(robot)}): solid"))
    if sim:
        out.append(Line2D([], [], color=sim_color, ls=":", lw=1.3,
                          label=f"simulation ({', '.join(sim)}): dotted"))
    return out


def _legend_label(ct: CaseTraces) -> str:
    targets = ", ".join(f"{_SYMBOL[ch]} = {_fmt(tg)} ± {eps:g} {_UNIT[ch]}"
                        for ch, (tg, eps) in ct.basin.items())
    n = len(ct.traces)
    extra = f", {len(ct.skipped)} skipped" if ct.skipped else ""
    backends = sorted({tr.backend for tr in ct.traces})
    if len(backends) > 1:
        extra += " (" + ", ".join(f"{b} {sum(tr.backend == b for tr in ct.traces)}"
                                  for b in backends) + ")"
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
                ok = tr.outcome is Outcome.SUCCESS
                ax.plot(tr.t, tr.series[ch], color=color, lw=1.1 if ok else 0.9,
                        ls=line_style(tr.backend), alpha=0.85 if ok else 0.35,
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
    handles += backend_handles({tr.backend for ct in cases for tr in ct.traces})
    if any(tr.outcome is not Outcome.SUCCESS for ct in cases for tr in ct.traces):
        handles.append(Line2D([], [], color="black", lw=0.9, alpha=0.35,
                              label="unsuccessful trial (faded)"))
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
    store: Stores,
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


# --------------------------------------------------------------------------- Fig. 8 (dismount)

DISMOUNT_BEHAVIOR = "dismount"
LIMIT_METRIC = "front_hip_limit_m"  # per segment; in the trial's metrics as <segment>.<this>
LIMIT_COLOR = "red"
SIM_COLOR_FIG8 = "black"  # the paper: simulation black and dotted
FIG8_COLORS = [c for c in CASE_COLORS if c != "#d62728"]  # no red: red is the limit


@dataclasses.dataclass
class HipTrace:
    """One trial's front hip height over its dismount segment.

    t: [s] from the segment's start; height: [m] the front hip's z; limit: [m] the case's
    limit of guard (12) recorded with the trial (None if it was not)."""

    trial_id: int
    idx: int
    backend: str
    outcome: Outcome
    t: np.ndarray
    height: np.ndarray
    limit: float | None


@dataclasses.dataclass
class DismountCase:
    """Everything Fig. 8 draws for one case (one object)."""

    case: str
    traces: list[HipTrace]
    skipped: list[SkippedTrial]

    @property
    def limits(self) -> list[float]:
        """The distinct limits [m] the drawn trials recorded, sorted."""
        return sorted({tr.limit for tr in self.traces if tr.limit is not None})


def dismount_segment(segments: Sequence[Any]) -> Any | None:
    """The first of a trial's segments (:class:`SegmentRecord`) that is the dismount, or None."""
    for seg in segments or []:
        if DISMOUNT_BEHAVIOR in (seg.behavior, seg.name):
            return seg
    return None


def front_hip_height(x: np.ndarray, z: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """The front hip's world height [m] from the base's x, z [m] and pitch phi [rad, nose-up]:
    :meth:`robots.sagittal.SagittalState.hip` at every sample."""
    from robots.sagittal import SagittalState

    st = SagittalState()
    out = np.empty(len(z), dtype=float)
    for i, (xi, zi, pi) in enumerate(zip(x.tolist(), z.tolist(), phi.tolist())):
        st.x, st.z, st.phi = xi, zi, pi
        out[i] = st.hip(front=True)[1]
    return out


def _limit_of(metrics: dict[str, float], seg: dict[str, Any]) -> float | None:
    for v in (metrics.get(f"{seg.name}.{LIMIT_METRIC}"), (seg.metrics or {}).get(LIMIT_METRIC)):
        if v is not None and np.isfinite(v):
            return float(v)
    return None


def load_dismount_cases(store: Stores, case: str | Sequence[str],
                        run_id: int | None = None) -> list[DismountCase]:
    """Read every trial of each case and cut the front hip's height over its dismount segment.

    Raises :class:`NoTrialsForCase` for a case without trials and the store's errors. Trials
    without a dismount segment, whose dismount was not reached, without a trajectory or
    without x, z, phi are skipped with the reason."""
    cases = [case] if isinstance(case, str) else list(dict.fromkeys(case))
    if not cases:
        raise ValueError("no case to plot")
    rows = case_rows(store, cases, run_id)
    out = []
    for c in cases:
        dc = DismountCase(c, [], [])
        for st, row in rows[c]:
            d = st.get_trial(row.id)
            seg = dismount_segment(d.segments)

            def skip(reason: str) -> None:
                dc.skipped.append(SkippedTrial(row.id, c, reason))

            if seg is None:
                skip("no dismount segment")
                continue
            t0, t1 = seg.t0_s, seg.t1_s  # NaN for a segment not reached
            if not (np.isfinite(t0) and np.isfinite(t1)):
                skip(f"dismount {seg.outcome}")
                continue
            try:
                traj = st.get_trajectory(row.id)
            except NoTrajectory:
                skip("no trajectory")
                continue
            missing = [n for n in ("t", "x", "z", "phi") if n not in traj.names()]
            if missing:
                skip(f"trajectory lacks channel(s) {', '.join(missing)}")
                continue
            t = np.asarray(traj.get("t"), dtype=float)
            keep = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
            h = front_hip_height(*(np.asarray(traj.get(n), dtype=float)[keep] for n in ("x", "z", "phi")))
            dc.traces.append(HipTrace(row.id, row.idx, row.backend, d.outcome, t[keep] - t0, h,
                                      _limit_of(d.metrics, seg)))
        out.append(dc)
    return out


def build_fig8(cases: Sequence[DismountCase], title: str | None = None) -> Figure:
    """Paper Fig. 8 of loaded dismount cases (pure): one panel per case, the front hip's height
    against time from the dismount's start; robot trials solid in the case's colour,
    simulated ones black dotted, unsuccessful ones faded; the limit a red line. Artists carry
    gids ``trace:<case>:<trial id>`` and ``limit:<case>``."""
    n = len(cases)
    fig = Figure(figsize=(8.0, 2.4 + 2.2 * n), layout="constrained")
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0])
    backends: set[str] = set()
    for k, (ax, dc) in enumerate(zip(axes, cases)):
        color = FIG8_COLORS[k % len(FIG8_COLORS)]
        for tr in dc.traces:
            backends.add(tr.backend)
            ok = tr.outcome is Outcome.SUCCESS
            ax.plot(tr.t, tr.height, ls=line_style(tr.backend),
                    color=SIM_COLOR_FIG8 if is_simulated(tr.backend) else color,
                    lw=1.2 if ok else 0.9, alpha=0.9 if ok else 0.35,
                    gid=f"trace:{dc.case}:{tr.trial_id}", zorder=2)
        for lim in dc.limits:
            ax.axhline(lim, color=LIMIT_COLOR, lw=1.6, gid=f"limit:{dc.case}", zorder=3)
        n_ok = sum(tr.outcome is Outcome.SUCCESS for tr in dc.traces)
        lim_txt = (", limit " + ", ".join(f"{v:.3g}" for v in dc.limits) + " m") if dc.limits else \
            ", limit not recorded"
        skipped = f", {len(dc.skipped)} skipped" if dc.skipped else ""
        ax.set_title(f"{dc.case}: {len(dc.traces)} trial(s), {n_ok} success(es){skipped}{lim_txt}",
                     fontsize=9, loc="left")
        ax.set_ylabel("front hip z [m]")
        ax.grid(True, lw=0.4, alpha=0.5)
    axes[-1].set_xlabel("time since the dismount's start [s]")
    handles = [Line2D([], [], color=LIMIT_COLOR, lw=1.6,
                      label="maximum front hip height of guard (12)")]
    handles += backend_handles(backends, sim_color=SIM_COLOR_FIG8, robot_color=FIG8_COLORS[0])
    if any(tr.outcome is not Outcome.SUCCESS for dc in cases for tr in dc.traces):
        handles.append(Line2D([], [], color="black", lw=0.9, alpha=0.35,
                              label="unsuccessful trial (faded)"))
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=7.5, frameon=False)
    fig.suptitle(title or "Dismount: the front hip's height per trial (Fig. 8)", fontsize=11)
    return fig


# --------------------------------------------------------------------------- Fig. 10 (leap)

#: Fig. 10's panels: channel, axis label (the COM's velocity: the templates' state).
FIG10_CHANNELS = (("com_xd", "ẋ [m/s]"), ("com_zd", "ż [m/s]"), ("phi", "pitch φ [rad]"), ("z", "z [m]"))
#: Fig. 10's mode colours (the paper's caption): DSG magenta, SSG green, A1 cyan, DSS yellow, A2 white.
FIG10_MODE_COLOURS = {"DSG": "magenta", "SSG": "green", "A1": "cyan", "DSS": "yellow", "A2": "white"}


def build_fig10(store: Stores, case: str | Sequence[str], run_id: int | None = None,
                out: Path | None = None) -> Figure:
    """Paper Fig. 10 for one or more leap cases, one column each: ẋ, ż, φ and z against time
    (from the trial's start) for every repetition with a trajectory, in the case's colour,
    robot trials solid and simulated ones dotted (unsuccessful ones faded); the DSG and DSS
    basins of ẋ and ż shaded in the case's colour (target ± eps, from the trials' params,
    labelled with their mode); vertical bands in the paper's mode colours between each mode's
    mean entry and mean exit times over the column's trials. Artists carry gids
    ``trace:<id>:<ch>``, ``basin:<mode>:<ch>`` and ``mode:<name>``. Written to ``out`` if given
    (format by suffix). Raises :class:`NoTrialsForCase` when a case has no trials."""
    cases = [case] if isinstance(case, str) else list(dict.fromkeys(case))
    if not cases:
        raise ValueError("no case to plot")
    rows_of = case_rows(store, cases, run_id)
    ncol = len(cases)
    fig = Figure(figsize=(8.0 if ncol == 1 else 5.0 * ncol, 9.0), layout="constrained")
    grid = fig.subplots(len(FIG10_CHANNELS), ncol, sharex="col", squeeze=False)
    backends: set[str] = set()
    any_failed = False
    for k, c in enumerate(cases):
        axes = list(grid[:, k])
        color = CASE_COLORS[k % len(CASE_COLORS)]
        enter: dict[str, list[float]] = {}
        leave: dict[str, list[float]] = {}
        regions: dict[str, list[float]] = {}  # leg sub-mode -> its entry time per trial [s]
        basins: dict[tuple[str, str], tuple[float, float]] = {}
        drawn = 0
        for st, row in rows_of[c]:
            d = st.get_trial(row.id)
            try:
                traj = st.get_trajectory(row.id)
            except NoTrajectory:
                continue
            if any(ch not in traj.names() for ch, _ in FIG10_CHANNELS):
                continue
            t = np.asarray(traj.get("t"), dtype=float)
            ok = d.outcome is Outcome.SUCCESS
            any_failed |= not ok
            backends.add(d.backend)
            for ax, (ch, _) in zip(axes, FIG10_CHANNELS):
                ax.plot(t, np.asarray(traj.get(ch), dtype=float), ls=line_style(d.backend),
                        color=color, lw=0.9, alpha=0.9 if ok else 0.35, gid=f"trace:{row.id}:{ch}")
            drawn += 1
            seen: set[str] = set()
            for tr in d.transitions:
                if ":" in tr.dst:  # a leg region's sub-mode (e.g. front:OVER), first entry per trial
                    if tr.dst not in seen:
                        regions.setdefault(tr.dst, []).append(tr.t_s)
                        seen.add(tr.dst)
                    continue
                if tr.dst in FIG10_MODE_COLOURS and tr.dst not in seen:
                    enter.setdefault(tr.dst, []).append(tr.t_s)
                    seen.add(tr.dst)
                if tr.src in FIG10_MODE_COLOURS and tr.src in seen and \
                        len(leave.get(tr.src, [])) < len(enter[tr.src]):
                    leave.setdefault(tr.src, []).append(tr.t_s)
            p = d.params or {}
            tg = p.get("targets", {})
            for mode, xd, zd in (("DSG", "xd_target_mps", "zd_target_mps"),
                                 ("DSS", "dss_xd_target_mps", "dss_zd_target_mps")):
                if xd in tg and zd in tg:
                    basins[(mode, "com_xd")] = (float(tg[xd]), float(tg.get("eps_x_mps", 0.1)))
                    basins[(mode, "com_zd")] = (float(tg[zd]), float(tg.get("eps_z_mps", 0.1)))
        for (mode, ch), (cen, e) in basins.items():
            ax = axes[[n for n, _ in FIG10_CHANNELS].index(ch)]
            ax.axhspan(cen - e, cen + e, color=color, alpha=0.22, lw=0, gid=f"basin:{mode}:{ch}")
            ax.annotate(mode, (0.005, cen), xycoords=("axes fraction", "data"), fontsize=7,
                        va="center", color=color)
        for mode, ts in enter.items():
            t0 = float(np.mean(ts))
            t1 = float(np.mean(leave[mode])) if leave.get(mode) else t0
            for i, ax in enumerate(axes):
                white = FIG10_MODE_COLOURS[mode] == "white"  # A2: outlined to be seen
                ax.axvspan(t0, max(t1, t0 + 1e-3), fc=FIG10_MODE_COLOURS[mode],
                           alpha=0.5 if white else 0.15, ec="0.6" if white else "none",
                           lw=0.6 if white else 0, gid=f"mode:{mode}" if i == 0 else None,
                           label=mode if i == 0 else None)
        for j, (sub, ts) in enumerate(sorted(regions.items(), key=lambda kv: float(np.mean(kv[1])))):
            t_sub = float(np.mean(ts))  # the legs' sub-modes, dotted at their mean entry
            for i, ax in enumerate(axes):
                ax.axvline(t_sub, color="0.25", lw=0.7, ls=":", gid=f"region:{sub}" if i == 0 else None)
            axes[-1].annotate(sub, (t_sub, 0.02), xycoords=("data", "axes fraction"), fontsize=6, rotation=90,
                              va="bottom", ha="right", color="0.25")
        for ax, (_, label) in zip(axes, FIG10_CHANNELS):
            ax.set_ylabel(label)
            ax.grid(True, lw=0.4, alpha=0.5)
        axes[-1].set_xlabel("time since trial start [s]")
        axes[0].set_title(f"{c}: {drawn} repetition(s)", fontsize=9, loc="left")
        if enter:
            axes[0].legend(loc="upper right", fontsize="small", ncol=5)
    handles = backend_handles(backends, sim_color=CASE_COLORS[0], robot_color=CASE_COLORS[0])
    if any_failed:
        handles.append(Line2D([], [], color="black", lw=0.9, alpha=0.35,
                              label="unsuccessful trial (faded)"))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=7.5,
                   frameon=False)
    fig.suptitle(f"Leap: {', '.join(cases)} (Fig. 10)", fontsize=11)
    if out is not None:
        fig.savefig(out, format=output_format(out), dpi=150)
    return fig


# --------------------------------------------------------------------------- the push (rearrangement)

PUSH_BEHAVIOR = "push"
#: The push criterion's bands (controllers.criteria.ObjectPushedTo: +-5 cm along, 10 deg turn).
PUSH_ALONG_TOL_M = 0.05
PUSH_TURN_DEG = 10.0


@dataclasses.dataclass
class PushTrace:
    """One trial's push segment: time from its start [s], the object's displacement along the
    robot's heading at that start [m], its yaw change [deg], and the goal [m]."""

    trial_id: int
    idx: int
    backend: str
    outcome: Outcome
    t: np.ndarray
    along: np.ndarray
    yaw_deg: np.ndarray
    goal_m: float | None


def push_segment(segments: Sequence[Any]) -> Any | None:
    """The first of a trial's segments that is the push, or None."""
    for seg in segments or []:
        if PUSH_BEHAVIOR in (seg.behavior, seg.name):
            return seg
    return None


def load_push_cases(store: Stores, cases: Sequence[str], run_id: int | None = None
                    ) -> tuple[dict[str, list[PushTrace]], list[SkippedTrial]]:
    """case -> the push segment of each of its trials (skipped: no push segment, not reached,
    no trajectory). Raises :class:`NoTrialsForCase` for a case without trials."""
    rows = case_rows(store, list(dict.fromkeys(cases)), run_id)
    out: dict[str, list[PushTrace]] = {}
    skipped: list[SkippedTrial] = []
    for c in dict.fromkeys(cases):
        out[c] = []
        for st, row in rows[c]:
            d = st.get_trial(row.id)
            seg = push_segment(d.segments)
            if seg is None or not (np.isfinite(seg.t0_s) and np.isfinite(seg.t1_s)):
                skipped.append(SkippedTrial(row.id, c, "no push segment" if seg is None else f"push {seg.outcome}"))
                continue
            try:
                traj = st.get_trajectory(row.id)
            except NoTrajectory:
                skipped.append(SkippedTrial(row.id, c, "no trajectory"))
                continue
            t = np.asarray(traj.get("t"), dtype=float)
            keep = (t >= seg.t0_s - 1e-9) & (t <= seg.t1_s + 1e-9)
            ox, oy, oyaw, yaw = (np.asarray(traj.get(n), dtype=float)[keep] for n in ("obj_x", "obj_y", "obj_yaw", "yaw"))
            h = yaw[0]
            along = np.cos(h) * (ox - ox[0]) + np.sin(h) * (oy - oy[0])
            turn = np.degrees(np.remainder(oyaw - oyaw[0] + np.pi, 2 * np.pi) - np.pi)
            goal = (seg.metrics or {}).get("push_goal_m", d.metrics.get(f"{seg.name}.push_goal_m"))
            out[c].append(PushTrace(row.id, row.idx, row.backend, d.outcome, t[keep] - t[keep][0], along, turn,
                                    None if goal is None else float(goal)))
    return out, skipped


def build_push_figure(traces: dict[str, list[PushTrace]], title: str | None = None) -> Figure:
    """The push per repetition (pure): per case a row of two panels against time from the push's
    start, the object's displacement along the heading with the goal band (goal +-5 cm) and its
    yaw change with the +-10 deg band; robot trials solid, simulated ones dotted, unsuccessful
    ones faded. Artists carry gids ``trace:<case>:<trial id>:along|yaw`` and ``goal:<case>``."""
    n = len(traces)
    fig = Figure(figsize=(10.0, 1.6 + 2.4 * n), layout="constrained")
    axes = fig.subplots(n, 2, sharex=True, squeeze=False)
    backends: set[str] = set()
    for k, (case, trs) in enumerate(traces.items()):
        color = FIG8_COLORS[k % len(FIG8_COLORS)]
        ax_x, ax_y = axes[k]
        for tr in trs:
            backends.add(tr.backend)
            ok = tr.outcome is Outcome.SUCCESS
            kw = dict(ls=line_style(tr.backend), color=color, lw=1.1 if ok else 0.9, alpha=0.9 if ok else 0.35)
            ax_x.plot(tr.t, tr.along, gid=f"trace:{case}:{tr.trial_id}:along", **kw)
            ax_y.plot(tr.t, tr.yaw_deg, gid=f"trace:{case}:{tr.trial_id}:yaw", **kw)
        for goal in sorted({tr.goal_m for tr in trs if tr.goal_m is not None}):
            ax_x.axhspan(goal - PUSH_ALONG_TOL_M, goal + PUSH_ALONG_TOL_M, color=color, alpha=0.15,
                         gid=f"goal:{case}")
            ax_x.axhline(goal, color=color, lw=0.8, ls="--")
        ax_y.axhspan(-PUSH_TURN_DEG, PUSH_TURN_DEG, color="grey", alpha=0.1)
        n_ok = sum(tr.outcome is Outcome.SUCCESS for tr in trs)
        ax_x.set_title(f"{case}: {len(trs)} trial(s), {n_ok} task success(es)", fontsize=9, loc="left")
        ax_x.set_ylabel("object x along heading [m]")
        ax_y.set_ylabel("object yaw change [deg]")
        for ax in (ax_x, ax_y):
            ax.grid(True, lw=0.4, alpha=0.5)
    for ax in axes[-1]:
        ax.set_xlabel("time since the push's start [s]")
    handles = [Patch(color="grey", alpha=0.3, label="goal ± 5 cm / yaw ± 10°")]
    handles += backend_handles(backends, sim_color=FIG8_COLORS[0], robot_color=FIG8_COLORS[0])
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=7.5, frameon=False)
    fig.suptitle(title or "Push: the object's displacement and yaw per trial", fontsize=11)
    return fig


# --------------------------------------------------------------------------- which figure

FIGURES = ("6", "8", "10", "push", "envelope")


def figure_for(params: dict[str, Any], segments: Sequence[Any] = ()) -> str:
    """The figure a trial calls for: "push" for a task with a push segment (rearrangement),
    "8" for a task with a dismount segment, "10" for a leap, "6" (take-off) otherwise."""
    if PUSH_BEHAVIOR in (params.get("behaviors") or ()) and push_segment(segments) is not None:
        return "push"
    if dismount_segment(segments) is not None:
        return "8"
    if params.get("behavior") == "leap":
        return "10"
    return "6"


def figures_of_cases(store: Stores, cases: Sequence[str],
                     run_id: int | None = None) -> dict[str, str]:
    """case -> the figure its first trial (of ``run_id`` if given) calls for.

    Raises :class:`NoTrialsForCase` for a case without trials."""
    rows = case_rows(store, list(dict.fromkeys(cases)), run_id)
    out = {}
    for c, found in rows.items():
        st, row = found[0]
        d = st.get_trial(row.id)
        out[c] = figure_for(d.params or {}, d.segments)
    return out


def _plot_envelope(store: Stores, cases: Sequence[str], out: Path, fmt: str,
                   run_id: int | None) -> PlotSummary:
    """The robustness envelope of each case (pedictl.analysis.envelope) from one store."""
    from pedictl.analysis import envelope as env_lib
    from pedictl.execution.catalog import CASES

    stores = _store_list(store)
    if len(stores) != 1 or run_id is not None:
        raise ValueError("the envelope is read from one database, from every run in it: give one --db, no --run")
    case_rows(stores, cases)  # NoTrialsForCase for a case without trials
    envs = []
    for c in cases:
        nominal = env_lib.case_nominal(CASES[c].params) if c in CASES else {a[0]: a[3] for a in env_lib.AXES}
        default_object = CASES[c].params.get("object") if c in CASES else None
        envs.append(env_lib.load_envelope(stores[0], c, nominal, default_object=default_object))
    if not any(e.n_used for e in envs):
        why = "; ".join(f"{e.case}: {', '.join(f'{n} {k}' for k, n in e.left_out.items()) or 'none'}" for e in envs)
        raise ValueError(f"no trial of {', '.join(cases)} is on a mismatch axis (left out: {why})")
    env_lib.write_envelope_figure(envs, out, fmt)
    skipped = sum(sum(e.left_out.values()) for e in envs)
    return PlotSummary(cases=list(cases), trials_drawn=sum(e.n_used for e in envs), trials_skipped=skipped,
                       path=out, figure="envelope", envelope_rows={e.case: env_lib.envelope_rows(e) for e in envs})


def plot_figure(store: Stores, cases: Sequence[str], out: Path, run_id: int | None = None,
                window_s: tuple[float, float] = DEFAULT_WINDOW_S,
                figure: str | None = None) -> PlotSummary:
    """Write the paper figure the cases call for (or ``figure``: "6", "8", "10", "push", or
    "envelope": success against each mismatch axis alone) to ``out``, from the trials of one
    store or several.

    Cases that call for different figures are refused (ValueError naming them). Raises what
    :func:`plot_case` raises."""
    out = Path(out)
    fmt = output_format(out)
    if not out.parent.is_dir():
        raise FileNotFoundError(f"output directory {str(out.parent)!r} does not exist")
    cases = list(dict.fromkeys(cases))
    if figure is None:
        kinds = figures_of_cases(store, cases, run_id)
        if len(set(kinds.values())) > 1:
            raise ValueError("the cases call for different figures: " + "; ".join(
                f"{c}: Fig. {k}" for c, k in kinds.items()) + "; plot them separately")
        figure = next(iter(kinds.values()))
    if figure not in FIGURES:
        raise ValueError(f"no paper figure {figure!r}; figures: {', '.join(FIGURES)}")
    if figure == "6":
        summary = plot_case(store, cases, out, run_id=run_id, window_s=window_s)
        summary.figure = "6"
        return summary
    if figure == "8":
        dcs = load_dismount_cases(store, cases, run_id)
        if not any(dc.traces for dc in dcs):
            # An empty figure answers nothing: say why nothing can be drawn instead.
            skipped = [sk for dc in dcs for sk in dc.skipped]
            names = ", ".join(cases)
            if all(sk.reason == "no dismount segment" for sk in skipped):
                raise ValueError(f"no trial of {names} has a dismount segment (Fig. 8)")
            reasons = sorted({sk.reason for sk in skipped})
            raise ValueError(f"no trial of {names} can be drawn in Fig. 8: {len(skipped)} skipped "
                             f"({'; '.join(reasons)})")
        fig = build_fig8(dcs)
        fig.savefig(out, format=fmt, dpi=150)
        skipped = [sk for dc in dcs for sk in dc.skipped]
        return PlotSummary(cases=cases, trials_drawn=sum(len(dc.traces) for dc in dcs),
                           trials_skipped=len(skipped), path=out, skipped=skipped, figure="8")
    if figure == "envelope":
        return _plot_envelope(store, cases, out, fmt, run_id)
    if figure == "push":
        traces, skipped = load_push_cases(store, cases, run_id)
        drawn = sum(len(v) for v in traces.values())
        if not drawn:
            raise ValueError(f"no trial of {', '.join(cases)} has a push segment to draw "
                             f"({len(skipped)} skipped: {'; '.join(sorted({sk.reason for sk in skipped}))})")
        build_push_figure(traces).savefig(out, format=fmt, dpi=150)
        return PlotSummary(cases=cases, trials_drawn=drawn, trials_skipped=len(skipped), path=out,
                           skipped=skipped, figure="push")
    fig = build_fig10(store, cases, run_id=run_id)
    fig.savefig(out, format=fmt, dpi=150)
    drawn = sum(1 for ax in fig.get_axes() for ln in ax.lines
                if (ln.get_gid() or "").endswith(f":{FIG10_CHANNELS[0][0]}"))
    total = sum(len(found) for found in case_rows(store, cases, run_id).values())
    return PlotSummary(cases=cases, trials_drawn=drawn, trials_skipped=total - drawn, path=out,
                       figure="10")
