"""The rows of ``pedictl report --format table|json|csv|md``: success and key metrics per
group of trials (the options and the gate are in :mod:`pedictl.cli.report_formats`).

A row is one group: by default (case, behavior segment, backend, configuration) — trials run
with different objects or ``--set`` values are never pooled (the ``overrides`` key is the
configuration, labelled by what it changes). Each trial key is counted once. ``--by`` picks other keys
(case, segment, backend, overrides, run). Each row has n (judged trials: errors excluded, as
in :mod:`pedictl.analysis.report`), successes, the rate with its 95 % Wilson interval, and the median
of each key metric over the group's trials that recorded it (units in the metric's name):

- guard (5) and lift-off errors ``takeoff_err_*``, ``liftoff_err_*`` (target - actual);
- reset-map prediction errors ``touchdown_*_pred_err*`` (actual - predicted);
- ``apex_rise_frac_of_target``, ``object_shift_max_m``;
- saturation: ``peak_torque_frac`` and ``qp_clipped_frac`` (QP ticks whose force was
  clipped, of the ticks the QP ran), and any metric whose name holds ``saturation``.

The behavior segment is the behavior a trial ran; a task (behaviors chained in one world) has
a row for the task as a whole (``task``) and one per behavior, whose medians are of that
behavior's own metrics (stored with its name as prefix). A behavior not reached (an earlier one
failed) is left out of its row's n.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from collections.abc import Callable, Sequence
from typing import Any

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported when a report is made: building the CLI imports no SQLAlchemy, numpy
    from pedictl.store.reader import ReadQueries

FORMATS = ("table", "json", "csv", "md")
GROUP_KEYS = ("case", "segment", "backend", "overrides", "run")
DEFAULT_BY = ("case", "segment", "backend", "overrides")
KEY_METRICS = (
    "takeoff_err_phi_rad", "takeoff_err_xd_mps", "takeoff_err_zd_mps",
    "liftoff_err_phi_rad", "liftoff_err_xd_mps", "liftoff_err_zd_mps",
    "touchdown_rear_pred_err_m", "touchdown_front_pred_err_m", "touchdown_t_pred_err_s",
    "touchdown_rear_pred_err_liftoff_m", "touchdown_front_pred_err_liftoff_m",
    "apex_rise_frac_of_target", "object_shift_max_m", "peak_torque_frac", "qp_clipped_frac",
)
_NEEDED = KEY_METRICS + ("qp_clipped_ticks", "qp_ticks")


@dataclasses.dataclass
class ReportRow:
    """One group's counts, rate (None if nothing judged) with Wilson bounds, and medians."""

    group: dict[str, str]
    n: int
    successes: int
    failures: int
    truncated: int
    errors: int
    rate: float | None
    lower: float
    upper: float
    medians: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def report_rows(store: "ReadQueries", case: str | None = None, backend: str | None = None,
                run_id: int | None = None, by: Sequence[str] = DEFAULT_BY) -> list[ReportRow]:
    """The report's rows, sorted by their group keys."""
    from pedictl.records import Outcome
    from pedictl.analysis.report import group_stats

    bad = [k for k in by if k not in GROUP_KEYS]
    if bad or not by:
        raise ValueError(f"--by takes {', '.join(GROUP_KEYS)}; got {', '.join(bad) or 'nothing'}")
    from pedictl.analysis.report import variant_labels
    from pedictl.store.reader import trial_groups

    runs = store.list_runs()
    labels = variant_labels(runs)
    segs = store.segment_outcomes(case=case, backend=backend, run_id=run_id)
    names = sorted({n for ss in segs.values() if len(ss) > 1 for n, _ in ss})
    needed = list(_NEEDED) + [f"{n}.{m}" for n in names for m in _NEEDED]
    trials = store.list_trials(case=case, backend=backend, run_id=run_id, metrics=needed)
    hashes: dict[str, set[str | None]] = {}
    for t in trials:
        hashes.setdefault(labels.get(t.config_hash or "", "-"), set()).add(t.config_hash)

    def variant(h: str | None) -> str:
        label = labels.get(h or "", "-")
        return f"{label} #{(h or '?')[:8]}" if len(hashes[label]) > 1 else label

    groups: dict[tuple[str, ...], list[Any]] = {}
    seen: set[tuple[Any, ...]] = set()
    for t in trials:
        if (t.case, t.backend, t.config_hash, t.seed, t.idx) in seen:
            continue  # the same trial key again: counted once
        seen.add((t.case, t.backend, t.config_hash, t.seed, t.idx))
        own = segs.get(t.id, [])
        for seg, outcome in trial_groups(t.case, t.outcome.value, own):
            prefix = f"{seg}." if len(own) > 1 and seg != "task" else ""
            m = {k[len(prefix):]: v for k, v in t.metrics.items() if k.startswith(prefix)} if prefix else t.metrics
            values = {"case": t.case, "segment": seg, "backend": t.backend,
                      "overrides": variant(t.config_hash), "run": str(t.run_id)}
            groups.setdefault(tuple(values[k] for k in by), []).append((outcome, m))
    rows = []
    for key, ts in sorted(groups.items()):
        # The counting rule (errors out of n) and the interval are report.group_stats's.
        g = group_stats("", "", {o: sum(oc == o.value for oc, _ in ts) for o in Outcome})
        med: dict[str, float] = {}
        names = list(KEY_METRICS) + sorted({m for _, ms in ts for m in ms if "saturation" in m})
        for name in names:
            vals = []
            for _, ms in ts:
                m = dict(ms)
                if name == "qp_clipped_frac" and m.get("qp_ticks"):
                    m[name] = m.get("qp_clipped_ticks", math.nan) / m["qp_ticks"]
                v = m.get(name)
                if v is not None and math.isfinite(v):
                    vals.append(v)
            if vals:
                vals.sort()
                mid = len(vals) // 2
                med[name] = vals[mid] if len(vals) % 2 else 0.5 * (vals[mid - 1] + vals[mid])
        rows.append(ReportRow(dict(zip(by, key)), g.n, g.successes, g.failures, g.truncated, g.errors,
                              g.rate, g.lower, g.upper, med))
    return rows


def _columns(rows: Sequence[ReportRow]) -> list[str]:
    seen = [m for m in list(KEY_METRICS) + sorted({m for r in rows for m in r.medians})
            if any(m in r.medians for r in rows)]
    return list(dict.fromkeys(seen))


def _cells(rows: Sequence[ReportRow], fmt_num: Callable[[float | None], str]) -> tuple[list[str], list[list[str]]]:
    by = list(rows[0].group) if rows else list(DEFAULT_BY)
    metrics = _columns(rows)
    head = by + ["n", "successes", "errors", "rate", "ci95_low", "ci95_high"] + [f"median {m}" for m in metrics]
    body = [[r.group[k] for k in by] + [str(r.n), str(r.successes), str(r.errors), fmt_num(r.rate),
                                        fmt_num(r.lower), fmt_num(r.upper)]
            + [fmt_num(r.medians.get(m)) for m in metrics] for r in rows]
    return head, body


def format_rows(rows: Sequence[ReportRow], fmt: str) -> str:
    """The rows as ``table`` (aligned text), ``json``, ``csv`` (exact numbers) or ``md``."""
    if fmt == "json":
        def clean(v: Any) -> Any:
            if isinstance(v, float) and not math.isfinite(v):
                return None
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            return v
        return json.dumps([clean(r.to_dict()) for r in rows], indent=2, allow_nan=False)
    if fmt == "csv":
        head, body = _cells(rows, lambda v: "" if v is None else repr(float(v)))
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(head)
        w.writerows(body)
        return buf.getvalue().rstrip("\n")
    head, body = _cells(rows, lambda v: "—" if v is None else f"{v:.4g}")
    if fmt == "md":
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        return "\n".join(lines + ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in body])
    if fmt == "table":
        widths = [max(len(h), *(len(r[i]) for r in body)) if body else len(h) for i, h in enumerate(head)]
        out = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
        out += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in body]
        return "\n".join(out)
    raise ValueError(f"unknown format {fmt!r}; formats: {', '.join(FORMATS)}")
