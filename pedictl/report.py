"""Success rates per (case, backend) with 95 % Wilson score intervals.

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
trial of each key is counted; the others are reported as ``duplicates``. Trials of runs that
did not complete (running, abandoned, interrupted, failed) are counted, and named in
``unfinished_runs`` so the reader knows.

The Wilson interval is used instead of the normal approximation because campaigns are small
(5-20 trials) and rates are often near 0 or 1, where the normal interval collapses to a point
or leaves [0, 1].
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from pedictl.records import Outcome
from pedictl.store import Store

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
    """Outcome counts and success rate of one (case, backend) group.

    n: judged trials (successes + failures + truncated; errors excluded).
    rate: successes / n, or None when n == 0. lower / upper: 95 % Wilson bounds.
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

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def group_stats(case: str, backend: str, counts: dict[Outcome, int], duplicates: int = 0,
                unfinished_runs: list[int] | None = None) -> GroupStats:
    """Build the stats of one group from its per-outcome (distinct) trial counts."""
    k = counts.get(Outcome.SUCCESS, 0)
    f = counts.get(Outcome.FAILURE, 0)
    t = counts.get(Outcome.TRUNCATED, 0)
    e = counts.get(Outcome.ERROR, 0)
    n = k + f + t
    lower, upper = wilson_interval(k, n)
    return GroupStats(case, backend, n, k, f, t, e, k / n if n else None, lower, upper,
                      duplicates, list(unfinished_runs or []))


def success_table(
    store: Store, case: str | None = None, backend: str | None = None, run_id: int | None = None
) -> list[GroupStats]:
    """Success statistics per (case, backend) over the trials matching the filters, sorted by
    case then backend, each trial key counted once. Error trials are counted but excluded
    from the rate (module docstring)."""
    return [group_stats(u.case, u.backend, u.counts, u.duplicates, u.unfinished_runs)
            for u in store.count_unique(case=case, backend=backend, run_id=run_id)]


def below_threshold(groups: list[GroupStats], min_success: float) -> list[GroupStats]:
    """Groups failing a ``min_success`` gate: rate < min_success, or nothing judged (n == 0)."""
    return [g for g in groups if g.rate is None or g.rate < min_success]
