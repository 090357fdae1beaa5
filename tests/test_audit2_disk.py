"""A full disk is called a full disk, naming the database (SQLite says "database or disk is
full", or only "disk I/O error" when its -wal/-shm cannot grow); reading a database whose file
may not be written leaves no read-only -wal/-shm files in the way of its next writer."""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path

import pytest
import sqlalchemy as sa

from factories import fill_store, make_trial_record
from pedictl.store import reader
from pedictl.store.reader import DatabaseError, SqliteReader, TrialNotSaved
from pedictl.store.writer import Store, _translate_errors


def test_sqlite_full_while_saving_a_trial_says_the_disk_is_full(tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    with Store.open(db) as s:
        ids = fill_store(s, n_ticks=10)
        run_id = ids["run_ids"][0]
        pages = sqlite3.connect(db).execute("PRAGMA page_count").fetchone()[0]
        # No room for one more page: SQLITE_FULL, as on a full disk.
        sa.event.listen(s.engine, "connect",
                        lambda con, _rec: con.execute(f"PRAGMA max_page_count = {pages}"))
        s.engine.dispose()
        n = len(s.list_trials())
        with pytest.raises(TrialNotSaved) as exc:
            s.save_trial(run_id, make_trial_record(index=999, n_ticks=3000))
    msg = str(exc.value)
    assert f"database {db}: the disk is full (SQLITE_FULL/ENOSPC" in msg, msg
    assert "\n" not in msg
    with Store.open(db, create=False) as s:
        assert len(s.list_trials()) == n  # nothing recorded was lost


class _NoRoom:
    f_bavail, f_frsize = 3, 4096


@pytest.mark.parametrize("side", ["reader", "writer"])
def test_a_disk_io_error_on_a_full_file_system_says_the_disk_is_full(tmp_path: Path, monkeypatch, side) -> None:
    monkeypatch.setattr(os, "statvfs", lambda _p: _NoRoom())
    shown = str(tmp_path / "t.db")
    if side == "reader":
        err = reader._sqlite_error(shown, sqlite3.OperationalError("disk I/O error"))
    else:
        with pytest.raises(DatabaseError) as exc, _translate_errors(shown):
            raise sa.exc.OperationalError("BEGIN IMMEDIATE", {}, sqlite3.OperationalError("disk I/O error"))
        err = exc.value
    assert str(err).startswith(f"database {shown}: the disk is full")
    assert f"12 KiB free in {tmp_path}" in str(err)


def test_a_disk_io_error_with_room_to_spare_stays_an_io_error(tmp_path: Path) -> None:
    err = reader._sqlite_error(str(tmp_path / "t.db"), sqlite3.OperationalError("disk I/O error"))
    assert str(err) == f"database {tmp_path / 't.db'}: disk I/O error"


def test_reading_an_unwritable_file_leaves_no_wal_or_shm(tmp_path: Path, monkeypatch) -> None:
    db = tmp_path / "t.db"
    with Store.open(db) as s:
        fill_store(s, n_ticks=5)
        n = len(s.list_runs())
    db.chmod(0o444)
    try:
        # As a user who may not write the file (root may write any: the check is what says so).
        monkeypatch.setattr(reader, "_writable_sqlite_file", lambda _p: False)
        with SqliteReader.open(db) as r:
            assert len(r.list_runs()) == n
        con = reader._readonly_creator(db, str(db))()
        assert con.execute("SELECT count(*) FROM runs").fetchone()[0] == n
        con.close()
        assert sorted(p.name for p in tmp_path.iterdir()) == ["t.db"]
    finally:
        db.chmod(0o644)
    monkeypatch.undo()
    with Store.open(db) as s:  # the next writer
        fill_store(s, n_ticks=5)
        assert len(s.list_runs()) == 2 * n
