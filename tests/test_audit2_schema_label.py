"""A database whose version label (alembic_version) disagrees with its tables is named as
such in one line (exit 3), before anything is changed: not "duplicate column name: pid" from a
migration half-way, nor "no such column" from a read."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
import sqlalchemy as sa
from click.testing import CliRunner

from factories import fill_store
from pedictl.cli.main import cli
from pedictl.store import writer as store_mod
from pedictl.store.reader import SchemaMismatch, SqliteReader
from pedictl.store.writer import Store


def _relabel(db: Path, rev: str) -> None:
    con = sqlite3.connect(db)
    con.execute("UPDATE alembic_version SET version_num = ?", (rev,))
    con.commit()
    con.close()


def test_tables_at_head_labelled_0001_are_refused_in_one_line(tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    with Store.open(db) as s:
        fill_store(s, n_ticks=5)
    _relabel(db, "pedictl_0001")
    before = db.read_bytes()
    with pytest.raises(SchemaMismatch) as exc:
        Store.open(db, create=True)
    msg = str(exc.value)
    assert "version label says schema revision 'pedictl_0001'" in msg and "runs.pid exists" in msg, msg
    assert db.read_bytes() == before  # nothing was changed
    for args in (["run", "hop-level", "--trials", "1"], ["runs"], ["report"]):
        res = CliRunner().invoke(cli, [*args, "--db", str(db)])
        assert res.exit_code == 3, (args, res.output)
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and "version label says" in lines[0] and "duplicate column" not in lines[0], lines


def test_tables_at_0001_labelled_head_are_refused_in_one_line(tmp_path: Path) -> None:
    from alembic import command

    db = tmp_path / "t.db"
    with store_mod.schema_dir() as d:
        eng = sa.create_engine(f"sqlite:///{db}")
        with eng.begin() as conn:
            command.upgrade(store_mod._alembic_config(d, conn), "pedictl_0001")
        eng.dispose()
    _relabel(db, store_mod.known_revisions()[0])
    with pytest.raises(SchemaMismatch, match=r"lack runs\.pid \(added by 'pedictl_0002'\)"):
        SqliteReader.open(db)
    with pytest.raises(SchemaMismatch, match="lack runs.pid"):
        Store.open(db, create=False)
