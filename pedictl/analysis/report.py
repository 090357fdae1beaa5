"""Success rates per (case, segment, backend, configuration) with 95 % Wilson score intervals.

Which trials are pooled
-----------------------
Only trials of the same experiment: the same case, behavior segment, backend and
configuration -- the trial's configuration hash covers the resolved parameters (``--set``
values), the object's content (``--object-file``), the backend's settings and the trial
settings. Trials of the same case with another object or other overrides are another row,
labelled by what differs (``variant``).

A task (behaviors chained in one world, e.g. ``mount -> dismount``) has a row for the task
as a whole (segment ``task``) and one for each of its behaviors, each judged on its own
segment; a behavior not reached (an earlier one failed) is counted as ``not reached`` and
left out of that behavior's n.

Which trials count
------------------
A harness ERROR (an exception, a lost link to the robot) is not a judgement of the behavior,
so error trials are EXCLUDED from the rate's denominator; their number is shown beside it so
a flaky harness stays visible. TRUNCATED trials (time limit, operator stop) were run and did
not achieve the behavior: they count in the denominator as non-successes. So

    n = successes + failures + truncated,    rate = successes / n.

Each trial is counted once
-------------------------
A trial's identity is its key (case, configuration hash, seed, index). Re-running a case with
the same seed records bit-identical copies of the same trials; counting them would shrink the
interval without adding information (2 real trials shown as n = 4). Only the first saved
trial of each key is counted; the others are reported as ``duplicates``. A trial run live on
the robot is never a duplicate: its same-seed repeat is a new physical trial
(:func:`pedictl.store.reader.repeatable`). Trials of runs that
did not complete (running, abandoned, interrupted, failed) are counted, and named in
``unfinished_runs`` so the reader knows.

The Wilson interval is used instead of the normal approximation because campaigns are small
(5-20 trials) and rates are often near 0 or 1, where the normal interval collapses to a point
or leaves [0, 1].
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import PurePath
from typing import Any, Iterable

from pedictl.records import Outcome
from pedictl.store.reader import ReadQueries

Z_95 = 1.959964  # two-sided 95 % standard normal quantile


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval (lower, upper) for ``successes`` out of ``n`` Bernoulli trials.

    n = 0 gives (0.0, 1.0): no information. Bounds are clamped to [0, 1] against rounding.
    """
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    center = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4 * n * n)) / denom
    lower = 0.0 if successes == 0 else max(0.0, center - half)
    upper = 1.0 if successes == n else min(1.0, center + half)
    return lower, upper


@dataclasses.dataclass
class GroupStats:
    """Outcome counts and success rate of one (case, segment, backend, configuration) group.

    n: judged trials (successes + failures + truncated; errors and not-reached excluded).
    rate: successes / n, or None when n == 0. lower / upper: 95 % Wilson bounds.
    segment: the behavior (or ``task`` for a task as a whole); config_hash: the configuration;
    variant: what it changes from the case's defaults, in words ("-" for nothing).
    """

    case: str
    backend: str
    n: int
    successes: int
    failures: int
    truncated: int
    errors: int
    rate: float | None
    lower: float
    upper: float
    duplicates: int = 0  # trials not counted: an earlier trial had the same key
    unfinished_runs: list[int] = dataclasses.field(default_factory=list)
    segment: str = ""
    config_hash: str | None = None
    variant: str = "-"
    not_reached: int = 0

    @property
    def label(self) -> str:
        """case/segment/backend[/variant], for messages."""
        parts = [self.case] + ([self.segment] if self.segment and self.segment != self.case else [])
        parts.append(self.backend)
        return "/".join(parts + ([self.variant] if self.variant != "-" else []))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def group_stats(case: str, backend: str, counts: dict[Outcome, int], duplicates: int = 0,
                unfinished_runs: list[int] | None = None, **group: Any) -> GroupStats:
    """Build the stats of one group from its per-outcome (distinct) trial counts; ``group``:
    segment, config_hash, variant, not_reached."""
    k = counts.get(Outcome.SUCCESS, 0)
    f = counts.get(Outcome.FAILURE, 0)
    t = counts.get(Outcome.TRUNCATED, 0)
    e = counts.get(Outcome.ERROR, 0)
    n = k + f + t
    lower, upper = wilson_interval(k, n)
    return GroupStats(case, backend, n, k, f, t, e, k / n if n else None, lower, upper,
                      duplicates, list(unfinished_runs or []), **group)


def variant_labels(runs: Iterable[Any]) -> dict[str, str]:
    """Configuration hash -> what that configuration changes, in words: the ``--set`` values
    and the object (a file by name and content hash), from the runs' recorded cells."""
    out: dict[str, str] = {}
    for r in runs:
        cfg = r.config or {}
        cells = cfg.get("cells") or []
        if not cells:  # a run recorded before campaigns had cells
            ov = cfg.get("overrides") or {}
            out.setdefault(r.config_hash, ",".join(f"{k}={v}" for k, v in sorted(ov.items())) or "-")
            continue
        for c in cells:
            parts = [f"{k}={v}" for k, v in sorted((c.get("overrides_text") or c.get("overrides") or {}).items())]
            obj = c.get("object") or {}
            src = str(obj.get("source") or "")
            if "/" in src or src.endswith(".toml"):  # a user's file: its name and content
                parts.append(f"object={PurePath(src).name}@{str(obj.get('sha256', ''))[:8]}")
            h = c.get("trial_config_hash")
            if h:
                out.setdefault(h, ",".join(parts) or "-")
    return out


def success_table(
    store: ReadQueries, case: str | None = None, backend: str | None = None, run_id: int | None = None
) -> list[GroupStats]:
    """Success statistics per (case, segment, backend, configuration) over the trials matching
    the filters, each trial key counted once (module docstring). Two configurations that read
    alike (e.g. another version of the backend) are told apart by their hash's head."""
    labels = variant_labels(store.list_runs())
    groups = [group_stats(u.case, u.backend, u.counts, u.duplicates, u.unfinished_runs,
                          segment=u.segment, config_hash=u.config_hash,
                          variant=labels.get(u.config_hash or "", "-"), not_reached=u.not_reached)
              for u in store.count_unique(case=case, backend=backend, run_id=run_id)]
    hashes: dict[tuple[str, str, str], set[str | None]] = {}
    for g in groups:
        hashes.setdefault((g.case, g.backend, g.variant), set()).add(g.config_hash)
    for g in groups:
        if len(hashes[(g.case, g.backend, g.variant)]) > 1:
            g.variant = f"{g.variant} #{(g.config_hash or '?')[:8]}"
    return groups


def below_threshold(groups: list[GroupStats], min_success: float) -> list[GroupStats]:
    """Groups failing a ``min_success`` gate: rate < min_success, or nothing judged (n == 0)."""
    return [g for g in groups if g.rate is None or g.rate < min_success]
