"""A trial database named by the user (a file path or a URL), opened for reading.

Above both sides of the store: a file path goes to :class:`pedictl.store.reader.SqliteReader`
(the standard library's sqlite3, no SQLAlchemy import), anything else to
:class:`pedictl.store.writer.Store`, imported only then.
"""

from __future__ import annotations

import os
from pathlib import Path

from pedictl.store.reader import ReadQueries, SqliteReader, sqlite_files


def _is_file_path(db: str | os.PathLike[str]) -> bool:
    """Whether ``db`` names a database file (not a URL, nor an in-memory name)."""
    text = os.fspath(db)
    return isinstance(db, os.PathLike) or bool(text and text != ":memory:" and "://" not in text
                                               and not text.startswith("file:"))


def database_files(db: str | os.PathLike[str]) -> list[Path]:
    """The files of a file-backed SQLite database, for refusing to overwrite them; [] for any
    other kind of database (a URL is parsed by :func:`pedictl.store.writer.database_files`)."""
    if _is_file_path(db):
        return sqlite_files(Path(db))
    from pedictl.store.writer import database_files as of_url  # SQLAlchemy parses the URL

    return of_url(db)


def open_reader(db: str | os.PathLike[str]) -> ReadQueries:
    """The trial database ``db`` opened for reading only: a file path through
    :class:`SqliteReader` (no SQLAlchemy import), a URL (or an in-memory name) through
    ``Store.open(db, create=False)``. Raises the errors of :meth:`pedictl.store.writer.Store.open`."""
    if _is_file_path(db):
        return SqliteReader.open(db)
    from pedictl.store.writer import Store  # SQLAlchemy: imported for a URL only

    return Store.open(db, create=False)
