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
    rates = md.index("## Success rates") + 2
    assert md[rates].startswith("| case | segment | backend | overrides | n | successes |")
    assert md[rates + 2].startswith("| mount-cart | mount | pybullet | - | 5 | 4 | 1 | 0 | 0 | 0.800 | [0.376, 0.964] |")
    assert md[rates + 3].endswith("| run 2 (seed 1) |")
    table = _run("report", "--db", db, "--format", "table").stdout.splitlines()
    assert table[0].split()[:5] == ["case", "segment", "backend", "overrides", "n"] and len(table) == 3
    assert _run("report", "--db", db, "--json").exit_code == 0  # the old output is untouched


def test_md_document_names_its_provenance_and_regenerates_the_same(db, tmp_path):
    out = tmp_path / "results.md"
    res = _run("report", "--db", db, "--format", "md", "-o", str(out))
    assert res.exit_code == 0 and res.stdout == "", res.output
    text = out.read_text()
    assert f"trial database `{db}` by `pedictl report --db {db} --format md -o {out}`" in text
    runs = text.split("## Runs")[1].split("##")[0]
    assert "| 1 | pedictl run mount-cart --trials 5 --seed 0 | 0 | 0123456789abcdef0123456789abcdef01234567 | 2023-11-14 22:13 UTC |" in runs
    assert "## Key-metric medians" in text and "| takeoff_err_zd_mps |" in text
    first = out.read_bytes()
    assert _run("report", "--db", db, "--format", "md", "-o", str(out)).exit_code == 0
    assert out.read_bytes() == first  # nothing in it but the database and the command
    csv_out = tmp_path / "r.csv"
    assert _run("report", "--db", db, "--format", "csv", "-o", str(csv_out)).exit_code == 0
    assert csv_out.read_text() == _run("report", "--db", db, "--format", "csv").stdout


def test_postgres_url_password_is_not_written():
    from pedictl.cli.report_formats import shown_db

    assert shown_db("postgresql+psycopg://me:s3cret@db.lab:5432/trials") == "postgresql+psycopg://me:***@db.lab:5432/trials"
    assert shown_db("postgresql+psycopg://me@db.lab/trials") == "postgresql+psycopg://me@db.lab/trials"
    assert shown_db("results.db") == "results.db"


def _bad_outputs(db, tmp_path):
    a_file = tmp_path / "a_file.txt"
    a_file.write_text("keep me")
    with_db = tmp_path / "with_db"
    with_db.mkdir()
    (with_db / "other.sqlite").write_bytes(open(db, "rb").read())
    a_dir = tmp_path / "a_dir"
    a_dir.mkdir()
    return [
        (["--format", "html"], "give -o DIR"),
        (["-o", str(tmp_path / "x.md")], "add --format"),
        (["--json", "-o", str(tmp_path / "x.json")], "add --format"),
        (["--format", "html", "-o", str(a_file)], "is not a directory"),
        (["--format", "html", "-o", str(with_db)], "holds a database (other.sqlite)"),
        (["--format", "md", "-o", str(a_dir)], "is a directory"),
        (["--format", "md", "-o", db], "database being read"),
        (["--format", "md", "-o", str(with_db / "other.sqlite")], "is an SQLite database"),
    ]


def test_bad_outputs_are_one_line_exit_2_and_write_nothing(db, tmp_path):
    import hashlib
    import os

    db_sum = hashlib.sha256(open(db, "rb").read()).hexdigest()
    for args, words in _bad_outputs(db, tmp_path):
        before = sorted((p, p.stat().st_size) for p in tmp_path.rglob("*"))
        res = _run("report", "--db", db, *args)
        assert res.exit_code == 2, (args, res.output)
        assert words in res.stderr and len(res.stderr.strip().splitlines()) == 1, (args, res.stderr)
        assert sorted((p, p.stat().st_size) for p in tmp_path.rglob("*")) == before, args
    assert (tmp_path / "a_file.txt").read_text() == "keep me"
    assert hashlib.sha256(open(db, "rb").read()).hexdigest() == db_sum
    assert not os.path.exists(tmp_path / "x.md")


def test_cases_on_their_defaults_read_as_defaults(tmp_path):
    """Two cases' default configurations hash apart (the case is in them): both read "-"."""
    path = tmp_path / "two.db"
    with Store.open(path) as store:
        for k, case in enumerate(["hop-level", "hop-pitch"]):
            info = make_run_info(case, "pybullet", seed=k, n_trials=1)
            rid = store.begin_run(info)
            store.save_trial(rid, make_trial_record(case, "pybullet", index=0))
            store.end_run(rid, RunStatus.COMPLETED, 1.0)
    rows = json.loads(_run("report", "--db", str(path), "--format", "json").stdout)
    assert [(r["group"]["case"], r["group"]["overrides"]) for r in rows] == [("hop-level", "-"), ("hop-pitch", "-")]
