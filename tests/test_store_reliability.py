"""The store against bad input and hard conditions: strict JSON, corrupt values, huge ids,
bad URLs, in-memory URLs, read-only files and directories, concurrent creation, the 0001 ->
0002 migration, abandoned runs and duplicate trial keys. No physics."""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import shutil
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
import sqlalchemy as sa

from factories import make_run_info, make_trial_record
from pedictl.store import writer as store_mod
from pedictl.records import Outcome, RunStatus
from pedictl.store.writer import (
    BadDatabaseURL,
    DatabaseError,
    RunNotFound,
    Store,
    TrialNotFound,
    database_files,
    is_in_memory,
    run_state,
)


@pytest.fixture
def db_path(tmp_path: Path) -> Path:
    return tmp_path / "trials.db"


# --------------------------------------------------------------------------- strict JSON


def test_non_finite_values_are_stored_as_strict_json(db_path: Path) -> None:
    import numpy as np

    with Store.open(db_path) as s:
        info = make_run_info()
        info.config["friction"] = float("nan")
        rid = s.begin_run(info)
        rec = make_trial_record()
        rec.params["draws"] = {"x": float("inf"), "y": np.float64("nan"), "z": [1.0, -math.inf]}
        rec.transitions[0].state["z"] = float("nan")
        tid = s.save_trial(rid, rec)
        detail = s.get_trial(tid)
    assert detail.params["draws"] == {"x": None, "y": None, "z": [1.0, None]}
    con = sqlite3.connect(db_path)
    texts = [r[0] for r in con.execute("SELECT params FROM trials")]
    texts += [r[0] for r in con.execute("SELECT config FROM runs")]
    texts += [r[0] for r in con.execute("SELECT state FROM transitions")]
    con.close()
    for text in texts:  # json.loads with no NaN/Infinity tokens accepted
        json.loads(text, parse_constant=lambda c: pytest.fail(f"invalid JSON token {c}"))


def test_corrupt_json_in_the_database_is_one_line_not_a_traceback(db_path: Path) -> None:
    with Store.open(db_path) as s:
        rid = s.begin_run(make_run_info())
        tid = s.save_trial(rid, make_trial_record())
    con = sqlite3.connect(db_path)
    con.execute("UPDATE trials SET params = '{bad' WHERE id = ?", (tid,))
    con.commit()
    con.close()
    with Store.open(db_path, create=False) as s:
        assert len(s.list_trials()) == 1  # listing does not parse params
        with pytest.raises(DatabaseError, match="corrupt") as err:
            s.get_trial(tid)
        assert "\n" not in str(err.value)


# --------------------------------------------------------------------------- ids


@pytest.mark.parametrize("bad", [2**63, 2**70, -1])
def test_ids_beyond_64_bits_are_not_found(db_path: Path, bad: int) -> None:
    with Store.open(db_path) as s:
        s.begin_run(make_run_info())
        with pytest.raises(TrialNotFound):
            s.get_trial(bad)
        with pytest.raises(TrialNotFound):
            s.get_trajectory(bad)
        with pytest.raises(RunNotFound):
            s.get_run(bad)
        with pytest.raises(RunNotFound):
            s.list_trials(run_id=bad)


# --------------------------------------------------------------------------- URLs


@pytest.mark.parametrize("db", ["", ":memory:", "sqlite://", "sqlite:///:memory:",
                                "sqlite:///file::memory:?cache=shared"])
def test_in_memory_urls_are_recognised(db: str) -> None:
    assert is_in_memory(db)


@pytest.mark.parametrize("db", ["t.db", "sqlite:///t.db", "[x].db", "postgresql://h/db"])
def test_file_and_server_urls_are_not_in_memory(db: str) -> None:
    assert not is_in_memory(db)


def test_bad_urls_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(BadDatabaseURL, match="unknown kind of database"):
        Store.open("foo://bar")
    with pytest.raises(BadDatabaseURL):
        Store.open("postgresql://[::1/x")
    try:
        import psycopg  # noqa: F401
    except ImportError:
        with pytest.raises(DatabaseError, match="driver 'psycopg' is not installed") as err:
            Store.open("postgresql+psycopg://u@127.0.0.1:1/x")
        assert "\n" not in str(err.value)


def test_paths_with_brackets_are_plain_files(tmp_path: Path) -> None:
    path = tmp_path / "a[1]" / "[b].db"
    path.parent.mkdir()
    with Store.open(path) as s:
        s.begin_run(make_run_info())
    with Store.open(path, create=False) as s:
        assert len(s.list_runs()) == 1


def test_database_files_lists_the_wal_and_shm_files(tmp_path: Path) -> None:
    path = tmp_path / "t.db"
    assert Path(f"{path}-wal") in database_files(path)
    assert database_files("sqlite://") == [] and database_files("postgresql://h/d") == []


# --------------------------------------------------------------------------- read-only


def _fill(path: Path) -> int:
    with Store.open(path) as s:
        rid = s.begin_run(make_run_info())
        s.save_trial(rid, make_trial_record())
        s.end_run(rid, RunStatus.COMPLETED, time.time())
    return rid


def test_read_only_database_file_can_be_read(tmp_path: Path) -> None:
    path = tmp_path / "t.db"
    _fill(path)
    path.chmod(0o444)
    try:
        if os.geteuid() != 0:  # root may write anyway; the read path is what is tested
            assert not os.access(path, os.W_OK)
        with Store.open(path, create=False) as s:
            assert len(s.list_trials()) == 1
    finally:
        path.chmod(0o644)


def test_read_only_directory_can_be_read(tmp_path: Path) -> None:
    """A WAL database on a read-only file system (no -shm can be made): reads still work.

    As root, permissions do not bind, so the directory is a read-only tmpfs mount in a
    private mount namespace (``unshare -m``); as another user, a chmod'ed directory."""
    src = tmp_path / "t.db"
    _fill(src)
    script = (
        "import sys; from pedictl.store.writer import Store\n"
        "with Store.open(sys.argv[1], create=False) as s:\n"
        "    print(len(s.list_trials()), s.get_trial(1).params['object'])\n"
    )
    if os.geteuid() == 0:
        if shutil.which("unshare") is None:
            pytest.skip("needs unshare(1) to make a read-only mount as root")
        ro = tmp_path / "ro"
        ro.mkdir()
        cmd = (f"mount -t tmpfs -o size=8m tmpfs {ro} && cp {src} {ro}/t.db && "
               f"mount -o remount,ro {ro} && {sys.executable} -c \"$0\" {ro}/t.db")
        res = subprocess.run(["unshare", "-m", "sh", "-c", cmd, script], capture_output=True,
                             text=True, timeout=60)
        if "mount" in res.stderr and res.returncode != 0 and "Traceback" not in res.stderr:
            pytest.skip(f"cannot mount here: {res.stderr.strip()}")
    else:
        ro = tmp_path / "ro"
        ro.mkdir()
        shutil.copy(src, ro / "t.db")
        ro.chmod(0o555)
        try:
            res = subprocess.run([sys.executable, "-c", script, str(ro / "t.db")],
                                 capture_output=True, text=True, timeout=60)
        finally:
            ro.chmod(0o755)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[0] == "1"


# --------------------------------------------------------------------------- concurrency


def _create_and_write(path: str, q: "mp.Queue[str]") -> None:
    try:
        with Store.open(path) as s:
            rid = s.begin_run(make_run_info())
            s.save_trial(rid, make_trial_record())
        q.put("ok")
    except Exception as exc:  # reported to the parent
        q.put(f"{type(exc).__name__}: {exc}")


def test_concurrent_creation_of_a_new_database_waits_instead_of_failing(db_path: Path) -> None:
    ctx = mp.get_context("spawn")
    q: mp.Queue[str] = ctx.Queue()
    procs = [ctx.Process(target=_create_and_write, args=(str(db_path), q)) for _ in range(4)]
    for p in procs:
        p.start()
    results = [q.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    assert results == ["ok"] * 4
    with Store.open(db_path, create=False) as s:
        assert len(s.list_runs()) == 4 and len(s.list_trials()) == 4


def test_migrations_take_the_write_lock_first(db_path: Path, monkeypatch) -> None:
    """The migration's transaction is BEGIN IMMEDIATE (a deferred BEGIN fails at once with
    "database is locked" when another process is creating the same file)."""
    seen: list[str] = []
    real = store_mod._make_engine

    def spying(*a, **kw):
        eng = real(*a, **kw)
        sa.event.listen(eng, "before_cursor_execute",
                        lambda conn, cur, statement, *rest: seen.append(statement.strip()))
        return eng

    monkeypatch.setattr(store_mod, "_make_engine", spying)
    with Store.open(db_path) as s:
        assert s.list_runs() == []
    first_ddl = next(i for i, st in enumerate(seen) if st.upper().startswith("CREATE"))
    begins = [st.upper() for st in seen[:first_ddl] if st.upper().startswith("BEGIN")]
    assert begins and begins[-1] == "BEGIN IMMEDIATE", seen[:first_ddl]


# --------------------------------------------------------------------------- migration 0002


def test_upgrade_from_0001_keeps_every_row_and_backfills_keys(db_path: Path) -> None:
    from alembic import command

    with store_mod.schema_dir() as d:
        eng = sa.create_engine(f"sqlite:///{db_path}")
        with eng.begin() as conn:
            command.upgrade(store_mod._alembic_config(d, conn), "pedictl_0001")
            conn.exec_driver_sql("PRAGMA foreign_keys = ON")
        eng.dispose()
    # Fill at revision 0001 by hand: one run, one trial with a metric and a trajectory.
    con = sqlite3.connect(db_path)
    con.execute("INSERT INTO runs VALUES (1, 'cmd', 'hop-level', 'pybullet', 5, 1, '{}', "
                "'abc', '{}', NULL, 'h', 1.0, 2.0, 'completed')")
    con.execute("INSERT INTO trials VALUES (1, 1, 'hop-level', 'pybullet', 0, 77, 'success', "
                "'', 1.0, 1.0, 1.0, '{}', 0)")
    con.execute("INSERT INTO metrics VALUES (1, 'm', 1.5)")
    con.execute("INSERT INTO trajectories VALUES (1, 'c', 0, '[]', x'00')")
    con.commit()
    con.close()
    with Store.open(db_path) as s:
        assert s.revision == store_mod.known_revisions()[0]
        t = s.list_trials()[0]
        assert t.config_hash == "abc" and t.cell == 0
        assert s.get_trial(1).metrics == {"m": 1.5}
    con = sqlite3.connect(db_path)
    assert con.execute("SELECT count(*) FROM trajectories").fetchone()[0] == 1
    con.close()


# --------------------------------------------------------------------------- liveness


def test_a_running_run_of_a_dead_process_is_abandoned() -> None:
    host = socket.gethostname()
    now = time.time()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    assert run_state("running", host, dead.pid, now, now, now) == "abandoned"
    assert run_state("running", host, os.getpid(), now, now, now) == "running"
    # Another machine: only its silence tells.
    assert run_state("running", "elsewhere", 1, now - 10, now - 10, now) == "running"
    assert run_state("running", "elsewhere", 1, now - 1e4, now - 1e4, now) == "abandoned"
    assert run_state("completed", host, dead.pid, now, now, now) == "completed"


def test_runs_record_pid_host_and_heartbeat(db_path: Path) -> None:
    with Store.open(db_path) as s:
        rid = s.begin_run(make_run_info())
        r = s.get_run(rid)
        assert r.pid == os.getpid() and r.heartbeat_at is not None
        assert r.shown_status == "running"
        s.heartbeat(rid, at=r.heartbeat_at + 5)
        assert s.get_run(rid).heartbeat_at == pytest.approx(r.heartbeat_at + 5)
        info = make_run_info()
        info.host = socket.gethostname()
        rid2 = s.begin_run(info, pid=2**22 + 12345)  # no such process (above pid_max)
        info = s.get_run(rid2)
    if not store_mod._pid_alive(2**22 + 12345):
        assert info.shown_status == "abandoned" and info.abandoned


# --------------------------------------------------------------------------- trial keys


def test_count_unique_counts_each_key_once(db_path: Path) -> None:
    with Store.open(db_path) as s:
        for _ in range(2):  # the same run twice: same seeds, same config hash
            rid = s.begin_run(make_run_info(seed=3))
            for i, oc in enumerate([Outcome.SUCCESS, Outcome.FAILURE]):
                s.save_trial(rid, make_trial_record(index=i, outcome=oc, seed=10 + i),
                             config_hash="h1")
            s.end_run(rid, RunStatus.COMPLETED, time.time())
        rid = s.begin_run(make_run_info(seed=3))  # a different configuration: not a copy
        s.save_trial(rid, make_trial_record(index=0, seed=10), config_hash="h2")
        g1, g2 = s.count_unique()  # another configuration is another experiment: not pooled
    assert (g1.config_hash, g2.config_hash) == ("h1", "h2")
    assert g1.counts == {Outcome.SUCCESS: 1, Outcome.FAILURE: 1} and g2.counts == {Outcome.SUCCESS: 1}
    assert g1.duplicates == 2 and g2.duplicates == 0
    assert g1.unfinished_runs == [] and g2.unfinished_runs == [3]  # the last run was never ended


def test_a_live_robots_same_seed_trials_each_count_but_an_import_twice_counts_once(db_path: Path) -> None:
    """On the robot the same seed gives a new physical trial: two same-seed hardware runs are
    one configuration of four trials, not two and two duplicates. The same log imported twice
    is the same data (its seed is the log's hash): counted once."""
    with Store.open(db_path) as s:
        for command in ("pedictl run hop-level --backend hardware --robot udp://r:1 --yes --seed 3",) * 2 + (
                "pedictl import lab.csv --case hop-level --backend hardware",) * 2:
            info = make_run_info(backend="hardware", seed=3)
            info.command = command
            rid = s.begin_run(info)
            for i in range(2):
                s.save_trial(rid, make_trial_record(backend="hardware", index=i, seed=10 + i),
                             config_hash="live" if "run" in command else "log")
            s.end_run(rid, RunStatus.COMPLETED, time.time())
        live, log = s.count_unique()
    assert live.config_hash == "live" and live.counts == {Outcome.SUCCESS: 4} and live.duplicates == 0
    assert log.config_hash == "log" and log.counts == {Outcome.SUCCESS: 2} and log.duplicates == 2
