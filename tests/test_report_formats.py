"""``pedictl report --format table|json|csv|md``: groups never pool different overrides,
Wilson bounds and metric medians per row, ``--by``, and ``--min-success`` on every format."""

from __future__ import annotations

import csv
import io
import json

import pytest
from click.testing import CliRunner

from factories import make_run_info, make_trial_record
from pedictl.cli.main import cli
from pedictl.records import Outcome, RunStatus
from pedictl.store.writer import Store


def _run(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    """mount-cart: 4/5 with the built-in cart, 1/5 with an --object-file cart (same case)."""
    path = tmp_path_factory.mktemp("rf") / "t.db"
    with Store.open(path) as store:
        for k, (overrides, wins) in enumerate([({}, 4), ({"object": "deep_cart.toml"}, 1)]):
            info = make_run_info("mount-cart", "pybullet", seed=k, n_trials=5)
            info.config = {**info.config, "overrides": overrides}
            rid = store.begin_run(info)
            for i in range(5):
                rec = make_trial_record("mount-cart", "pybullet", index=i,
                                        outcome=Outcome.SUCCESS if i < wins else Outcome.FAILURE)
                rec.params = {**rec.params, "behavior": "mount"}
                rec.metrics = {"takeoff_err_zd_mps": 0.01 * (i + 1) + k, "qp_ticks": 100.0,
                               "qp_clipped_ticks": 10.0 * i}
                store.save_trial(rid, rec)
            store.end_run(rid, RunStatus.COMPLETED, 1.0)
    return str(path)


def test_runs_with_different_overrides_are_separate_rows(db):
    res = _run("report", "--db", db, "--format", "json")
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert [(r["group"]["overrides"], r["n"], r["successes"]) for r in rows] == [
        ("-", 5, 4), ("object=deep_cart.toml", 5, 1)]
    assert rows[0]["group"]["segment"] == "mount"
    assert rows[0]["lower"] == pytest.approx(0.3755, abs=1e-3) and rows[0]["upper"] == pytest.approx(0.9638, abs=1e-3)
    assert rows[0]["medians"]["takeoff_err_zd_mps"] == pytest.approx(0.03)
    assert rows[1]["medians"]["takeoff_err_zd_mps"] == pytest.approx(1.03)
    assert rows[0]["medians"]["qp_clipped_frac"] == pytest.approx(0.2)


def test_by_pools_what_it_is_asked_to(db):
    res = _run("report", "--db", db, "--format", "csv", "--by", "case", "--by", "backend")
    (row,) = list(csv.DictReader(io.StringIO(res.stdout)))
    assert (row["case"], row["n"], row["successes"], float(row["rate"])) == ("mount-cart", "10", "5", 0.5)


@pytest.mark.parametrize("fmt", ["table", "json", "csv", "md"])
def test_min_success_gates_every_format(db, fmt):
    ok = _run("report", "--db", db, "--format", fmt, "--min-success", "0.2")
    assert ok.exit_code == 0, ok.output
    bad = _run("report", "--db", db, "--format", fmt, "--min-success", "0.5")
    assert bad.exit_code == 1
    assert "object=deep_cart.toml 0.200 (1/5)" in bad.stderr and "- 0.800" not in bad.stderr


def test_markdown_and_table_show_the_rows(db):
    md = _run("report", "--db", db, "--format", "md").stdout.splitlines()
    assert md[0].startswith("| case | segment | backend | overrides | n |") and len(md) == 4
    table = _run("report", "--db", db, "--format", "table").stdout.splitlines()
    assert table[0].split()[:5] == ["case", "segment", "backend", "overrides", "n"] and len(table) == 3
    assert _run("report", "--db", db, "--json").exit_code == 0  # the old output is untouched
