"""Task trials recorded before recorder version 2 (their later segments' cmd_/f_/qp_ channels
froze at the first segment's last values): ``show`` says so; newer runs carry the version."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from click.testing import CliRunner

from factories import make_run_info, make_trial_record
from pedictl.execution.campaign import package_versions
from pedictl.cli.main import cli
from pedictl.records import RunStatus, SegmentRecord
from pedictl.execution.recorder import RECORDER_VERSION
from pedictl.store.writer import Store


def _task_db(path: Path, versions: dict[str, str] | None) -> Path:
    info = make_run_info("dismount-low-cart", n_trials=1)
    if versions is not None:
        info = dataclasses.replace(info, versions=versions)
    rec = make_trial_record("dismount-low-cart", n_ticks=300)
    rec.segments = [
        SegmentRecord("mount", "mount", 0.0, 0.15, "success", "", {}, [], []),
        SegmentRecord("dismount", "dismount", 0.151, 0.299, "success", "", {}, [], []),
    ]
    with Store.open(path) as s:
        rid = s.begin_run(info)
        s.save_trial(rid, rec)
        s.end_run(rid, RunStatus.COMPLETED, info.started_at + 1)
    return path


def _show(db: Path, *extra: str):
    return CliRunner().invoke(cli, ["show", "1", "--db", str(db), *extra], catch_exceptions=False)


def test_show_warns_of_a_task_trial_recorded_before_the_fix(tmp_path: Path) -> None:
    db = _task_db(tmp_path / "old.db", None)  # make_run_info's versions: no "recorder"
    res = _show(db)
    assert res.exit_code == 0, res.output
    assert "cmd_*, f_* and qp_* channels after the first segment (mount; from t = 0.151 s) " \
           "repeat the first segment's last values" in res.stderr
    notes = json.loads(_show(db, "--json").stdout)["notes"]
    assert len(notes) == 1 and "dismount" in notes[0]


def test_show_says_nothing_for_a_run_of_the_current_recorder(tmp_path: Path) -> None:
    db = _task_db(tmp_path / "new.db", package_versions())
    res = _show(db)
    assert res.exit_code == 0 and "Note:" not in res.stderr
    assert "notes" not in json.loads(_show(db, "--json").stdout)


def test_runs_record_the_recorder_version() -> None:
    assert package_versions()["recorder"] == str(RECORDER_VERSION) == "2"
