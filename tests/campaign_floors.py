"""Floors for the randomized campaign tests: what a test of N trials must reach, from the rate
measured on fresh seeds, never from the count one seed happened to give.

``FRESH`` holds, per case, the successes and trials of ``pedictl run CASE --trials 60
--randomize`` on run seeds 1001 and 1002 (seeds no test or tuning used), measured on
2026-12-22 at commit c7ff856 (the behaviors' code as it is; later commits only moved code or
added records, checked bit-identical); the dismounts' on run seeds 1300 and 1301 at commit
d634fb1, where the dismount last changed (docs/experiments/dismount-robustness.md). A test of N trials asserts at least
``floor(N * lower)``, ``lower`` the 95 % Wilson lower bound of that rate: a trial flipped by a
last-bit difference between machines stays above it, a real regression of the case does not.
"""

from __future__ import annotations

import math

from pedictl.analysis.report import wilson_interval

#: case -> (successes, trials) with --randomize over two fresh run seeds (60 trials each).
FRESH: dict[str, tuple[int, int]] = {
    "mount-stool-level": (50 + 54, 120),
    "mount-stool-pitch": (58 + 57, 120),
    "mount-cart": (56 + 57, 120),
    # The dismounts: run seeds 1300 and 1301, commit d634fb1; the cart tasks with their mount's DSG
    # margin: run seeds 1591 and 1620 (docs/experiments/mount-lab-noise.md).
    "dismount-stool": (51 + 51, 120),
    "dismount-low-cart": (59 + 58, 120),
    "dismount-high-cart": (59 + 56, 120),
    "leap-low-box": (59 + 60, 120),
    "leap-high-box": (56 + 54, 120),
    # The rearrangement tasks: 20 trials on run seed 1003 (no tuning used it), commit e008482,
    # docs/experiments/rearrange.md; fewer trials than the others, so a lower floor.
    "rearrange-stool": (16, 20),
    "rearrange-low-cart": (19, 20),
}


def floor_for(case: str, n_trials: int) -> int:
    """The least number of successes a randomized campaign test of ``n_trials`` trials of
    ``case`` must reach: ``floor(n_trials * Wilson lower bound)`` of the fresh-seed rate."""
    k, n = FRESH[case]
    return math.floor(n_trials * wilson_interval(k, n)[0])
