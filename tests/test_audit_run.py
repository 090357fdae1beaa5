"""``run --resume`` and its gate: --min-success judges every trial of the run (resumed or not,
and when there is nothing left to resume); a run to resume is never created."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

import campaign_fakes
from campaign_fakes import fake_world  # noqa: F401  (a fixture)
from pedictl.execution import backends, catalog
from pedictl.execution import campaign as camp
from pedictl.cli.main import cli
from pedictl.records import Outcome


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def test_nothing_to_resume_still_applies_the_gate(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    res = invoke("run", "push", "--backend", "fake", "--trials", "1", "--seed", "1", "--set", "force=-1",
                 "--max-time", "0.1", "--db", str(db))
    assert res.exit_code == 0, res.output  # 0/1: truncated, no gate asked
    res = invoke("run", "--resume", "1", "--min-success", "1", "--db", str(db))
    assert res.exit_code == 1, res.output
    assert "nothing to resume" in res.stderr and "below --min-success" in res.stderr
    res = invoke("run", "--resume", "1", "--json", "--db", str(db))
    assert res.exit_code == 0
    out = json.loads(res.stdout)
    assert out["run_id"] == 1 and out["trial_ids"] == [] and out["skipped"] == 1
    assert out["run_counts"]["truncated"] == 1 and out["run_success_rate"] == 0.0


def test_a_resumed_runs_gate_counts_every_trial_of_the_run(tmp_path: Path, fake_world, monkeypatch) -> None:
    db = tmp_path / "t.db"
    real = camp.execute_task
    calls = {"n": 0}

    def fail_first_then_interrupt(task):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return dataclasses.replace(real(task), outcome=Outcome.FAILURE, reason="pushed the wrong way")

    monkeypatch.setattr(camp, "execute_task", fail_first_then_interrupt)
    res = invoke("run", "push", "--backend", "fake", "--trials", "2", "--seed", "3", "--db", str(db))
    assert res.exit_code == 130
    monkeypatch.setattr(camp, "execute_task", real)
    res = invoke("run", "--resume", "1", "--min-success", "1", "--json", "--db", str(db))
    out = json.loads(res.stdout)
    assert out["counts"]["success"] == 1 and out["run_counts"] == {
        "success": 1, "failure": 1, "truncated": 0, "error": 0}
    assert res.exit_code == 1 and "all 2 judged trials" in res.stderr
    # The same verdict as report's gate on that run.
    assert invoke("report", "--run", "1", "--min-success", "1", "--db", str(db)).exit_code == 1
    assert invoke("run", "--resume", "1", "--min-success", "0.5", "--db", str(db)).exit_code == 0


def test_resume_in_a_missing_database_creates_nothing(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "nonexist.db"
    res = invoke("run", "--resume", "1", "--db", str(db))
    assert res.exit_code in (2, 3), res.output
    assert "Traceback" not in res.output
    assert list(tmp_path.iterdir()) == []
