"""Layer 4: ``pedictl run`` through click's CliRunner on a SQLite file, checked via the library."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from pedictl.cli.main import cli
from pedictl.records import RunStatus
from pedictl.store.writer import Store


def _run(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def test_run_records_trials_with_provenance(tmp_path) -> None:
    db = tmp_path / "t.db"
    res = _run("run", "hop-level", "--trials", "2", "--seed", "3", "--db", str(db), "--json")
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["counts"]["success"] == 2
    with Store.open(db, create=False) as store:
        runs = store.list_runs()
        assert len(runs) == 1 and runs[0].status == RunStatus.COMPLETED.value
        assert runs[0].seed == 3 and "hop-level" in runs[0].command
        trials = store.list_trials(run_id=runs[0].id)
        assert [t.outcome for t in trials] == ["success", "success"]
        detail = store.get_trial(trials[0].id)
        assert detail.params["draws"]["start_x_m"] != store.get_trial(trials[1].id).params["draws"]["start_x_m"]
        traj = store.get_trajectory(trials[0].id)
        assert len(traj) > 1000 and "tau.front_leftL" in traj.names()


def test_min_success_gate_exit_codes(tmp_path) -> None:
    db = str(tmp_path / "t.db")
    assert _run("run", "hop-level", "--trials", "1", "--db", db, "--min-success", "1.0").exit_code == 0
    # An impossible time limit truncates the trial: the gate fails with exit 1.
    res = _run("run", "hop-level", "--trials", "1", "--db", db, "--max-time", "0.2", "--min-success", "0.5")
    assert res.exit_code == 1 and "below --min-success" in res.output


@pytest.mark.parametrize(
    "args, needle",
    [
        (["run", "hop-nowhere"], "hop-level"),
        (["run", "hop-level", "--backend", "gazebo"], "pybullet"),
        (["run", "hop-level", "--trials", "0"], "--trials"),
        (["run", "hop-level", "--min-success", "1.5"], "--min-success"),
        (["run", "hop-level", "--set", "zd_target=2"], "zd_target_mps"),
        (["run", "hop-level", "--set", "ground_friction=slippery"], "ground_friction"),
        (["run", "hop-level", "--set", "novalue"], "KEY=VALUE"),
    ],
)
def test_bad_usage_exits_2_naming_what_is_wrong(tmp_path, args, needle) -> None:
    res = _run(*args, "--db", str(tmp_path / "t.db"))
    assert res.exit_code == 2
    assert needle in res.output
    assert not (tmp_path / "t.db").exists()  # nothing was created


def test_unwritable_database_location_is_one_line_and_exit_3(tmp_path) -> None:
    res = _run("run", "hop-level", "--trials", "1", "--db", str(tmp_path / "no" / "such" / "dir" / "t.db"))
    assert res.exit_code == 3
    err_lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(err_lines) == 1 and err_lines[0].startswith("Error:")


def test_a_file_that_is_not_a_database_is_left_untouched(tmp_path) -> None:
    f = tmp_path / "notes.db"
    f.write_text("lab notes, not a database\n")
    before = f.read_bytes()
    res = _run("run", "hop-level", "--trials", "1", "--db", str(f))
    assert res.exit_code == 3 and "not a pedictl database" in res.output
    assert f.read_bytes() == before


def test_ctrl_c_keeps_finished_trials_and_exits_130(tmp_path, monkeypatch) -> None:
    import pedictl.execution.campaign as campaign

    real = campaign.run_trial
    calls = {"n": 0}

    def interrupted_on_second(*a, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*a, **kw)

    monkeypatch.setattr(campaign, "run_trial", interrupted_on_second)
    db = tmp_path / "t.db"
    res = CliRunner().invoke(cli, ["run", "hop-level", "--trials", "3", "--db", str(db)])
    assert res.exit_code == 130
    with Store.open(db, create=False) as store:
        run = store.list_runs()[0]
        assert run.status == RunStatus.INTERRUPTED.value
        assert len(store.list_trials(run_id=run.id)) == 1


def test_set_overrides_a_parameter_and_is_recorded(tmp_path) -> None:
    db = tmp_path / "t.db"
    res = _run("run", "hop-level", "--trials", "1", "--db", str(db), "--set", "ground_friction=0.8")
    assert res.exit_code == 0, res.output
    with Store.open(db, create=False) as store:
        run = store.list_runs()[0]
        assert "--set ground_friction=0.8" in run.command
        detail = store.get_trial(store.list_trials(run_id=run.id)[0].id)
        assert detail.params["settings"]["ground_friction"] == 0.8


def test_set_on_a_success_criterion_is_refused(tmp_path) -> None:
    db = tmp_path / "t.db"
    res = _run("run", "mount-cart", "--trials", "1", "--db", str(db), "--set", "max_object_shift_m=0.5")
    assert res.exit_code == 2
    assert "success criterion" in res.output and "object_undisturbed" in res.output
    assert not db.exists()


def test_bad_object_file_names_the_key_and_exits_2(tmp_path) -> None:
    bad = tmp_path / "my_stool.toml"
    text = (Path(__file__).resolve().parent.parent / "examples" / "objects" / "wide_stool.toml").read_text()
    bad.write_text(text.replace("rim_height_m = 0.025", "rim_height_m = 0.5"))
    before = bad.read_bytes()
    db = tmp_path / "t.db"
    res = _run("run", "mount-stool-level", "--trials", "1", "--object-file", str(bad), "--db", str(db))
    assert res.exit_code == 2
    assert "base.rim_height_m" in res.output and "out of range" in res.output
    assert bad.read_bytes() == before and not db.exists()
    res = _run("run", "mount-stool-level", "--object-file", str(tmp_path / "missing.toml"), "--db", str(db))
    assert res.exit_code == 2 and "missing.toml" in res.output


def test_object_options_on_a_case_without_an_object_exit_2(tmp_path) -> None:
    res = _run("run", "hop-level", "--randomize", "--db", str(tmp_path / "t.db"))
    assert res.exit_code == 2 and "--randomize" in res.output


def test_mount_with_a_user_object_file_is_recorded(tmp_path) -> None:
    db = tmp_path / "t.db"
    obj = Path(__file__).resolve().parent.parent / "examples" / "objects" / "wide_stool.toml"
    res = _run("run", "mount-stool-level", "--trials", "1", "--object-file", str(obj), "--db", str(db), "--json")
    assert res.exit_code == 0, res.output
    with Store.open(db, create=False) as store:
        detail = store.get_trial(store.list_trials()[0].id)
        assert detail.params["object"]["name"] == "wide_stool"
        assert detail.params["object"]["params"]["base"]["radius_m"] == 0.22
    out = tmp_path / "fig6.png"
    plot = _run("plot", "mount-stool-level", "--db", str(db), "-o", str(out))
    assert plot.exit_code == 0, plot.output
    assert out.stat().st_size > 10_000
