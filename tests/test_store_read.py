"""The read side of the store (pedictl/store/reader.py): the queries are written once and run
either through SQLAlchemy (``Store``) or the standard library's sqlite3 (``SqliteReader``, what
the read commands open for a file path). Both must give the same answers, errors included.
The same queries on PostgreSQL are exercised by tests/test_store_postgres.py."""

from __future__ import annotations

import dataclasses
import math
import sqlite3
from pathlib import Path

import pytest

from factories import fill_store, make_run_info, make_trial_record
from test_segments import fill as fill_tasks, task_record
from pedictl.records import Outcome, RunStatus
from pedictl.store.writer import Store
from pedictl.store.reader import (
    DatabaseError, DatabaseNotFound, NotAPedictlDatabase, NoTrajectory, RunNotFound, SchemaOutdated,
    SqliteReader, TrialNotFound,
)
from pedictl.store.connect import open_reader


def _plain(x):
    """Dataclasses to dicts, NaN to a marker: NaN != NaN would fail equal answers."""
    if dataclasses.is_dataclass(x):
        return _plain(dataclasses.asdict(x))
    if isinstance(x, dict):
        return {(k.value if isinstance(k, Outcome) else k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, set)):
        return type(x)(_plain(v) for v in x) if not isinstance(x, set) else sorted(x)
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return x


@pytest.fixture
def db(tmp_path: Path) -> Path:
    path = tmp_path / "t.db"
    fill_tasks(path)  # a task run (segments, not_reached) and a hop run
    with Store.open(path) as s:
        ids = fill_store(s, n_ticks=30)  # three runs, two backends
        # A same-seed rerun of the first task trial (a duplicate key) in a run left running.
        rid = s.begin_run(make_run_info("dismount-stool", n_trials=2))
        s.save_trial(rid, task_record(0, "success", "success"))
        rec = make_trial_record("hop-level", index=1, seed=100, n_ticks=30)
        s.save_trial(rid, dataclasses.replace(rec, metrics={**rec.metrics, "nan_metric": float("nan")}))
        assert ids["run_ids"]
    return path


def _answers(r) -> dict:
    runs = r.list_runs()
    trials = r.list_trials()
    out = {
        "runs": runs, "run": r.get_run(runs[-1].id), "saved": r.saved_indexes(runs[0].id),
        "unique": r.count_unique(), "unique_hop": r.count_unique(case="hop-level"),
        "unique_run": r.count_unique(run_id=runs[0].id),
        "segments": r.segment_outcomes(), "outcomes": r.count_outcomes(backend="pybullet"),
        "trials": trials, "failures": r.list_trials(outcome="failure"),
        "newest": r.list_trials(limit=3, metrics=["peak_torque_frac", "nan_metric", "absent"]),
        "by_run": r.list_trials(run_id=runs[1].id, case="hop-level", metrics=["peak_torque_frac"]),
        "details": [r.get_trial(t.id) for t in trials],
    }
    trajs = []
    for t in trials:
        try:
            tr = r.get_trajectory(t.id)
        except NoTrajectory:
            trajs.append(None)
            continue
        trajs.append({c.name: (c.unit, c.data.dtype.str, c.data.tolist()) for c in tr.channels})
    out["trajectories"] = trajs
    return _plain(out)


def test_sqlite_reader_answers_as_the_store_does(db: Path) -> None:
    with Store.open(db, create=False) as s:
        via_sqlalchemy = _answers(s)
    with SqliteReader.open(db) as r:
        via_sqlite3 = _answers(r)
    assert via_sqlite3 == via_sqlalchemy
    # Not vacuous: tasks with segments, a duplicate, an unfinished run, a NaN metric, trajectories.
    assert any(len(d["segments"]) == 2 for d in via_sqlite3["details"])
    assert any(g["duplicates"] for g in via_sqlite3["unique"])
    assert any(g["unfinished_runs"] for g in via_sqlite3["unique"])
    assert any(t["metrics"].get("nan_metric") == "nan" for t in via_sqlite3["newest"])
    assert any(t is not None for t in via_sqlite3["trajectories"])


def test_sqlite_reader_raises_what_the_store_raises(db: Path, tmp_path: Path) -> None:
    for opener in (lambda: Store.open(db, create=False), lambda: SqliteReader.open(db)):
        with opener() as r:
            for call, err in ((lambda: r.get_trial(10**6), TrialNotFound), (lambda: r.get_run(10**6), RunNotFound),
                              (lambda: r.get_trial(2**70), TrialNotFound), (lambda: r.saved_indexes(0), RunNotFound),
                              (lambda: r.count_unique(run_id=-1), RunNotFound)):
                with pytest.raises(err):
                    call()
    for path, err in ((tmp_path / "missing.db", DatabaseNotFound), (tmp_path, NotAPedictlDatabase)):
        with pytest.raises(err):
            SqliteReader.open(path)
    foreign = tmp_path / "foreign.db"
    sqlite3.connect(foreign).execute("CREATE TABLE x (a)").connection.commit()
    with pytest.raises(NotAPedictlDatabase, match="no alembic_version"):
        SqliteReader.open(foreign)
    import sqlalchemy as sa
    from alembic import command

    from pedictl.store import writer as store_mod
    from pedictl.store.reader import SchemaMismatch

    old = tmp_path / "old.db"  # a database honestly at revision 0002
    with store_mod.schema_dir() as d:
        eng = sa.create_engine(f"sqlite:///{old}")
        with eng.begin() as conn:
            command.upgrade(store_mod._alembic_config(d, conn), "pedictl_0002")
        eng.dispose()
    with pytest.raises(SchemaOutdated):
        SqliteReader.open(old)
    con = sqlite3.connect(db)  # tables at head, labelled 0002: the label is wrong
    con.execute("UPDATE alembic_version SET version_num = 'pedictl_0002'")
    con.commit()
    con.close()
    for opener in (SqliteReader.open, lambda p: Store.open(p, create=False)):
        with pytest.raises(SchemaMismatch):
            opener(db)


def test_sqlite_reader_reports_a_corrupt_value_in_one_line(db: Path) -> None:
    con = sqlite3.connect(db)
    con.execute("PRAGMA ignore_check_constraints = ON")  # as a hand edit might
    con.execute("UPDATE runs SET config = '{not json' WHERE id = 1")
    con.execute("UPDATE trials SET outcome = 'exploded' WHERE id = 2")
    con.commit()
    con.close()
    with SqliteReader.open(db) as r:
        with pytest.raises(DatabaseError, match="corrupt") as exc:
            r.list_runs()
        assert "\n" not in str(exc.value)
        with pytest.raises(DatabaseError, match="exploded"):
            r.list_trials()


def test_the_reader_never_writes(db: Path) -> None:
    before = db.read_bytes()
    with SqliteReader.open(db) as r:
        r.list_runs()
        with pytest.raises(sqlite3.OperationalError, match="readonly|query_only|attempt to write"):
            r._con.execute("DELETE FROM runs")
    assert db.read_bytes() == before


def test_open_reader_takes_paths_to_sqlite3_and_urls_to_sqlalchemy(db: Path) -> None:
    with open_reader(db) as r:
        assert isinstance(r, SqliteReader)
    with open_reader(str(db)) as r:
        assert isinstance(r, SqliteReader)
    with open_reader(f"sqlite:///{db}") as r:
        assert isinstance(r, Store)
        assert r.list_runs()[0].status is RunStatus.COMPLETED
