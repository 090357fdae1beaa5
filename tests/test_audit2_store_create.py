"""A new SQLite database appears whole or not at all: the schema is built in a temporary file
beside the target and renamed into place, so an interrupt (SIGTERM while the database is being
created) leaves nothing a reader would call "no pedictl tables"."""

from __future__ import annotations

from pathlib import Path

import pytest

from pedictl.store import writer
from pedictl.store.reader import DatabaseNotFound, SqliteReader
from pedictl.store.writer import Store


def test_an_interrupt_while_creating_leaves_no_database(tmp_path: Path, monkeypatch) -> None:
    db = tmp_path / "t.db"
    real = writer._create_at_head

    def interrupted(conn) -> None:
        real(conn)
        raise KeyboardInterrupt("SIGTERM")  # as if the signal landed before the commit

    monkeypatch.setattr(writer, "_create_at_head", interrupted)
    with pytest.raises(KeyboardInterrupt):
        Store.open(db, create=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no stub, no temporary file
    with pytest.raises(DatabaseNotFound):
        SqliteReader.open(db)
    monkeypatch.setattr(writer, "_create_at_head", real)
    with Store.open(db, create=True) as s:  # the next writer creates it as if nothing happened
        assert s.list_runs() == []
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith("t.db")) == []


def test_an_empty_file_is_replaced_and_an_existing_database_kept(tmp_path: Path) -> None:
    from factories import fill_store

    empty = tmp_path / "empty.db"
    empty.touch()
    with Store.open(empty, create=True) as s:
        assert s.list_runs() == []
    db = tmp_path / "t.db"
    with Store.open(db, create=True) as s:
        fill_store(s, n_ticks=5)
        n = len(s.list_runs())
    with Store.open(db, create=True) as s:
        assert len(s.list_runs()) == n > 0
    with SqliteReader.open(db) as r:
        assert len(r.list_runs()) == n
