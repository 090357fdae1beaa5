"""The rows of ``pedictl report --format table|json|csv|md|html``: success and key metrics per
group of trials (the options and the gate are in :mod:`pedictl.cli.report_formats`; the html
page is :mod:`pedictl.analysis.results_page`).

A row is one group: by default (case, behavior segment, backend, configuration) — trials run
with different objects or ``--set`` values are never pooled (the ``overrides`` key is the
configuration, labelled by what it changes). Each trial key is counted once. ``--by`` picks other keys
(case, segment, backend, overrides, run). Each row has n (judged trials: errors excluded, as
in :mod:`pedictl.analysis.report`), successes, the rate with its 95 % Wilson interval, and the median
of each key metric over the group's trials that recorded it (units in the metric's name), and the
runs (with their seeds) its trials come from:

- guard (5) and lift-off errors ``takeoff_err_*``, ``liftoff_err_*`` (target - actual);
- reset-map prediction errors ``touchdown_*_pred_err*`` (actual - predicted);
- ``apex_rise_frac_of_target``, ``object_shift_max_m``;
- saturation: ``peak_torque_frac`` and ``qp_clipped_frac`` (QP ticks whose force was
  clipped, of the ticks the QP ran), and any metric whose name holds ``saturation``.

The behavior segment is the behavior a trial ran; a task (behaviors chained in one world) has
a row for the task as a whole (``task``) and one per behavior, whose medians are of that
behavior's own metrics (stored with its name as prefix). A behavior not reached (an earlier one
failed) is left out of its row's n.

``md`` is a whole document (:func:`markdown_document`): a header naming the database, the command
that wrote the document and each run's command, seed, dates and git commit, then the rate table
and the medians. It holds nothing that is not in the database (no "generated at" time), so the
same database always gives the same bytes.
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

FORMATS = ("table", "json", "csv", "md", "html")
TEXT_FORMATS = ("table", "json", "csv", "md")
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
    runs: list[int] = dataclasses.field(default_factory=list)  # ids of the runs its trials are of
    seeds: list[int] = dataclasses.field(default_factory=list)  # those runs' seeds, in run order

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
    seeds = {r.id: r.seed for r in runs}
    segs = store.segment_outcomes(case=case, backend=backend, run_id=run_id)
    names = sorted({n for ss in segs.values() if len(ss) > 1 for n, _ in ss})
    needed = list(_NEEDED) + [f"{n}.{m}" for n in names for m in _NEEDED]
    trials = store.list_trials(case=case, backend=backend, run_id=run_id, metrics=needed)
    # A case's configurations that read alike are told apart by their hash's head; two cases
    # each on its defaults ("-": their configurations differ by the case) are not.
    hashes: dict[tuple[str, str], set[str | None]] = {}
    for t in trials:
        hashes.setdefault((t.case, labels.get(t.config_hash or "", "-")), set()).add(t.config_hash)

    def variant(case: str, h: str | None) -> str:
        label = labels.get(h or "", "-")
        return f"{label} #{(h or '?')[:8]}" if len(hashes[(case, label)]) > 1 else label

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
                      "overrides": variant(t.case, t.config_hash), "run": str(t.run_id)}
            groups.setdefault(tuple(values[k] for k in by), []).append((outcome, m, t.run_id))
    rows = []
    for key, ts in sorted(groups.items()):
        # The counting rule (errors out of n) and the interval are report.group_stats's.
        g = group_stats("", "", {o: sum(oc == o.value for oc, _, _ in ts) for o in Outcome})
        med: dict[str, float] = {}
        names = list(KEY_METRICS) + sorted({m for _, ms, _ in ts for m in ms if "saturation" in m})
        for name in names:
            vals = []
            for _, ms, _ in ts:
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
        run_ids = sorted({r for _, _, r in ts})
        rows.append(ReportRow(dict(zip(by, key)), g.n, g.successes, g.failures, g.truncated, g.errors,
                              g.rate, g.lower, g.upper, med, run_ids,
                              [seeds[r] for r in run_ids if r in seeds]))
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
        return md_table(head, body)
    if fmt == "table":
        widths = [max(len(h), *(len(r[i]) for r in body)) if body else len(h) for i, h in enumerate(head)]
        out = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
        out += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in body]
        return "\n".join(out)
    raise ValueError(f"unknown format {fmt!r}; formats: {', '.join(TEXT_FORMATS)}")


# --------------------------------------------------------------------------- the results document


def md_table(head: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    """A Markdown table (pipes in cells escaped)."""
    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"
    return "\n".join([line(head), "|" + "---|" * len(head)] + [line(r) for r in body])


def utc(unix_s: float | None) -> str:
    """A recorded time [unix s] as UTC, to the minute ("—" if unknown): the same text on any
    machine and in any time zone."""
    import datetime as dt

    if unix_s is None or not math.isfinite(unix_s):
        return "—"
    return dt.datetime.fromtimestamp(unix_s, tz=dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


def runs_of(rows: Sequence[ReportRow], runs: Sequence["RunSummary"]) -> list["RunSummary"]:
    """The runs the rows' trials come from, in id order."""
    used = {r for row in rows for r in row.runs}
    return sorted((r for r in runs if r.id in used), key=lambda r: r.id)


def run_cells(runs: Sequence["RunSummary"]) -> tuple[list[str], list[list[str]]]:
    """The provenance table: one line per run (its command, seed, git commit, dates, status)."""
    head = ["run", "command", "seed", "git commit", "started", "ended", "status", "trials saved"]
    body = [[str(r.id), r.command, str(r.seed), r.git_commit or "—", utc(r.started_at),
             utc(r.ended_at), r.shown_status or r.status.value, f"{r.n_saved}/{r.n_trials}"]
            for r in runs]
    return head, body


def _seeds(row: ReportRow) -> str:
    return ", ".join(f"run {r} (seed {s})" for r, s in zip(row.runs, row.seeds))


def rate_cells(rows: Sequence[ReportRow]) -> tuple[list[str], list[list[str]]]:
    """The rate table: per group n, successes, failures, truncated, errors, rate, its 95 %
    Wilson interval and the runs (seeds) the trials come from."""
    by = list(rows[0].group) if rows else list(DEFAULT_BY)
    head = by + ["n", "successes", "failures", "truncated", "errors", "rate", "95 % Wilson interval",
                 "from"]
    body = [[r.group[k] for k in by] + [str(r.n), str(r.successes), str(r.failures), str(r.truncated),
                                        str(r.errors), "—" if r.rate is None else f"{r.rate:.3f}",
                                        "—" if r.rate is None else f"[{r.lower:.3f}, {r.upper:.3f}]",
                                        _seeds(r)] for r in rows]
    return head, body


def median_cells(rows: Sequence[ReportRow]) -> tuple[list[str], list[list[str]]] | None:
    """The key-metric medians per group (None when no row has any)."""
    metrics = _columns(rows)
    if not metrics:
        return None
    by = list(rows[0].group)
    head = by + metrics
    body = [[r.group[k] for k in by] + ["—" if r.medians.get(m) is None else f"{r.medians[m]:.4g}"
                                        for m in metrics] for r in rows]
    return head, body


#: What the rate table counts, said once under it (the md document and the html page).
COUNTING_NOTE = (
    "n counts judged trials: harness errors are left out of it (and of the rate), truncated "
    "trials count as not successful; each trial key (case, configuration, seed, index) is "
    "counted once; different configurations are never pooled. A trial of a run with seed S "
    "and index i was seeded with SeedSequence([S, i]).")


def markdown_document(rows: Sequence[ReportRow], runs: Sequence["RunSummary"], db: str,
                      command: str) -> str:
    """``pedictl report --format md``: a header (the database, the command that wrote this,
    the runs with their commands, seeds, dates and git commits), the rate table and the
    key-metric medians. Deterministic: the same database and command give the same text."""
    used = runs_of(rows, runs)
    out = ["# Measured results", "",
           f"Generated from the trial database `{db}` by `{command}`; do not edit by hand, "
           "regenerate it (docs/database-and-campaigns.md, \"Results pages\").", ""]
    if used:
        out += ["## Runs", "", md_table(*run_cells(used)), ""]
    out += ["## Success rates", ""]
    if rows:
        out += [md_table(*rate_cells(rows)), "", COUNTING_NOTE, ""]
    else:
        out += ["No trials match.", ""]
    med = median_cells(rows)
    if med is not None:
        out += ["## Key-metric medians", "",
                "Median over each group's trials that recorded the metric (units in its name; "
                "errors are target - actual, prediction errors actual - predicted).", "",
                md_table(*med), ""]
    return "\n".join(out)
