"""Success rates per (case, backend) with 95 % Wilson score intervals.

Which trials count
------------------
A harness ERROR (an exception, a lost link to the robot) is not a judgement of the behavior,
so error trials are EXCLUDED from the rate's denominator; their number is shown beside it so
a flaky harness stays visible. TRUNCATED trials (time limit, operator stop) were run and did
not achieve the behavior: they count in the denominator as non-successes. So

    n = successes + failures + truncated,    rate = successes / n.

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

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def group_stats(case: str, backend: str, counts: dict[Outcome, int]) -> GroupStats:
    """Build the stats of one group from its per-outcome trial counts."""
    k = counts.get(Outcome.SUCCESS, 0)
    f = counts.get(Outcome.FAILURE, 0)
    t = counts.get(Outcome.TRUNCATED, 0)
    e = counts.get(Outcome.ERROR, 0)
    n = k + f + t
    lower, upper = wilson_interval(k, n)
    return GroupStats(case, backend, n, k, f, t, e, k / n if n else None, lower, upper)


def success_table(
    store: Store, case: str | None = None, backend: str | None = None, run_id: int | None = None
) -> list[GroupStats]:
    """Success statistics per (case, backend) over the trials matching the filters, sorted by
    case then backend. Error trials are counted but excluded from the rate (module docstring).
    """
    groups: dict[tuple[str, str], dict[Outcome, int]] = {}
    for oc in store.count_outcomes(case=case, backend=backend, run_id=run_id):
        groups.setdefault((oc.case, oc.backend), {})[oc.outcome] = oc.count
    return [group_stats(c, b, counts) for (c, b), counts in sorted(groups.items())]


def below_threshold(groups: list[GroupStats], min_success: float) -> list[GroupStats]:
    """Groups failing a ``min_success`` gate: rate < min_success, or nothing judged (n == 0)."""
    return [g for g in groups if g.rate is None or g.rate < min_success]
