"""Compare two selections of stored trials (e.g. simulation against the robot).

The two sides are aligned on their logged mode transitions: every trial's clock is warped,
piecewise linearly, so that its transitions fall on a common *reference* timeline (the mean
time of each transition over every trial of both sides). Take-off, touchdown and grasp then
line up even when the phases last different times on the two sides. Before the first and
after the last transition the warp is a pure shift (slope 1).

What is computed (:func:`compare`):

- per channel and per mode of the reference timeline: the RMS and the maximum of the
  difference of the two sides' mean traces, and each side's spread (the RMS over the mode's
  samples of the across-trial standard deviation), in the channel's unit;
- per transition: each side's times [s from the trial's start] (median, IQR) and the median
  and IQR of all pairwise differences A - B (unpaired trials: every A trial against every B
  trial);
- success rates side by side with 95 % Wilson intervals and a two-sided Fisher exact test
  (error trials are left out of n, as in ``pedictl report``);
- reset-map prediction errors (actual - predicted) on both sides, per prediction and quantity.

Transitions correspond by (source mode, destination mode, occurrence): the guard that fired
may differ (a hardware take-off that ran out of stroke still leaves DSG for A). Only the
transitions that every traced trial of both sides logged, in a common order, are anchors.

Selections are refused (:class:`SelectionError`) when empty or when their trials do not share
one mode graph (the graph recorded in ``params.graph``, or the modes their transitions name).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from fractions import Fraction
from typing import Any

import numpy as np

from pedictl.records import Outcome, Trajectory
from pedictl.analysis.report import wilson_interval
from pedictl.store.writer import NoTrajectory, Store, TrialDetail

#: Channels compared when none are asked for: the body and COM state the templates act on.
DEFAULT_CHANNELS = ("x", "z", "phi", "roll", "xd", "zd", "phid", "com_x", "com_z", "com_xd", "com_zd")
#: Channels the overlay draws by default (the paper's Fig. 6 / 8 / 10 quantities).
PLOT_CHANNELS = ("phi", "com_xd", "com_zd", "com_z")
SELECTION_KEYS = ("case", "backend", "run", "outcome", "trial")
FISHER_REL_TOL = 1e-7  # tables this close in probability to the observed count as "as extreme"


class SelectionError(ValueError):
    """An unusable selection: empty, unknown key, or no mode graph shared with the other side."""


# --------------------------------------------------------------------------- statistics


def fisher_exact(a: int, b: int, c: int, d: int) -> float:
    """Two-sided Fisher exact test p-value of the 2x2 table [[a, b], [c, d]].

    Exact (rational arithmetic on hypergeometric probabilities): the p-value is the sum of the
    probabilities of every table with the same margins that is no more probable than the
    observed one (the usual "sum of small p" definition, as R's fisher.test and scipy use).
    """
    if min(a, b, c, d) < 0:
        raise ValueError("table entries must be >= 0")
    row1, col1, n = a + b, a + c, a + b + c + d
    if n == 0:
        return 1.0
    lo, hi = max(0, row1 + col1 - n), min(row1, col1)
    denom = math.comb(n, col1)

    def prob(x: int) -> Fraction:
        return Fraction(math.comb(row1, x) * math.comb(n - row1, col1 - x), denom)

    p_obs = prob(a)
    cut = p_obs * (1 + Fraction(FISHER_REL_TOL))
    total = sum((p for p in (prob(x) for x in range(lo, hi + 1)) if p <= cut), Fraction(0))
    return min(1.0, float(total))


def _median_iqr(values: Sequence[float]) -> tuple[float | None, float | None, float | None]:
    """(median, 25th, 75th percentile), or Nones for no values."""
    if not len(values):
        return None, None, None
    v = np.asarray(values, dtype=float)
    return float(np.median(v)), float(np.percentile(v, 25)), float(np.percentile(v, 75))


# --------------------------------------------------------------------------- selection


@dataclasses.dataclass
class LoadedTrial:
    """One trial of a side: its detail (transitions, predictions, params) and trajectory."""

    detail: TrialDetail
    traj: Trajectory | None


@dataclasses.dataclass
class Side:
    """One selection: a label (for tables and legends) and its trials."""

    label: str
    trials: list[LoadedTrial]

    @property
    def backends(self) -> list[str]:
        return sorted({t.detail.backend for t in self.trials})


def parse_selection(items: Iterable[str], case: str | None = None) -> dict[str, str]:
    """``["backend=hardware", "run=3"]`` -> {"backend": "hardware", "run": "3"}; a bare
    ``"12,13"`` means trial ids. ``case`` (the shared --case) applies unless overridden.
    Repeated items combine: ``trial`` ids accumulate; any other key given twice with two
    different values is refused (a trial cannot have two backends), never silently the last."""
    out: dict[str, str] = {} if case is None else {"case": case}
    given: set[str] = set()
    for item in items:
        for part in item.split():
            key, eq, value = part.partition("=")
            if not eq:
                key, value = "trial", part
            key = key.strip().lower()
            if key in ("id", "ids", "trials", "trial_id"):
                key = "trial"
            if key not in SELECTION_KEYS:
                raise SelectionError(f"unknown selection key {key!r} in {item!r}; keys: "
                                     + ", ".join(SELECTION_KEYS))
            if not value:
                raise SelectionError(f"empty value in selection {item!r}")
            _check_value(key, value, item)
            if key in given:
                if key == "trial":
                    value = f"{out[key]},{value}"
                elif value != out[key]:
                    raise SelectionError(f"selection key {key!r} given twice ({out[key]!r} and "
                                         f"{value!r}); one selection has one {key}")
            given.add(key)
            out[key] = value
    return out


def _check_value(key: str, value: str, item: str) -> None:
    """Refuse a selection value that can match nothing for its form (not for its content)."""
    if key in ("trial", "run"):
        for v in value.replace(",", " ").split():
            if not (v.isdigit() and int(v) >= 1):
                raise SelectionError(f"selection {item!r}: {v!r} is not a {key} id (a whole number from 1)")
    elif key == "outcome" and value not in {o.value for o in Outcome}:
        raise SelectionError(f"selection {item!r}: outcome {value!r} is not one of "
                             + ", ".join(o.value for o in Outcome))


def select(store: Store, sel: dict[str, str], label: str) -> Side:
    """Load every trial matching ``sel`` (keys of :data:`SELECTION_KEYS`)."""
    try:
        if "trial" in sel:
            ids = [int(s) for s in sel["trial"].replace(",", " ").split()]
        else:
            run_id = int(sel["run"]) if "run" in sel else None
            rows = store.list_trials(case=sel.get("case"), backend=sel.get("backend"),
                                     run_id=run_id, outcome=sel.get("outcome"))
            ids = [r.id for r in rows]
    except ValueError as exc:
        raise SelectionError(f"selection {label}: {exc}") from None
    trials = []
    for tid in ids:
        d = store.get_trial(tid)
        if "trial" in sel and any(k in sel and str(getattr(d, k)) != sel[k]
                                  for k in ("case", "backend")):
            continue
        try:
            traj = store.get_trajectory(tid)
        except NoTrajectory:
            traj = None
        trials.append(LoadedTrial(d, traj))
    if not trials:
        what = " ".join(f"{k}={v}" for k, v in sel.items()) or "(everything)"
        raise SelectionError(f"selection {label} ({what}) matches no trials")
    return Side(label, trials)


def mode_graph(d: TrialDetail) -> frozenset[str]:
    """The modes of a trial's recorded graph (or, without one, of its logged transitions)."""
    graph = (d.params or {}).get("graph") or {}
    if graph.get("modes"):
        return frozenset(graph["modes"])
    return frozenset([tr.src for tr in d.transitions] + [tr.dst for tr in d.transitions])


def check_graphs(a: Side, b: Side) -> frozenset[str]:
    """The mode graph both sides share; :class:`SelectionError` when they do not share one."""
    graphs: dict[frozenset[str], list[str]] = {}
    for side in (a, b):
        for t in side.trials:
            graphs.setdefault(mode_graph(t.detail), []).append(f"{side.label}:{t.detail.id}")
    if len(graphs) == 1:
        (g,) = graphs
        if g:
            return g
    desc = "; ".join(f"{{{', '.join(sorted(g)) or 'no modes'}}} in trial(s) {', '.join(w[:4])}"
                     + (" ..." if len(w) > 4 else "") for g, w in graphs.items())
    raise SelectionError(f"the selections share no mode graph: {desc}")


# --------------------------------------------------------------------------- alignment


def transition_keys(d: TrialDetail) -> list[tuple[tuple[str, str, int], float]]:
    """[((src, dst, occurrence), t_s)] of a trial's transitions, in order."""
    seen: dict[tuple[str, str], int] = {}
    out = []
    for tr in d.transitions:
        k = (tr.src, tr.dst)
        seen[k] = seen.get(k, 0) + 1
        out.append(((tr.src, tr.dst, seen[k]), float(tr.t_s)))
    return out


def common_anchors(trials: Sequence[TrialDetail]) -> list[tuple[str, str, int]]:
    """The transitions every trial logged, in an order all of them agree with."""
    if not trials:
        return []
    per = [dict(transition_keys(d)) for d in trials]
    keys = [k for k, _ in transition_keys(trials[0]) if all(k in p for p in per)]
    out: list[tuple[str, str, int]] = []
    for k in keys:  # greedy: keep a key only if it comes after the last kept one everywhere
        if all(not out or p[k] > p[out[-1]] for p in per):
            out.append(k)
    return out


def warp(t: np.ndarray, raw: Sequence[float], ref: Sequence[float]) -> np.ndarray:
    """Map a trial's times ``t`` [s] onto the reference timeline: piecewise linear through
    (raw[i], ref[i]), a shift outside the anchors; the identity without anchors."""
    t = np.asarray(t, dtype=float)
    if not len(raw):
        return t.copy()
    out = np.interp(t, raw, ref)
    before, after = t < raw[0], t > raw[-1]
    out[before] = t[before] - raw[0] + ref[0]
    out[after] = t[after] - raw[-1] + ref[-1]
    return out


@dataclasses.dataclass
class Aligned:
    """Both sides resampled on one reference grid.

    grid: reference time [s]; mode: the reference mode at each grid point; anchors: the
    corresponding transitions and their reference times; series[side][channel]: (n_trials,
    len(grid)) samples; units: channel -> unit; trial_ids[side]: the traced trials.
    """

    grid: np.ndarray
    mode: np.ndarray
    anchors: list[tuple[str, str, int]]
    ref_times: list[float]
    series: dict[str, dict[str, np.ndarray]]
    units: dict[str, str]
    trial_ids: dict[str, list[int]]
    skipped: list[str]


def align(a: Side, b: Side, channels: Sequence[str] | None = None, dt_s: float = 0.001) -> Aligned:
    """Warp every traced trial of both sides onto the reference timeline and resample."""
    skipped: list[str] = []
    traced: dict[str, list[LoadedTrial]] = {}
    for side in (a, b):
        keep = []
        for t in side.trials:
            if t.traj is None or len(t.traj) < 2 or "t" not in t.traj.names():
                skipped.append(f"{side.label}:{t.detail.id} has no trajectory")
            elif t.detail.outcome is Outcome.ERROR:
                skipped.append(f"{side.label}:{t.detail.id} ended in error")
            else:
                keep.append(t)
        if not keep:
            raise SelectionError(f"selection {side.label} has no trial with a trajectory to compare")
        traced[side.label] = keep
    everyone = traced[a.label] + traced[b.label]
    anchors = common_anchors([t.detail for t in everyone])
    raw = {id(t): [dict(transition_keys(t.detail))[k] for k in anchors] for t in everyone}
    ref = [float(np.mean([raw[id(t)][i] for t in everyone])) for i in range(len(anchors))]

    names = list(channels) if channels else list(DEFAULT_CHANNELS)
    present = [n for n in names if all(n in t.traj.names() for t in everyone)]
    if channels:
        missing = [n for n in names if n not in present]
        if missing:
            raise SelectionError(f"channel(s) {', '.join(missing)} missing from some trials")
    units = {n: everyone[0].traj.unit(n) for n in present}
    warped = {id(t): warp(t.traj.get("t"), raw[id(t)], ref) for t in everyone}
    start = max(w[0] for w in warped.values())
    end = min(w[-1] for w in warped.values())
    if end <= start:
        raise SelectionError("the selections' trials share no stretch of the reference timeline")
    grid = np.arange(start, end + 1e-12, dt_s)
    series: dict[str, dict[str, np.ndarray]] = {}
    for side in (a, b):
        series[side.label] = {
            n: np.stack([np.interp(grid, warped[id(t)], np.asarray(t.traj.get(n), dtype=float))
                         for t in traced[side.label]])
            for n in present
        }
    if anchors:
        idx = np.searchsorted(np.asarray(ref), grid, side="right")  # anchors at or before
        labels = np.array([anchors[0][0]] + [k[1] for k in anchors], dtype=object)
        mode = labels[idx]
    else:
        mode = np.array(["all"] * len(grid), dtype=object)
    return Aligned(grid, mode, anchors, ref, series, units,
                   {s: [t.detail.id for t in traced[s]] for s in traced}, skipped)


# --------------------------------------------------------------------------- comparison


def _spread(x: np.ndarray) -> np.ndarray:
    """Across-trial standard deviation per sample (0 for a single trial)."""
    return x.std(axis=0, ddof=1) if x.shape[0] > 1 else np.zeros(x.shape[1])


def channel_differences(al: Aligned, a: str, b: str) -> list[dict[str, Any]]:
    """Rows {channel, unit, mode, n_samples, rms_diff, max_abs_diff, spread_a, spread_b}: the
    mean traces' difference A - B, per reference mode (in time order) and over "all"."""
    modes = list(dict.fromkeys(al.mode.tolist()))
    rows = []
    for ch, unit in al.units.items():
        xa, xb = al.series[a][ch], al.series[b][ch]
        diff = xa.mean(axis=0) - xb.mean(axis=0)
        sa, sb = _spread(xa), _spread(xb)
        for m in modes + ["all"]:
            sel = np.ones(len(al.grid), bool) if m == "all" else al.mode == m
            if not sel.any():
                continue
            d = diff[sel]
            rows.append({
                "channel": ch, "unit": unit, "mode": m, "n_samples": int(sel.sum()),
                "rms_diff": float(np.sqrt(np.mean(d * d))), "max_abs_diff": float(np.abs(d).max()),
                "mean_diff": float(d.mean()),
                "spread_a": float(np.sqrt(np.mean(sa[sel] ** 2))),
                "spread_b": float(np.sqrt(np.mean(sb[sel] ** 2))),
            })
    return rows


def transition_timing(a: Side, b: Side, anchors: Sequence[tuple[str, str, int]]) -> list[dict[str, Any]]:
    """Per anchor transition: each side's times [s from trial start] (median, IQR) and the
    median and IQR of the pairwise differences A - B [s]. Error trials are left out."""
    def times(side: Side, k: tuple[str, str, int]) -> list[float]:
        out = []
        for t in side.trials:
            if t.detail.outcome is Outcome.ERROR:
                continue
            tk = dict(transition_keys(t.detail))
            if k in tk:
                out.append(tk[k])
        return out

    rows = []
    for k in anchors:
        ta, tb = times(a, k), times(b, k)
        pairs = [x - y for x in ta for y in tb]
        ma, qa1, qa3 = _median_iqr(ta)
        mb, qb1, qb3 = _median_iqr(tb)
        md, qd1, qd3 = _median_iqr(pairs)
        rows.append({
            "transition": f"{k[0]}->{k[1]}" + (f" #{k[2]}" if k[2] > 1 else ""),
            "src": k[0], "dst": k[1], "occurrence": k[2], "n_a": len(ta), "n_b": len(tb),
            "a_median_s": ma, "a_q25_s": qa1, "a_q75_s": qa3,
            "b_median_s": mb, "b_q25_s": qb1, "b_q75_s": qb3,
            "diff_median_s": md, "diff_q25_s": qd1, "diff_q75_s": qd3,
            "diff_iqr_s": None if qd1 is None else qd3 - qd1,
        })
    return rows


def success_rates(a: Side, b: Side) -> dict[str, Any]:
    """Successes / judged trials per side (errors excluded) with Wilson 95 % intervals, and
    the two-sided Fisher exact p-value of the 2x2 table."""
    out: dict[str, Any] = {}
    ks = []
    for side in (a, b):
        oc = [t.detail.outcome for t in side.trials]
        n = sum(o is not Outcome.ERROR for o in oc)
        k = sum(o is Outcome.SUCCESS for o in oc)
        lo, hi = wilson_interval(k, n)
        out[side.label] = {"n": n, "successes": k, "errors": len(oc) - n,
                           "rate": k / n if n else None, "lower": lo, "upper": hi}
        ks.append((k, n))
    (ka, na), (kb, nb) = ks
    out["fisher_p"] = fisher_exact(ka, na - ka, kb, nb - kb)
    return out


def prediction_errors(a: Side, b: Side) -> list[dict[str, Any]]:
    """Per (prediction, quantity): each side's n and median / IQR of actual - predicted."""
    def errors(side: Side) -> dict[tuple[str, str, str], list[float]]:
        out: dict[tuple[str, str, str], list[float]] = {}
        for t in side.trials:
            for p in t.detail.predictions:
                if p.actual is None or not math.isfinite(p.predicted):
                    continue
                out.setdefault((p.name, p.quantity, p.unit), []).append(p.actual - p.predicted)
        return out

    ea, eb = errors(a), errors(b)
    rows = []
    for key in sorted(set(ea) | set(eb)):
        ma, qa1, qa3 = _median_iqr(ea.get(key, []))
        mb, qb1, qb3 = _median_iqr(eb.get(key, []))
        rows.append({"prediction": key[0], "quantity": key[1], "unit": key[2],
                     "n_a": len(ea.get(key, [])), "a_median": ma, "a_q25": qa1, "a_q75": qa3,
                     "n_b": len(eb.get(key, [])), "b_median": mb, "b_q25": qb1, "b_q75": qb3})
    return rows


@dataclasses.dataclass
class Comparison:
    """Everything :func:`compare` found (plain data; ``to_dict`` is the --json output)."""

    a: str
    b: str
    a_selection: dict[str, str]
    b_selection: dict[str, str]
    a_trials: list[int]
    b_trials: list[int]
    modes: list[str]
    anchors: list[dict[str, Any]]
    channels: list[dict[str, Any]]
    timing: list[dict[str, Any]]
    success: dict[str, Any]
    predictions: list[dict[str, Any]]
    skipped: list[str]
    aligned: Aligned | None = dataclasses.field(default=None, repr=False)
    sides: tuple[Side, Side] | None = dataclasses.field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d.pop("aligned")
        d.pop("sides")
        return d


def compare(a: Side, b: Side, channels: Sequence[str] | None = None) -> Comparison:
    """Compare two loaded selections (see the module docstring)."""
    graph = check_graphs(a, b)
    al = align(a, b, channels)
    return Comparison(
        a=a.label, b=b.label, a_selection={}, b_selection={},
        a_trials=[t.detail.id for t in a.trials], b_trials=[t.detail.id for t in b.trials],
        modes=sorted(graph),
        anchors=[{"src": k[0], "dst": k[1], "occurrence": k[2], "ref_t_s": r}
                 for k, r in zip(al.anchors, al.ref_times)],
        channels=channel_differences(al, a.label, b.label),
        timing=transition_timing(a, b, al.anchors),
        success=success_rates(a, b),
        predictions=prediction_errors(a, b),
        skipped=al.skipped, aligned=al, sides=(a, b),
    )


def compare_stores(store_a: Store, sel_a: dict[str, str], store_b: Store, sel_b: dict[str, str],
                   channels: Sequence[str] | None = None, labels: tuple[str, str] = ("A", "B"),
                   same_store: bool = False) -> Comparison:
    """Select on each store (they may be the same) and :func:`compare`. ``same_store``: both
    are one database, whose selections must not share a trial (the statistics compare two
    independent samples); SelectionError otherwise."""
    a = select(store_a, sel_a, labels[0])
    b = select(store_b, sel_b, labels[1])
    if same_store:
        shared = sorted({t.detail.id for t in a.trials} & {t.detail.id for t in b.trials})
        if shared:
            ids = ", ".join(map(str, shared[:5])) + (", ..." if len(shared) > 5 else "")
            raise SelectionError(f"selections {labels[0]} and {labels[1]} share {len(shared)} "
                                 f"trial(s) ({ids}); compare two disjoint selections")
    res = compare(a, b, channels)
    res.a_selection, res.b_selection = dict(sel_a), dict(sel_b)
    return res


# --------------------------------------------------------------------------- output


def _f(v: Any, fmt: str = "{:+.4g}") -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else fmt.format(v)
    return str(v)


def sections(res: Comparison) -> list[tuple[str, list[str], list[list[str]]]]:
    """The comparison as (title, header, rows) tables, shared by the text and Markdown output."""
    a, b = res.a, res.b
    out = []
    s = res.success
    rows = []
    for lab in (a, b):
        g = s[lab]
        sel = res.a_selection if lab == a else res.b_selection
        rows.append([lab, " ".join(f"{k}={v}" for k, v in sel.items()) or "—", str(g["n"]),
                     str(g["successes"]), str(g["errors"]), _f(g["rate"], "{:.3f}"),
                     f"[{g['lower']:.3f}, {g['upper']:.3f}]"])
    out.append((f"Success (errors excluded from n); Fisher exact p = {s['fisher_p']:.4g}",
                ["side", "selection", "n", "successes", "errors", "rate", "95% Wilson"], rows))
    out.append((f"Transition times [s from trial start]; diff = {a} - {b}, all pairs",
                ["transition", f"n {a}", f"{a} median [IQR]", f"n {b}", f"{b} median [IQR]",
                 "diff median", "diff IQR"],
                [[r["transition"], str(r["n_a"]),
                  f"{_f(r['a_median_s'], '{:.4f}')} [{_f(r['a_q25_s'], '{:.4f}')}, {_f(r['a_q75_s'], '{:.4f}')}]",
                  str(r["n_b"]),
                  f"{_f(r['b_median_s'], '{:.4f}')} [{_f(r['b_q25_s'], '{:.4f}')}, {_f(r['b_q75_s'], '{:.4f}')}]",
                  _f(r["diff_median_s"]), _f(r["diff_iqr_s"], "{:.4g}")] for r in res.timing]))
    out.append((f"Mean-trace differences {a} - {b} per mode (time-warped on the transitions)",
                ["channel", "unit", "mode", "samples", "RMS diff", "max |diff|", f"spread {a}",
                 f"spread {b}"],
                [[r["channel"], r["unit"], r["mode"], str(r["n_samples"]), _f(r["rms_diff"], "{:.4g}"),
                  _f(r["max_abs_diff"], "{:.4g}"), _f(r["spread_a"], "{:.4g}"),
                  _f(r["spread_b"], "{:.4g}")] for r in res.channels]))
    out.append(("Reset-map prediction errors (actual - predicted), median [IQR]",
                ["prediction", "quantity", "unit", f"n {a}", a, f"n {b}", b],
                [[r["prediction"], r["quantity"], r["unit"], str(r["n_a"]),
                  f"{_f(r['a_median'])} [{_f(r['a_q25'])}, {_f(r['a_q75'])}]", str(r["n_b"]),
                  f"{_f(r['b_median'])} [{_f(r['b_q25'])}, {_f(r['b_q75'])}]"]
                 for r in res.predictions]))
    return out


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|")


def to_markdown(res: Comparison) -> str:
    """The comparison as Markdown tables (for a paper's supplement or an issue)."""
    lines = [f"# Compare {res.a} ({len(res.a_trials)} trials) vs {res.b} ({len(res.b_trials)} trials)", ""]
    for title, head, rows in sections(res):
        lines += [f"## {title}", "", "| " + " | ".join(map(_md_cell, head)) + " |",
                  "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(map(_md_cell, r)) + " |" for r in rows]
        lines.append("")
    if res.skipped:
        lines += ["Not traced: " + "; ".join(res.skipped), ""]
    return "\n".join(lines)


def plot_overlay(res: Comparison, out: Any, channels: Sequence[str] | None = None) -> Any:
    """Draw both sides' traces on the reference timeline and write ``out`` (png/pdf/svg by
    suffix): hardware solid, simulation dotted (as in the paper; with one backend on both
    sides, A solid and B dotted); thin lines per trial, thick the mean; grey verticals at the
    anchors. Returns the matplotlib Figure."""
    from pathlib import Path

    from matplotlib.figure import Figure

    al = res.aligned
    assert al is not None and res.sides is not None
    names = [c for c in (channels or PLOT_CHANNELS) if c in al.units] or list(al.units)[:4]
    fig = Figure(figsize=(7.5, 2.0 * len(names) + 0.6), layout="constrained")
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    side_a, side_b = res.sides
    styles = {}
    for side, default, color in ((side_a, "-", "#1f77b4"), (side_b, ":", "#d62728")):
        if side_a.backends != side_b.backends and side.backends == ["hardware"]:
            ls = "-"
        elif side_a.backends != side_b.backends and "hardware" not in side.backends:
            ls = ":"
        else:
            ls = default
        styles[side.label] = (ls, color, "/".join(side.backends))
    for ax, ch in zip(axes, names):
        for lab in (res.a, res.b):
            ls, color, be = styles[lab]
            x = al.series[lab][ch]
            for row in x:
                ax.plot(al.grid, row, ls=ls, color=color, lw=0.6, alpha=0.35)
            ax.plot(al.grid, x.mean(axis=0), ls=ls, color=color, lw=2.0,
                    label=f"{lab} ({be}, n={x.shape[0]})")
        for r in al.ref_times:
            ax.axvline(r, color="0.6", lw=0.8)
        ax.set_ylabel(f"{ch} [{al.units[ch]}]" if al.units[ch] else ch)
    axes[0].legend(loc="best", fontsize="small")
    for k, r in zip(al.anchors, al.ref_times):
        axes[0].annotate(k[1], (r, 1.0), xycoords=("data", "axes fraction"), fontsize="x-small",
                         va="bottom", rotation=45)
    axes[-1].set_xlabel("reference time [s] (warped on the mode transitions)")
    out = Path(out)
    fig.savefig(out, format=out.suffix.lstrip(".").lower() or "png")
    return fig
