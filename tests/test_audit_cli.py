"""Unclear errors and silently ignored options, each now a one-line refusal (exit 2) naming
what the user typed, or quiet success where nothing is wrong."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

import campaign_fakes
from factories import fill_store, make_run_info, make_trial_record
from pedictl.execution import backends, catalog
from pedictl.cli.main import cli
from pedictl.records import RunStatus
from pedictl.store.writer import Store

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def fake_world(monkeypatch):
    for name, case in campaign_fakes.CASES.items():
        monkeypatch.setitem(catalog.CASES, name, case)
    monkeypatch.setitem(backends.BACKENDS, "fake", lambda **kw: campaign_fakes.InfoBackend())


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def one_line(text: str) -> str:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in text, text
    return lines[0]


@pytest.fixture
def db(tmp_path: Path) -> Path:
    path = tmp_path / "r.db"
    with Store.open(path) as s:
        fill_store(s, n_ticks=50)
    return path


# --------------------------------------------------------------------------- objects


@pytest.mark.parametrize("kind, want", [
    ("syntax", "TOML syntax error"), ("empty", "the file is empty"), ("devnull", "the file is empty"),
])
def test_a_bad_object_file_is_named_as_the_user_gave_it(tmp_path: Path, fake_world, kind, want) -> None:
    path = {"syntax": tmp_path / "bad.toml", "empty": tmp_path / "empty.toml", "devnull": Path("/dev/null")}[kind]
    if kind == "syntax":
        path.write_text("radius_m = \n")
    elif kind == "empty":
        path.write_text("")
    for args in (["--set", f"object={path}"], ["--object-file", str(path)]):
        res = invoke("run", "push-object", "--backend", "fake", "--trials", "1", "--db",
                     str(tmp_path / "t.db"), *args)
        assert res.exit_code == 2, res.output
        line = one_line(res.stderr)
        assert line.startswith(f"Error: {path}: ") and want in line and "pedictl-object" not in line
    assert not (tmp_path / "t.db").exists()


def test_an_empty_object_is_refused_by_name(tmp_path: Path, fake_world) -> None:
    res = invoke("run", "push-object", "--backend", "fake", "--db", str(tmp_path / "t.db"), "--set", "object=")
    assert res.exit_code == 2 and "object: empty" in one_line(res.stderr)


def test_set_object_and_object_file_together_are_refused(tmp_path: Path, fake_world) -> None:
    obj = tmp_path / "o.toml"
    shutil.copy(REPO / "examples" / "objects" / "wide_stool.toml", obj)
    res = invoke("run", "push-object", "--backend", "fake", "--db", str(tmp_path / "t.db"),
                 "--set", "object=stool", "--object-file", str(obj))
    assert res.exit_code == 2 and "--object-file and --set object" in res.stderr
    assert not (tmp_path / "t.db").exists()


# --------------------------------------------------------------------------- campaign files


@pytest.mark.parametrize("text, want, not_want", [
    ('max_time_s = 0.0\n[[cells]]\ncase = "push"\n', "max_time_s = 0.0 must be", "--max-time"),
    ('max_time_s = 1e9\n[[cells]]\ncase = "push"\n', "max_time_s = 1000000000.0 must be", "--max-time"),
    ('trials = "2"\n[[cells]]\ncase = "push"\n', "c.toml: trials = '2' must be an integer", "cells[0]"),
])
def test_campaign_file_errors_name_the_files_keys(tmp_path: Path, fake_world, text, want, not_want) -> None:
    f = tmp_path / "c.toml"
    f.write_text(text)
    res = invoke("run", "--campaign", str(f), "--db", str(tmp_path / "t.db"))
    assert res.exit_code == 2, res.output
    line = one_line(res.stderr)
    assert want in line and not_want not in line


# --------------------------------------------------------------------------- nothing created


@pytest.mark.parametrize("spelling", ["file:zz.db", "sqlite:///file:zz.db", "sqlite:///file:zz.db?uri=true"])
def test_read_commands_never_create_a_file_uri_database(tmp_path: Path, monkeypatch, spelling) -> None:
    monkeypatch.chdir(tmp_path)
    for cmd in (["runs"], ["trials"], ["report"]):
        res = invoke(*cmd, "--db", spelling)
        assert res.exit_code == 3 and "no such database" in one_line(res.stderr)
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- export


def test_export_into_a_closed_pipe_is_quiet(tmp_path: Path) -> None:
    path = tmp_path / "big.db"
    with Store.open(path) as s:
        rid = s.begin_run(make_run_info(n_trials=1))
        s.save_trial(rid, make_trial_record(n_ticks=20_000))  # far more than a pipe's buffer
        s.end_run(rid, RunStatus.COMPLETED, 1.0)
    proc = subprocess.Popen([sys.executable, "-m", "pedictl", "export", "1", "--db", str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.stdout.readline().startswith(b"t [s]")  # `| head -1`
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait() == 0, err
    assert "pipe" not in err.lower() and "Traceback" not in err


@pytest.mark.parametrize("args, want", [
    (["-o", "x.mcap"], "ends in .mcap but the format is csv"),
    (["-o", "x.csv", "--format", "mcap"], "ends in .csv but the format is mcap"),
])
def test_export_refuses_a_suffix_of_the_other_format(db: Path, tmp_path: Path, args, want) -> None:
    res = invoke("export", "1", "--db", str(db), *[str(tmp_path / a) if a.startswith("x.") else a for a in args])
    assert res.exit_code == 2 and want in one_line(res.stderr)
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "x.csv").exists()


# --------------------------------------------------------------------------- plot, report


@pytest.mark.parametrize("window", [("0", "inf"), ("-inf", "0"), ("nan", "1")])
def test_plot_refuses_a_window_that_is_not_finite(db: Path, tmp_path: Path, window) -> None:
    res = invoke("plot", "hop-level", "--db", str(db), "-o", str(tmp_path / "p.png"), "--window", *window)
    assert res.exit_code == 2 and "--window needs finite times" in one_line(res.stderr)
    assert not (tmp_path / "p.png").exists()


@pytest.mark.parametrize("args, want", [
    (["--by", "case"], "--by groups the rows of --format"),
    (["--json", "--format", "csv"], "--json and --format csv"),
    (["--json", "--format", "json"], "--json and --format json"),
])
def test_report_refuses_options_it_would_ignore(db: Path, args, want) -> None:
    res = invoke("report", "--db", str(db), *args)
    assert res.exit_code == 2 and want in one_line(res.stderr)
    assert res.stdout == ""
