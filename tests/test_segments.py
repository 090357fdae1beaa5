"""Layer 3: a task's behavior segments in the store, in ``report`` and ``show``; migration 0003."""

from __future__ import annotations

import dataclasses
import json
import sqlite3
import time
from pathlib import Path

import sqlalchemy as sa
from click.testing import CliRunner

from factories import make_run_info, make_trial_record
from pedictl.store import writer as store_mod
from pedictl.cli.main import cli
from pedictl.records import Outcome, PredictionRecord, RunStatus, SegmentRecord, TransitionRecord, TrialRecord
from pedictl.analysis.report import success_table
from pedictl.analysis.report_formats import report_rows
from pedictl.store.writer import Store


def task_record(index: int, mount: str, dismount: str) -> TrialRecord:
    """A ``mount -> dismount`` task trial: the mount judged ``mount``, the dismount ``dismount``
    (``not_reached`` when the mount failed); two transitions and one prediction per behavior run."""
    rec = make_trial_record(case="dismount-stool", index=index,
                            outcome=Outcome.SUCCESS if (mount, dismount) == ("success", "success")
                            else Outcome.FAILURE)
    m_tr = [TransitionRecord(0.1, "CROUCH", "DSG", "timeout", {}), TransitionRecord(0.3, "DSG", "A", "basin", {})]
    d_tr = [TransitionRecord(1.2, "PRE", "DSS", "timeout", {}), TransitionRecord(1.4, "DSS", "SSG", "hip", {})]
    m_pr = [PredictionRecord("eq67", 0.3, "touchdown_x_front", "m", 0.40, 0.41)]
    d_pr = [PredictionRecord("eq14", 1.5, "touchdown_x_rear", "m", -0.18, -0.19)]
    reached = dismount != "not_reached"
    segs = [SegmentRecord("mount", "mount", 0.0, 1.0, mount, "" if mount == "success" else "cart pushed",
                          {"object_shift_max_m": 0.01}, m_tr, m_pr)]
    segs.append(SegmentRecord("dismount", "dismount", 1.0 if reached else float("nan"),
                              2.0 if reached else float("nan"), dismount,
                              {"success": "", "failure": "hip above its limit", "not_reached": "not reached"}[dismount],
                              {"front_hip_peak_m": 0.33} if reached else {},
                              d_tr if reached else [], d_pr if reached else []))
    return dataclasses.replace(
        rec, segments=segs, transitions=m_tr + (d_tr if reached else []),
        predictions=m_pr + (d_pr if reached else []),
        metrics={**rec.metrics, "mount.object_shift_max_m": 0.01,
                 **({"dismount.front_hip_peak_m": 0.33} if reached else {})})


def fill(db: Path) -> list[int]:
    with Store.open(db) as s:
        rid = s.begin_run(make_run_info(case="dismount-stool", n_trials=4))
        ids = [s.save_trial(rid, task_record(i, m, d)) for i, (m, d) in enumerate(
            [("success", "success"), ("success", "success"), ("success", "failure"), ("failure", "not_reached")])]
        hop = s.begin_run(make_run_info(case="hop-level", n_trials=1))
        ids.append(s.save_trial(hop, make_trial_record(case="hop-level")))
        s.end_run(rid, RunStatus.COMPLETED, time.time())
        s.end_run(hop, RunStatus.COMPLETED, time.time())
    return ids


def test_segments_round_trip_with_their_own_transitions_predictions_and_metrics(tmp_path: Path) -> None:
    ids = fill(tmp_path / "t.db")
    with Store.open(tmp_path / "t.db", create=False) as s:
        d = s.get_trial(ids[2])
        assert [(g.name, g.outcome) for g in d.segments] == [("mount", "success"), ("dismount", "failure")]
        assert [t.src for t in d.segments[1].transitions] == ["PRE", "DSS"]
        assert [p.name for p in d.segments[0].predictions] == ["eq67"]
        assert d.segments[1].metrics == {"front_hip_peak_m": 0.33} and d.segments[1].reason == "hip above its limit"
        assert (d.segments[1].t0_s, d.segments[1].t1_s) == (1.0, 2.0)
        late = s.get_trial(ids[3]).segments[1]
        assert late.outcome == "not_reached" and late.t0_s != late.t0_s  # NaN span: never ran
        (single,) = s.get_trial(ids[4]).segments  # one behavior: one segment over the trial
        assert single.outcome == "success" and len(single.transitions) == 2 and single.metrics == {}


def test_report_has_a_row_for_the_task_and_one_per_behavior(tmp_path: Path) -> None:
    fill(tmp_path / "t.db")
    with Store.open(tmp_path / "t.db", create=False) as s:
        rows = {(g.case, g.segment): g for g in success_table(s)}
        formatted = {(r.group["case"], r.group["segment"]): r for r in report_rows(s)}
    assert set(rows) == {("dismount-stool", "task"), ("dismount-stool", "mount"),
                         ("dismount-stool", "dismount"), ("hop-level", "hop-level")}
    task, mount, dismount = (rows[("dismount-stool", k)] for k in ("task", "mount", "dismount"))
    assert (task.successes, task.n) == (2, 4)
    assert (mount.successes, mount.n) == (3, 4)
    assert (dismount.successes, dismount.n, dismount.not_reached) == (2, 3, 1)  # not reached: not in n
    assert formatted[("dismount-stool", "dismount")].n == 3
    # A behavior's row takes the medians of its own (prefixed) metrics.
    assert formatted[("dismount-stool", "mount")].medians["object_shift_max_m"] == 0.01


def test_report_and_show_on_the_command_line(tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    ids = fill(db)
    r = CliRunner().invoke(cli, ["report", "--db", str(db), "--json"])
    assert r.exit_code == 0, r.output
    got = {(g["case"], g["segment"]): (g["successes"], g["n"], g["not_reached"]) for g in json.loads(r.output)["groups"]}
    assert got[("dismount-stool", "dismount")] == (2, 3, 1)
    r = CliRunner().invoke(cli, ["report", "--db", str(db), "--case", "dismount-stool", "--min-success", "0.6"])
    assert r.exit_code == 1 and "dismount-stool/task/pybullet" in r.output  # 2/4 fails, 3/4 passes
    assert "dismount-stool/mount/" not in r.output
    r = CliRunner().invoke(cli, ["show", str(ids[2]), "--db", str(db)])
    assert r.exit_code == 0 and "segments" in r.output and "hip above its limit" in r.output


def test_different_objects_are_different_rows(tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    with Store.open(db) as s:
        for h, source in (("h1", "cart"), ("h2", "/home/u/wide-cart.toml")):
            info = make_run_info(case="mount-cart", n_trials=1)
            info.config = {**info.config, "cells": [{"case": "mount-cart", "trial_config_hash": h,
                                                     "overrides_text": {"zdd_mps2": "15"} if h == "h2" else {},
                                                     "object": {"source": source, "sha256": "abcdef0123"}}]}
            rid = s.begin_run(info)
            s.save_trial(rid, make_trial_record(case="mount-cart"), config_hash=h)
        rows = success_table(s)
    assert [(g.config_hash, g.variant, g.n) for g in rows] == [
        ("h1", "-", 1), ("h2", "zdd_mps2=15,object=wide-cart.toml@abcdef01", 1)]


def test_upgrade_from_0002_gives_every_trial_its_segments(tmp_path: Path) -> None:
    from alembic import command

    db = tmp_path / "old.db"
    with store_mod.schema_dir() as d:
        eng = sa.create_engine(f"sqlite:///{db}")
        with eng.begin() as conn:
            command.upgrade(store_mod._alembic_config(d, conn), "pedictl_0002")
        eng.dispose()
    con = sqlite3.connect(db)
    con.execute("INSERT INTO runs VALUES (1, 'cmd', 'x', 'pybullet', 5, 2, '{}', 'abc', '{}', NULL, 'h', "
                "1.0, 2.0, 'completed', NULL, NULL)")
    old_task = {"behavior": "task", "segments": [
        {"name": "mount", "behavior": "mount", "t0_s": 0.0, "t1_s": 1.0, "outcome": "failure", "reason": "r"},
        {"name": "dismount", "behavior": "dismount", "t0_s": None, "t1_s": None, "outcome": "not_reached",
         "reason": "not reached"}]}
    for tid, case, params in ((1, "hop-level", {"behavior": "hop"}), (2, "dismount-stool", old_task)):
        con.execute("INSERT INTO trials VALUES (?, 1, ?, 'pybullet', ?, 77, 'failure', 'r', 1.0, 1.0, 1.5, ?, 0, 0, 'abc')",
                    (tid, case, tid, json.dumps(params)))
    con.execute("INSERT INTO transitions VALUES (1, 0, 0.1, 'A', 'B', 'g', '{}')")
    con.commit()
    con.close()
    with Store.open(db) as s:
        assert s.revision == "pedictl_0003"
        hop, task = s.get_trial(1), s.get_trial(2)
    assert [(g.name, g.outcome, g.t1_s) for g in hop.segments] == [("hop", "failure", 1.5)]
    assert len(hop.segments[0].transitions) == 1
    assert [(g.name, g.outcome) for g in task.segments] == [("mount", "failure"), ("dismount", "not_reached")]
