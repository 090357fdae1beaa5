"""Success-rate grouping and Wilson intervals."""

from __future__ import annotations

from pathlib import Path

import pytest

from factories import fill_store
from pedictl.records import Outcome
from pedictl.analysis.report import (
    GroupStats,
    below_threshold,
    group_stats,
    success_table,
    wilson_interval,
)
from pedictl.store.writer import Store


@pytest.mark.parametrize(
    ("k", "n", "lower", "upper"),
    [
        (5, 5, 0.5655, 1.0),
        (0, 5, 0.0, 0.4345),
        (4, 5, 0.3755, 0.9638),
        (1, 2, 0.0945, 0.9055),
        (50, 100, 0.4038, 0.5962),
        (1, 10, 0.0179, 0.4042),
        (0, 0, 0.0, 1.0),  # nothing judged: no information
    ],
)
def test_wilson_known_values(k: int, n: int, lower: float, upper: float) -> None:
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(lower, abs=5e-4)
    assert hi == pytest.approx(upper, abs=5e-4)
    assert 0.0 <= lo <= hi <= 1.0


def test_wilson_is_symmetric_and_rejects_nonsense() -> None:
    lo, hi = wilson_interval(3, 11)
    lo2, hi2 = wilson_interval(8, 11)
    assert (lo, hi) == pytest.approx((1 - hi2, 1 - lo2))
    with pytest.raises(ValueError):
        wilson_interval(6, 5)
    with pytest.raises(ValueError):
        wilson_interval(-1, 5)


def test_group_stats_excludes_errors_counts_truncated() -> None:
    g = group_stats("c", "b", {Outcome.SUCCESS: 3, Outcome.FAILURE: 1,
                               Outcome.TRUNCATED: 1, Outcome.ERROR: 4})
    assert (g.n, g.successes, g.failures, g.truncated, g.errors) == (5, 3, 1, 1, 4)
    assert g.rate == pytest.approx(0.6)
    assert (g.lower, g.upper) == pytest.approx(wilson_interval(3, 5))
    only_errors = group_stats("c", "b", {Outcome.ERROR: 2})
    assert only_errors.n == 0 and only_errors.rate is None
    assert (only_errors.lower, only_errors.upper) == (0.0, 1.0)


def test_success_table_groups_and_filters(tmp_path: Path) -> None:
    with Store.open(tmp_path / "t.db") as store:
        ids = fill_store(store, n_ticks=10)
        table = success_table(store)
        assert [(g.case, g.backend) for g in table] == [
            ("hop-level", "hardware"), ("hop-level", "pybullet"), ("mount-stool", "pybullet")]
        by = {(g.case, g.backend): g for g in table}
        hop = by["hop-level", "pybullet"]
        assert (hop.n, hop.successes, hop.failures, hop.rate) == (5, 4, 1, 0.8)
        assert (hop.lower, hop.upper) == pytest.approx((0.3755, 0.9638), abs=5e-4)
        mount = by["mount-stool", "pybullet"]
        assert (mount.n, mount.successes, mount.truncated, mount.errors, mount.rate) == (
            2, 1, 1, 1, 0.5)
        assert by["hop-level", "hardware"].rate == 0.0

        assert [g.backend for g in success_table(store, case="hop-level")] == [
            "hardware", "pybullet"]
        assert [g.case for g in success_table(store, backend="pybullet")] == [
            "hop-level", "mount-stool"]
        (only,) = success_table(store, run_id=ids["run_ids"][1])
        assert only.case == "mount-stool"
        assert success_table(store, case="nothing") == []


def test_below_threshold() -> None:
    def g(rate: float | None, n: int) -> GroupStats:
        return GroupStats("c", "b", n, 0, 0, 0, 0, rate, 0.0, 1.0)

    groups = [g(0.8, 5), g(0.5, 2), g(None, 0)]
    assert below_threshold(groups, 0.8) == groups[1:]  # 0.8 passes a 0.8 gate
    assert below_threshold(groups, 0.0) == groups[2:]  # nothing judged never passes
