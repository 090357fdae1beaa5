"""Trial store: round trips, one transaction per trial, SQLite settings, migrations, refusals,
and the trajectory codec. No physics; every database lives in tmp_path."""

from __future__ import annotations

import math
import os
import re
import shutil
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import sqlalchemy as sa
from sqlalchemy import event

from factories import make_run_info, make_trajectory, make_trial_record
from pedictl.store import writer as store_mod
from pedictl.store import codec
from pedictl.records import Channel, Outcome, RunStatus, Trajectory
from pedictl.store.writer import (
    DatabaseNotFound,
    DatabaseUnwritable,
    NoTrajectory,
    NotAPedictlDatabase,
    RunNotFound,
    SchemaTooNew,
    Store,
    TrialNotFound,
    TrialNotSaved,
)

SCHEMA_SQL = Path(__file__).resolve().parents[1] / "trials.db-schema" / "schema.sql"


@pytest.fixture
def db_path(tmp_path: Path) -> Path:
    return tmp_path / "trials.db"


@pytest.fixture
def store(db_path: Path):
    with Store.open(db_path) as s:
        yield s


def snapshot(path: Path) -> tuple[bytes, int]:
    """Content and mtime [ns] of a file, to prove it was not touched."""
    return path.read_bytes(), path.stat().st_mtime_ns


def assert_same_trajectory(a: Trajectory, b: Trajectory) -> None:
    assert a.names() == b.names()
    for ca, cb in zip(a.channels, b.channels):
        assert ca.unit == cb.unit
        assert ca.data.dtype == cb.data.dtype, ca.name
        assert ca.data.tobytes() == cb.data.tobytes(), ca.name  # bit for bit


def table_counts(path: Path) -> dict[str, int]:
    con = sqlite3.connect(path)
    try:
        return {t: con.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
                for t in ("trials", "metrics", "transitions", "predictions", "trajectories")}
    finally:
        con.close()


# --------------------------------------------------------------------------- round trips


def test_full_trial_round_trip(store: Store) -> None:
    info = make_run_info()
    rid = store.begin_run(info)
    rec = make_trial_record(index=0, n_ticks=300)
    tid = store.save_trial(rid, rec)

    d = store.get_trial(tid)
    assert (d.run_id, d.case, d.backend, d.idx, d.seed) == (rid, rec.case, rec.backend, 0, rec.seed)
    assert d.outcome is Outcome.SUCCESS and d.reason == ""
    assert (d.started_at, d.duration_s, d.sim_time_s) == (
        rec.started_at, rec.duration_s, rec.sim_time_s)
    assert d.n_ticks == 300
    assert d.metrics == rec.metrics
    assert d.params == rec.params
    assert d.transitions == rec.transitions
    assert d.predictions == rec.predictions
    assert [c["name"] for c in d.channels] == rec.trajectory.names()
    assert {c["dtype"] for c in d.channels} == {"float64", "float32", "bool", "int8", "int64"}
    # provenance of the run
    assert d.run.command == info.command and d.run.config == info.config
    assert d.run.config_hash == info.config_hash and d.run.versions == info.versions
    assert d.run.git_commit == info.git_commit and d.run.host == info.host
    assert d.run.status is RunStatus.RUNNING and d.run.ended_at is None

    assert_same_trajectory(store.get_trajectory(tid), rec.trajectory)

    store.end_run(rid, RunStatus.COMPLETED, 1_700_000_099.5)
    (run,) = store.list_runs()
    assert (run.id, run.status, run.ended_at, run.n_saved, run.n_trials) == (
        rid, RunStatus.COMPLETED, 1_700_000_099.5, 1, info.n_trials)


def test_list_trials_filters_limit_and_metrics(store: Store) -> None:
    r1 = store.begin_run(make_run_info("hop-level", "pybullet"))
    r2 = store.begin_run(make_run_info("mount-stool", "hardware"))
    ids = [store.save_trial(r1, make_trial_record("hop-level", "pybullet", index=i,
                                                  outcome=oc, n_ticks=20))
           for i, oc in enumerate([Outcome.SUCCESS, Outcome.FAILURE, Outcome.SUCCESS])]
    ids.append(store.save_trial(r2, make_trial_record("mount-stool", "hardware", index=0,
                                                      outcome=Outcome.ERROR, n_ticks=20)))

    assert [t.id for t in store.list_trials()] == ids
    assert [t.id for t in store.list_trials(case="hop-level")] == ids[:3]
    assert [t.id for t in store.list_trials(outcome="success")] == [ids[0], ids[2]]
    assert [t.id for t in store.list_trials(outcome=Outcome.ERROR)] == [ids[3]]
    assert [t.id for t in store.list_trials(run_id=r2)] == [ids[3]]
    assert [t.id for t in store.list_trials(backend="pybullet", outcome="failure")] == [ids[1]]
    assert [t.id for t in store.list_trials(limit=2)] == ids[2:]  # newest two, oldest first
    rows = store.list_trials(run_id=r1, metrics=["peak_torque_frac", "no_such_metric"])
    assert all(r.metrics == {"peak_torque_frac": 0.83} for r in rows)
    assert store.list_trials(case="nothing") == []
    assert rows[1].reason and rows[1].outcome is Outcome.FAILURE


def test_trial_without_trajectory_and_special_values(store: Store) -> None:
    rid = store.begin_run(make_run_info())
    rec = make_trial_record(with_trajectory=False)
    rec.metrics["undefined_err_m"] = math.nan  # SQLite has no NaN: stored NULL, read NaN
    rec.metrics["inf_margin"] = math.inf
    rec.params["gains"] = np.array([1.0, 2.0])  # numpy values from the runner are accepted
    rec.params["n_legs"] = np.int64(4)
    tid = store.save_trial(rid, rec)
    d = store.get_trial(tid)
    assert d.n_ticks == 0 and d.channels == []
    assert math.isnan(d.metrics["undefined_err_m"]) and d.metrics["inf_margin"] == math.inf
    assert d.params["gains"] == [1.0, 2.0] and d.params["n_legs"] == 4
    assert d.to_dict()["metrics"]["undefined_err_m"] is None  # JSON view has no NaN
    with pytest.raises(NoTrajectory):
        store.get_trajectory(tid)


def test_bad_ids(store: Store) -> None:
    with pytest.raises(TrialNotFound, match="no trial with id 42"):
        store.get_trial(42)
    with pytest.raises(TrialNotFound):
        store.get_trajectory(42)
    with pytest.raises(RunNotFound):
        store.save_trial(7, make_trial_record())
    with pytest.raises(RunNotFound):
        store.end_run(7, RunStatus.FAILED, 0.0)


def test_in_memory_and_url_forms(db_path: Path) -> None:
    with Store.open("sqlite://") as mem:
        rid = mem.begin_run(make_run_info())
        tid = mem.save_trial(rid, make_trial_record(n_ticks=10))
        assert mem.get_trial(tid).n_ticks == 10
    with Store.open(f"sqlite:///{db_path}") as s:
        s.begin_run(make_run_info())
    with Store.open(str(db_path), create=False) as s:
        assert len(s.list_runs()) == 1


# --------------------------------------------------------------------------- transactions


def test_save_trial_is_all_or_nothing_on_a_late_failure(store: Store, db_path: Path) -> None:
    rid = store.begin_run(make_run_info())
    first = store.save_trial(rid, make_trial_record(index=0))
    before = table_counts(db_path)
    reached: list[int] = []

    def fail_on_trajectory(conn, cursor, statement, parameters, context, executemany) -> None:
        if not statement.startswith("INSERT INTO trajectories"):
            return
        # By now the trial, metrics, transitions and predictions rows have been INSERTed.
        reached.append(cursor.connection.execute("SELECT count(*) FROM predictions").fetchone()[0])
        raise RuntimeError("disk on fire")

    event.listen(store.engine, "before_cursor_execute", fail_on_trajectory)
    try:
        with pytest.raises(RuntimeError, match="disk on fire"):
            store.save_trial(rid, make_trial_record(index=1))
    finally:
        event.remove(store.engine, "before_cursor_execute", fail_on_trajectory)
    assert reached == [before["predictions"] + 2]  # the failure really came mid-transaction

    assert table_counts(db_path) == before
    assert [t.id for t in store.list_trials()] == [first]
    assert store.get_trial(first).metrics  # earlier trial intact
    # the store is still usable and the index is free again
    second = store.save_trial(rid, make_trial_record(index=1))
    assert [t.idx for t in store.list_trials()] == [0, 1] and second > first


def test_save_trial_bad_data_leaves_nothing(store: Store, db_path: Path) -> None:
    rid = store.begin_run(make_run_info())
    store.save_trial(rid, make_trial_record(index=0))
    before = table_counts(db_path)

    bad_state = make_trial_record(index=1)
    bad_state.transitions[1].state["x"] = object()  # not JSON: fails after the trial row
    with pytest.raises(TrialNotSaved, match="hop-level#1"):
        store.save_trial(rid, bad_state)

    ragged = make_trial_record(index=1)
    ragged.trajectory.channels[2].data = ragged.trajectory.channels[2].data[:-1]
    with pytest.raises(TrialNotSaved, match="samples"):
        store.save_trial(rid, ragged)

    with pytest.raises(TrialNotSaved):  # the same index twice in a run
        store.save_trial(rid, make_trial_record(index=0))
    assert table_counts(db_path) == before


def test_crash_between_trials_loses_nothing_saved(db_path: Path) -> None:
    """A writer process killed mid-run (no end_run, no close) keeps every saved trial."""
    script = textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from factories import make_run_info, make_trial_record
        from pedictl.store.writer import Store
        s = Store.open({str(db_path)!r})
        rid = s.begin_run(make_run_info())
        for i in range(2):
            s.save_trial(rid, make_trial_record(index=i, n_ticks=50))
        os._exit(9)  # no cleanup at all, as after SIGKILL
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=60)
    assert proc.returncode == 9, proc.stderr.decode()
    with Store.open(db_path, create=False) as s:
        assert [t.idx for t in s.list_trials()] == [0, 1]
        assert s.list_runs()[0].status is RunStatus.RUNNING
        assert len(s.get_trajectory(s.list_trials()[1].id)) == 50


# --------------------------------------------------------------------------- SQLite settings


def test_wal_busy_timeout_and_foreign_keys(store: Store, db_path: Path) -> None:
    con = sqlite3.connect(db_path)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"  # persistent in the file
    con.close()
    with store.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 30_000
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1


def test_readonly_open_writes_nothing(db_path: Path) -> None:
    with Store.open(db_path) as s:
        rid = s.begin_run(make_run_info())
        s.save_trial(rid, make_trial_record())
    before = snapshot(db_path)
    with Store.open(db_path, create=False) as ro:
        assert ro.readonly
        ro.list_runs(), ro.list_trials(), ro.get_trial(1), ro.get_trajectory(1)
        with pytest.raises(DatabaseUnwritable):
            ro.begin_run(make_run_info())
        with ro.engine.connect() as conn, pytest.raises(sa.exc.OperationalError, match="readonly"):
            conn.exec_driver_sql("DELETE FROM trials")
    assert snapshot(db_path) == before


# --------------------------------------------------------------------------- migrations


def _statements(sql: str) -> list[str]:
    """DDL statements of a script, comments dropped, whitespace normalised, sorted."""
    body = "\n".join(line for line in sql.splitlines() if not line.startswith("--"))
    return sorted(re.sub(r"\s+", " ", s).strip() for s in body.split(";") if s.strip())


def test_schema_snapshot_is_generated_from_the_models() -> None:
    assert SCHEMA_SQL.read_text() == store_mod.schema_sql(), (
        "trials.db-schema/schema.sql is stale: regenerate it (see its header)")


def _migrated_by_alembic(path: Path) -> None:
    """A database built by the migrations alone (``alembic upgrade head`` from nothing)."""
    from alembic import command

    with store_mod.schema_dir() as d:
        eng = sa.create_engine(f"sqlite:///{path}")
        with eng.begin() as conn:
            command.upgrade(store_mod._alembic_config(d, conn), "head")
        eng.dispose()


def _ddl_of(path: Path) -> list[str]:
    con = sqlite3.connect(path)
    try:
        return _statements(";".join(sql for (name, sql) in con.execute(
            "SELECT name, sql FROM sqlite_master WHERE sql IS NOT NULL")))
    finally:
        con.close()


def test_schema_snapshot_matches_both_a_new_and_a_migrated_database(store: Store, db_path: Path,
                                                                     tmp_path: Path) -> None:
    """A new database gets the models' schema stamped at head (no Alembic); the migrations from
    nothing end in the same DDL, version table included; both are schema.sql plus that table."""
    _migrated_by_alembic(tmp_path / "migrated.db")
    new, migrated = _ddl_of(db_path), _ddl_of(tmp_path / "migrated.db")
    assert new == migrated
    version_table = [st for st in new if "alembic_version" in st]
    assert len(version_table) == 1
    assert [st for st in new if st not in version_table] == _statements(SCHEMA_SQL.read_text())
    assert _revision(db_path) == _revision(tmp_path / "migrated.db") == store_mod.known_revisions()[0]


def test_models_match_the_migrations(tmp_path: Path) -> None:
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    _migrated_by_alembic(tmp_path / "migrated.db")
    eng = sa.create_engine(f"sqlite:///{tmp_path / 'migrated.db'}")
    with eng.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), store_mod.metadata)
    eng.dispose()
    assert diff == []


@pytest.fixture
def schema_with_v2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """A copy of the shipped migrations plus a newer revision adding a column."""
    import contextlib

    with store_mod.schema_dir() as real:
        copy = tmp_path / "schema"
        shutil.copytree(real, copy, ignore=shutil.ignore_patterns("__pycache__"))
    head = store_mod.known_revisions()[0]
    (copy / "versions" / "9003_test.py").write_text(textwrap.dedent(f"""
        import sqlalchemy as sa
        from alembic import op
        revision = "pedictl_9003"
        down_revision = "{head}"
        branch_labels = depends_on = None
        def upgrade():
            with op.batch_alter_table("trials") as b:
                b.add_column(sa.Column("operator", sa.String(50), nullable=True))
        def downgrade():
            with op.batch_alter_table("trials") as b:
                b.drop_column("operator")
    """))

    @contextlib.contextmanager
    def patched():
        yield copy

    from pedictl.store import reader as store_read

    store_mod.known_revisions.cache_clear()
    # Both the writer (migrations) and the read side (known revisions) look the scripts up.
    monkeypatch.setattr(store_mod, "schema_dir", patched)
    monkeypatch.setattr(store_read, "schema_dir", patched)
    yield
    monkeypatch.undo()
    store_mod.known_revisions.cache_clear()


def test_older_revision_is_upgraded(db_path: Path, schema_with_v2) -> None:
    # Build a database at the shipped head by hand.
    from alembic import command

    with store_mod.schema_dir() as d:
        eng = sa.create_engine(f"sqlite:///{db_path}")
        with eng.begin() as conn:
            command.upgrade(store_mod._alembic_config(d, conn), "pedictl_0003")
        eng.dispose()
    assert _revision(db_path) == "pedictl_0003"
    with Store.open(db_path) as s:  # the "newer pedictl" knows 9003 and upgrades
        assert s.revision == "pedictl_9003"
    assert _revision(db_path) == "pedictl_9003"
    con = sqlite3.connect(db_path)
    assert "operator" in [r[1] for r in con.execute("PRAGMA table_info(trials)")]
    con.close()


def test_downgraded_to_base_is_migrated_again(store: Store, db_path: Path) -> None:
    from alembic import command

    store.close()
    with store_mod.schema_dir() as d, store.engine.begin() as conn:
        command.downgrade(store_mod._alembic_config(d, conn), "base")
    with Store.open(db_path) as s:
        assert s.list_runs() == [] and _revision(db_path) == store_mod.known_revisions()[0]


def _revision(path: Path) -> str:
    con = sqlite3.connect(path)
    try:
        return con.execute("SELECT version_num FROM alembic_version").fetchone()[0]
    finally:
        con.close()


def test_newer_revision_is_refused_untouched(db_path: Path) -> None:
    Store.open(db_path).close()
    con = sqlite3.connect(db_path)
    con.execute("UPDATE alembic_version SET version_num = 'pedictl_9999'")
    con.commit()
    con.close()
    before = snapshot(db_path)
    for create in (True, False):
        with pytest.raises(SchemaTooNew, match="pedictl_9999"):
            Store.open(db_path, create=create)
    assert snapshot(db_path) == before


# --------------------------------------------------------------------------- refusals


def test_text_file_is_refused_untouched(tmp_path: Path) -> None:
    path = tmp_path / "notes.db"
    path.write_text("these are my notes, not a database\n" * 10)
    before = snapshot(path)
    for create in (True, False):
        with pytest.raises(NotAPedictlDatabase, match="not an SQLite file") as err:
            Store.open(path, create=create)
        assert str(path) in str(err.value) and "\n" not in str(err.value)
    assert snapshot(path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.db"]


def test_foreign_sqlite_file_is_refused_untouched(tmp_path: Path) -> None:
    path = tmp_path / "other.db"
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE recipes (id INTEGER PRIMARY KEY, name TEXT)")
    con.execute("INSERT INTO recipes (name) VALUES ('soup')")
    con.commit()
    con.close()
    before = snapshot(path)
    for create in (True, False):
        with pytest.raises(NotAPedictlDatabase, match="no alembic_version table"):
            Store.open(path, create=create)
    assert snapshot(path) == before
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "delete"  # WAL was not set
    con.close()


def test_foreign_alembic_database_is_refused_untouched(tmp_path: Path) -> None:
    path = tmp_path / "webapp.db"
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE alembic_version (version_num VARCHAR(32) PRIMARY KEY)")
    con.execute("INSERT INTO alembic_version VALUES ('3f2a9c1b7d10')")
    con.execute("CREATE TABLE users (id INTEGER PRIMARY KEY)")
    con.commit()
    con.close()
    before = snapshot(path)
    with pytest.raises(NotAPedictlDatabase, match="not a pedictl revision"):
        Store.open(path)
    assert snapshot(path) == before


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.db"
    path.touch()
    with pytest.raises(NotAPedictlDatabase, match="empty file"):
        Store.open(path, create=False)
    assert path.stat().st_size == 0
    with Store.open(path) as s:  # a writer treats it as a new database
        assert s.list_runs() == []


def test_missing_file_readonly_is_not_created(tmp_path: Path) -> None:
    path = tmp_path / "absent.db"
    with pytest.raises(DatabaseNotFound, match="absent.db"):
        Store.open(path, create=False)
    assert not path.exists()


def test_unwritable_locations(tmp_path: Path) -> None:
    missing_dir = tmp_path / "no" / "such" / "dir" / "trials.db"
    with pytest.raises(DatabaseUnwritable) as err:
        Store.open(missing_dir)
    assert str(missing_dir) in str(err.value) and "\n" not in str(err.value)

    a_file = tmp_path / "plain.txt"
    a_file.write_text("x")
    with pytest.raises(DatabaseUnwritable, match="plain.txt"):
        Store.open(a_file / "trials.db")

    with pytest.raises(NotAPedictlDatabase, match="directory"):
        Store.open(tmp_path)


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="root ignores directory permissions")
def test_read_only_directory(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(DatabaseUnwritable, match="not writable") as err:
            Store.open(ro / "trials.db")
        assert str(ro / "trials.db") in str(err.value)
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


# --------------------------------------------------------------------------- codec


def test_codec_round_trip_is_bit_exact() -> None:
    n = 257
    rng = np.random.default_rng(3)
    specials = np.array([np.nan, -0.0, np.inf, -np.inf, 5e-324, np.finfo(np.float64).max])
    f64 = rng.standard_normal(n)
    f64[: len(specials)] = specials
    f64.view(np.uint64)[10] = 0x7FF8_0000_DEAD_BEEF  # a NaN with a payload survives too
    traj = Trajectory([
        Channel("t", "s", np.arange(n) * 1e-3),
        Channel("x", "m", f64),
        Channel("tau", "N*m", rng.standard_normal(n).astype(np.float32)),
        Channel("half", "", rng.standard_normal(n).astype(np.float16)),
        Channel("contact", "bool", rng.random(n) < 0.5),
        Channel("mode", "", rng.integers(-3, 3, n).astype(np.int8)),
        Channel("count", "", rng.integers(0, 60000, n).astype(np.uint16)),
        Channel("tick", "", np.arange(n, dtype=np.int64) * 10**12),
        Channel("big_endian", "m", rng.standard_normal(n).astype(">f8")),
    ])
    name, meta, blob = codec.encode(traj)
    assert name == codec.CODEC_NAME
    assert meta[2] == {"name": "tau", "unit": "N*m", "dtype": "float32"}
    back = codec.decode(meta, blob, n)
    for a, b in zip(traj.channels, back.channels):
        assert b.data.dtype == a.data.dtype.newbyteorder("=")  # native order on the way back
        assert b.data.flags.writeable
        assert a.data.astype(b.data.dtype).tobytes() == b.data.tobytes(), a.name


def test_codec_v1_blobs_still_decode_and_v2_is_smaller() -> None:
    import zlib

    n = 2000
    t = np.arange(n) * 1e-3
    traj = Trajectory([Channel("t", "s", t), Channel("z", "m", 0.2 + 0.05 * np.sin(8 * t)),
                       Channel("mode", "", (t > 0.5).astype(np.int8)), Channel("f", "N", np.float32(9.81) * t.astype(np.float32))])
    # A blob as the v1 codec wrote it (the arrays as they are, zlib level 6).
    v1 = zlib.compress(b"".join(c.data.astype(c.data.dtype.newbyteorder("<")).tobytes() for c in traj.channels), 6)
    meta = [{"name": c.name, "unit": c.unit, "dtype": c.data.dtype.name} for c in traj.channels]
    assert_same_trajectory(codec.decode(meta, v1, n, codec="zlib-le-v1"), traj)
    name, meta2, v2 = codec.encode(traj)
    assert name == "zlib-shuffle-le-v2" and meta2 == meta
    assert_same_trajectory(codec.decode(meta2, v2, n, codec=name), traj)
    assert len(v2) < len(v1)  # the byte shuffle is what smooth signals compress on
    with pytest.raises(codec.CodecError, match="unknown trajectory codec"):
        codec.decode(meta, v1, n, codec="lz4-v9")


def test_codec_big_trajectory() -> None:
    # ~20 s at 1 kHz with 120 channels (9 body channels + 111 float32 ones): 2.4 M samples,
    # 9.96 MB raw. Measured: blob 8.67 MB (noisy float mantissas barely compress), encode
    # ~0.35 s, decode ~0.05 s. All-float64 with 120 channels: 19.2 MB -> 18.1 MB, ~0.6 s.
    traj = make_trajectory(20_000, n_extra=111)
    assert len(traj.channels) == 120 and len(traj) * len(traj.channels) == 2_400_000
    _, meta, blob = codec.encode(traj)
    raw = sum(c.data.nbytes for c in traj.channels)
    assert len(blob) < raw
    assert_same_trajectory(codec.decode(meta, blob, len(traj)), traj)


def test_codec_refuses_bad_input() -> None:
    ok = np.zeros(5)
    with pytest.raises(codec.CodecError, match="samples"):
        codec.encode(Trajectory([Channel("a", "", ok), Channel("b", "", np.zeros(4))]))
    with pytest.raises(codec.CodecError, match="1-D"):
        codec.encode(Trajectory([Channel("a", "", np.zeros((5, 2)))]))
    with pytest.raises(codec.CodecError, match="dtype"):
        codec.encode(Trajectory([Channel("a", "", np.array(["x"] * 5))]))
    with pytest.raises(codec.CodecError, match="twice"):
        codec.encode(Trajectory([Channel("a", "", ok), Channel("a", "", ok)]))
    _, meta, blob = codec.encode(Trajectory([Channel("a", "m", ok)]))
    with pytest.raises(codec.CodecError, match="metadata says"):
        codec.decode(meta, blob, 6)
    with pytest.raises(codec.CodecError, match="corrupt"):
        codec.decode(meta, blob[:-3], 5)
    with pytest.raises(codec.CodecError, match="unknown trajectory codec"):
        codec.decode(meta, blob, 5, codec="zstd-v9")
    assert len(codec.decode(*codec.encode(Trajectory([]))[1:], 0).channels) == 0
