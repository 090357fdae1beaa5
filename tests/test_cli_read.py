"""The read commands through click's CliRunner, on a database filled through the library."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import click
import numpy as np
import pytest
from click.testing import CliRunner, Result

from factories import CAMPAIGNS, fill_store
from pedictl.cli.read import COMMANDS, register
from pedictl.store.writer import Store


@click.group()
def cli() -> None:
    """Stand-in for the main group of pedictl/cli/main.py."""


register(cli)


@pytest.fixture(scope="module")
def filled(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    db = tmp_path_factory.mktemp("cli") / "trials.db"
    with Store.open(db) as store:
        ids = fill_store(store, n_ticks=200)
    return {"db": str(db), **ids}


def run(*args: str) -> Result:
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def one_line_error(result: Result) -> str:
    err = result.stderr.strip()
    assert err.startswith("Error: ") and "\n" not in err, result.stderr
    assert "Traceback" not in result.output
    return err


def test_commands_are_plain_click_commands() -> None:
    assert [c.name for c in COMMANDS] == ["trials", "show", "report", "export", "runs"]


# --------------------------------------------------------------------------- trials


def test_trials_filters(filled: dict[str, Any]) -> None:
    db = filled["db"]
    r = run("trials", "--json", "--db", db)
    assert r.exit_code == 0
    rows = json.loads(r.stdout)
    assert len(rows) == sum(len(o) for _, _, o in CAMPAIGNS)
    assert set(rows[0]) >= {"id", "run_id", "case", "backend", "idx", "seed", "outcome",
                            "reason", "duration_s"}

    def ids(*args: str) -> list[int]:
        res = run("trials", "--json", "--db", db, *args)
        assert res.exit_code == 0, res.output
        return [row["id"] for row in json.loads(res.stdout)]

    hop_py = filled["trial_ids"]["hop-level", "pybullet"]
    hop_hw = filled["trial_ids"]["hop-level", "hardware"]
    mount = filled["trial_ids"]["mount-stool", "pybullet"]
    assert ids("--case", "hop-level") == hop_py + hop_hw
    assert ids("--case", "hop-level", "--backend", "hardware") == hop_hw
    assert ids("--outcome", "failure") == [hop_py[2], *hop_hw]
    assert ids("--outcome", "error") == [mount[2]]
    assert ids("--run", str(filled["run_ids"][1])) == mount
    assert ids("--limit", "2") == hop_hw
    assert ids("--case", "nothing") == []

    res = run("trials", "--json", "--db", db, "--metric", "peak_torque_frac", "--limit", "1")
    assert json.loads(res.stdout)[0]["metrics"] == {"peak_torque_frac": 0.83}


def test_trials_table(filled: dict[str, Any]) -> None:
    r = run("trials", "--db", filled["db"], "--outcome", "truncated", "--metric", "tick_p50_us")
    assert r.exit_code == 0
    assert "mount-stool" in r.stdout and "truncated" in r.stdout and "hop-level" not in r.stdout
    assert "wall [s]" in r.stdout and "212.5" in r.stdout  # "[s]" is not eaten as markup
    assert "No trials match" in run("trials", "--db", filled["db"], "--case", "x").stdout


def test_trials_bad_outcome_is_a_usage_error(filled: dict[str, Any]) -> None:
    r = run("trials", "--db", filled["db"], "--outcome", "great")
    assert r.exit_code == 2 and "--outcome" in r.stderr


# --------------------------------------------------------------------------- show


def test_show_json(filled: dict[str, Any]) -> None:
    tid = filled["trial_ids"]["hop-level", "pybullet"][2]  # the failure
    r = run("show", str(tid), "--json", "--db", filled["db"])
    assert r.exit_code == 0
    d = json.loads(r.stdout)
    assert (d["id"], d["case"], d["backend"], d["idx"], d["outcome"]) == (
        tid, "hop-level", "pybullet", 2, "failure")
    assert "torso pitch" in d["reason"]
    assert d["metrics"]["peak_torque_frac"] == 0.83
    assert d["params"]["target"] == {"x_m": 0.4, "apex_z_m": 0.35}
    assert [(t["src"], t["dst"], t["guard"]) for t in d["transitions"]] == [
        ("stance", "flight", "liftoff"), ("flight", "stance", "touchdown")]
    assert d["transitions"][0]["state"]["zd"] == 1.1
    p0, p1 = d["predictions"]
    assert (p0["quantity"], p0["unit"], p0["predicted"], p0["actual"]) == (
        "touchdown_x_rear", "m", 0.065, 0.0608)
    assert p0["error"] == pytest.approx(0.0608 - 0.065)
    assert p1["actual"] is None and p1["error"] is None
    assert d["n_ticks"] == 200 and d["channels"][0] == {"name": "t", "unit": "s",
                                                        "dtype": "float64"}
    assert d["run"]["command"].startswith("pedictl run hop-level")
    assert d["run"]["status"] == "completed"


def test_show_table(filled: dict[str, Any]) -> None:
    tid = filled["trial_ids"]["hop-level", "pybullet"][0]
    r = run("show", str(tid), "--db", filled["db"])
    assert r.exit_code == 0
    for text in ("success", "takeoff_err_xd_mps", "target.x_m", "liftoff", "touchdown_x_rear",
                 "-0.0042", "t [s]", "predicted", "actual", "error"):
        assert text in r.stdout, text


def test_show_missing_trial(filled: dict[str, Any]) -> None:
    r = run("show", "9999", "--db", filled["db"])
    assert r.exit_code == 2
    assert "no trial with id 9999" in one_line_error(r)
    assert run("show", "abc", "--db", filled["db"]).exit_code == 2


# --------------------------------------------------------------------------- report


def test_report_table_and_json(filled: dict[str, Any]) -> None:
    r = run("report", "--db", filled["db"])
    assert r.exit_code == 0
    assert "hop-level" in r.stdout and "0.800" in r.stdout and "[0.376, 0.964]" in r.stdout

    r = run("report", "--json", "--db", filled["db"], "--backend", "pybullet")
    assert r.exit_code == 0
    out = json.loads(r.stdout)
    groups = {(g["case"], g["backend"]): g for g in out["groups"]}
    assert set(groups) == {("hop-level", "pybullet"), ("mount-stool", "pybullet")}
    hop = groups["hop-level", "pybullet"]
    assert (hop["n"], hop["successes"], hop["failures"], hop["rate"]) == (5, 4, 1, 0.8)
    assert hop["lower"] == pytest.approx(0.3755, abs=5e-4)
    mount = groups["mount-stool", "pybullet"]
    assert (mount["n"], mount["errors"], mount["truncated"], mount["rate"]) == (2, 1, 1, 0.5)
    assert out["min_success"] is None and out["below_min_success"] == []


def test_report_min_success_gate(filled: dict[str, Any]) -> None:
    db = filled["db"]
    ok = run("report", "--db", db, "--case", "hop-level", "--backend", "pybullet",
             "--min-success", "0.8")
    assert ok.exit_code == 0, ok.output

    low = run("report", "--db", db, "--min-success", "0.5")
    assert low.exit_code == 1
    msg = one_line_error(low)
    assert "hop-level/hardware" in msg and "0.000 (0/2)" in msg
    assert "mount-stool" not in msg and "hop-level/pybullet" not in msg
    assert "hop-level" in low.stdout  # the table is still printed

    low_json = run("report", "--json", "--db", db, "--min-success", "0.9")
    assert low_json.exit_code == 1
    assert set(json.loads(low_json.stdout)["below_min_success"]) == {
        "hop-level/pybullet", "mount-stool/pybullet", "hop-level/hardware"}

    none = run("report", "--db", db, "--case", "nothing", "--min-success", "0.1")
    assert none.exit_code == 1 and "no trials to judge" in one_line_error(none)
    assert run("report", "--db", db, "--case", "nothing").exit_code == 0  # no gate, no failure


@pytest.mark.parametrize("value", ["1.5", "-0.1", "most"])
def test_report_bad_min_success_is_a_usage_error(filled: dict[str, Any], value: str) -> None:
    r = run("report", "--db", filled["db"], "--min-success", value)
    assert r.exit_code == 2
    assert "--min-success" in r.stderr


# --------------------------------------------------------------------------- export


def test_export_csv_to_stdout(filled: dict[str, Any]) -> None:
    tid = filled["trial_ids"]["hop-level", "pybullet"][1]
    r = run("export", str(tid), "--format", "csv", "--db", filled["db"])
    assert r.exit_code == 0
    rows = list(csv.reader(io.StringIO(r.stdout)))
    assert rows[0][:3] == ["t [s]", "x [m]", "z [m]"]
    assert "mode" in rows[0] and "contact.FL [bool]" in rows[0]  # empty unit -> bare name
    assert len(rows) == 1 + 200

    with Store.open(filled["db"], create=False) as store:
        traj = store.get_trajectory(tid)
    cols = {h: [row[i] for row in rows[1:]] for i, h in enumerate(rows[0])}
    assert np.array_equal(np.array(cols["x [m]"], dtype=np.float64), traj.get("x"))  # exact
    tau = "tau_cmd.motor_front_leftL_joint [N*m]"
    assert np.array_equal(np.array(cols[tau], dtype=np.float32),
                          traj.get("tau_cmd.motor_front_leftL_joint"))
    assert set(cols["contact.FL [bool]"]) == {"0", "1"}
    assert np.array_equal(np.array(cols["mode"], dtype=np.int8), traj.get("mode"))


def test_export_csv_to_file(filled: dict[str, Any], tmp_path: Path) -> None:
    tid = filled["trial_ids"]["mount-stool", "pybullet"][0]
    out = tmp_path / "traj.csv"
    r = run("export", str(tid), "-o", str(out), "--db", filled["db"])  # csv is the default
    assert r.exit_code == 0 and r.stdout == ""
    assert "wrote 200 rows" in r.stderr
    assert len(out.read_text().splitlines()) == 201

    missing = tmp_path / "none.csv"
    bad = run("export", "9999", "-o", str(missing), "--db", filled["db"])
    assert bad.exit_code == 2 and "no trial" in one_line_error(bad)
    assert not missing.exists()  # nothing written for a bad id
    assert run("export", str(tid), "--format", "parquet", "--db", filled["db"]).exit_code == 2


# --------------------------------------------------------------------------- databases


def test_missing_database(tmp_path: Path) -> None:
    db = tmp_path / "absent.db"
    for args in (["trials"], ["show", "1"], ["report"], ["export", "1"]):
        r = run(*args, "--db", str(db))
        assert r.exit_code == 3, args
        assert str(db) in one_line_error(r)
    assert not db.exists()


def test_not_a_pedictl_database(tmp_path: Path) -> None:
    db = tmp_path / "foo.db"
    db.write_text("hello\n")
    r = run("report", "--db", str(db))
    assert r.exit_code == 3
    assert one_line_error(r) == f"Error: {db} is not a pedictl database (not an SQLite file)"
    assert db.read_text() == "hello\n"


def test_read_commands_never_write(filled: dict[str, Any]) -> None:
    db = Path(filled["db"])
    before = db.read_bytes(), db.stat().st_mtime_ns
    tid = str(filled["trial_ids"]["hop-level", "pybullet"][0])
    for args in (["trials"], ["show", tid], ["report", "--min-success", "0.1"],
                 ["export", tid]):
        run(*args, "--db", str(db))
    assert (db.read_bytes(), db.stat().st_mtime_ns) == before
