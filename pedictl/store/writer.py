"""The trial database: SQLAlchemy 2 models and the :class:`Store` that reads and writes them.

Layout (see ``trials.db-schema/schema.sql`` for the exact DDL):

- ``runs``: one row per campaign (provenance: command, resolved config and its hash, package
  versions, git commit, host, start/end times [unix s], status).
- ``trials``: one row per trial, scalar columns only; index on (case, backend, outcome).
- ``metrics``: one row per scalar metric of a trial (never one row per sample).
- ``transitions`` / ``predictions``: the hybrid-mode switches and the reset-map predictions,
  each tagged with the behavior segment it belongs to.
- ``segments``: a trial's behavior segments (a task chains behaviors in one world, each judged
  on its own span): name, span [s], outcome (``not_reached`` after a failed one) and reason.
  A single behavior is one segment spanning the trial. A segment's metrics are the trial's
  metrics prefixed by its name (``dismount.front_hip_peak_m``) when the trial has several.
- ``trajectories``: each trial's recorded channels as ONE compressed blob
  (:mod:`pedictl.store.codec`) with the channel names, units and dtypes beside it.

The schema is managed by Alembic (revisions in ``trials.db-schema/versions``, shipped as the
package ``pedictl._schema``); a database is recognised as pedictl's by its ``alembic_version``
table holding one of our revision ids (all prefixed ``pedictl_``).

Everything here works from Python without the CLI; failures are the small named exceptions
of :mod:`pedictl.store.reader` (all subclasses of :class:`StoreError`), each with a one-line
message. The reads themselves are written once there, as plain SQL (:class:`ReadQueries`):
:class:`Store` runs them through SQLAlchemy, the read commands through ``sqlite3`` for a file.
"""

from __future__ import annotations

import contextlib
import enum
import json
import math
import os
import socket
import stat
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy import event
from sqlalchemy.engine import URL, Engine, make_url
from sqlalchemy.pool import NullPool, StaticPool

from pedictl.records import Outcome, RunInfo, RunStatus, SegmentRecord, TrialRecord

# The read side (queries, their results, the errors, the SQLite file checks) lives in
# pedictl.store.reader, which imports no SQLAlchemy; re-exported here as the store's own API.
from pedictl.store.reader import (  # noqa: F401  (re-exports)
    HEARTBEAT_STALE_S,
    MAX_ID,
    PG_CONNECT_TIMEOUT_S,
    REVISION_PREFIX,
    SQLITE_BUSY_TIMEOUT_MS,
    SQLITE_HEADER,
    TASK_SEGMENT,
    BadDatabaseURL,
    CorruptValue,
    DatabaseError,
    DatabaseNotFound,
    DatabaseUnwritable,
    NoTrajectory,
    NotAPedictlDatabase,
    OutcomeCount,
    ReadQueries,
    RunNotFound,
    RunSummary,
    SchemaMismatch,
    SchemaOutdated,
    SchemaTooNew,
    SqliteReader,
    StoreError,
    TrialDetail,
    TrialNotFound,
    TrialNotSaved,
    TrialSummary,
    UniqueCounts,
    _check_id,
    _Identity,
    _json_loads,
    _one_line,
    _pid_alive,
    _precheck_sqlite_file,
    _READONLY_HINTS,
    _readonly_creator,
    _writable_sqlite_file,
    check_ours,
    check_readable,
    check_schema_matches,
    disk_full_message,
    identify,
    known_revisions,
    run_state,
    schema_dir,
    sqlite_files,
    trial_groups,
)


# --------------------------------------------------------------------------- models


def _json_default(obj: Any) -> Any:
    """JSON fallback for what the runner naturally puts in params/config: numpy scalars and
    arrays, enums, paths. Anything else is a caller bug and raises TypeError."""
    import numpy as np  # local: only needed on this slow path

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, (Path, os.PathLike)):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serializable")


def _strict(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, +-inf) replaced by None, recursively.

    JSON has no spelling for them; Python's json would write the invalid tokens NaN and
    Infinity, which PostgreSQL's JSON type and every strict reader refuse. None (null) is
    what the scalar columns already store for NaN."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_strict(v) for v in obj]
    return obj


def _json_dumps(obj: Any) -> str:
    """Strict JSON text of a params/config/state value (see :func:`_strict`)."""
    # A first pass with the defaults turns numpy scalars/arrays into Python numbers.
    plain = json.loads(json.dumps(obj, default=_json_default, allow_nan=True))
    return json.dumps(_strict(plain), allow_nan=False)



def _enum_values(e: type[enum.Enum]) -> list[str]:
    return [m.value for m in e]


# Enums are stored by value ("success", not "SUCCESS") as VARCHAR + CHECK, readable in sqlite3.
_OutcomeType = sa.Enum(
    Outcome, name="outcome", native_enum=False, create_constraint=True,
    values_callable=_enum_values, length=16, validate_strings=True,
)
_RunStatusType = sa.Enum(
    RunStatus, name="run_status", native_enum=False, create_constraint=True,
    values_callable=_enum_values, length=16, validate_strings=True,
)


#: The schema (``metadata`` is what Alembic compares migrations against). SQLAlchemy Core
#: tables, not ORM classes: the writes are a few INSERT and UPDATE statements, and the ORM's
#: import and mapping would cost every ``pedictl run`` ~0.1 s for nothing.
metadata = sa.MetaData(
    naming_convention={
        "ix": "ix_%(table_name)s_%(column_0_N_name)s",
        "uq": "uq_%(table_name)s_%(column_0_N_name)s",
        "ck": "ck_%(table_name)s_%(constraint_name)s",
        "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
        "pk": "pk_%(table_name)s",
    }
)


def _col(name: str, type_: Any, nullable: bool = False, **kw: Any) -> sa.Column:
    return sa.Column(name, type_, nullable=nullable, **kw)


def _trial_fk() -> sa.Column:
    return sa.Column("trial_id", sa.Integer, sa.ForeignKey("trials.id", ondelete="CASCADE"), primary_key=True)


#: One campaign of trials started by one command. Times in unix seconds; ``ended_at`` NULL
#: while running. Liveness of the writer (revision 0002): its ``pid`` on ``host`` and the last
#: time it showed it was alive (``heartbeat_at``); a running run whose writer is gone is shown
#: as abandoned.
runs = sa.Table(
    "runs", metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    _col("command", sa.Text), _col("case", sa.String(200)), _col("backend", sa.String(50)),
    _col("seed", sa.BigInteger), _col("n_trials", sa.Integer), _col("config", sa.JSON),
    _col("config_hash", sa.String(64)), _col("versions", sa.JSON), _col("git_commit", sa.String(64), True),
    _col("host", sa.String(255)), _col("started_at", sa.Float), _col("ended_at", sa.Float, True),
    _col("status", _RunStatusType), _col("pid", sa.Integer, True), _col("heartbeat_at", sa.Float, True),
)

#: One trial: scalar columns only (metrics, transitions, ... live in child tables). ``idx``: its
#: 0-based position in its run; times [s] (started_at unix, duration wall, sim_time simulated);
#: ``n_ticks``: samples per channel, 0 without a trajectory. Revision 0002: ``cell``, the
#: campaign cell (case x overrides x backend), and ``config_hash``, sha256 of what determines
#: the trial but its seed and index; a trial's identity is (case, config_hash, seed, idx).
trials = sa.Table(
    "trials", metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("run_id", sa.Integer, sa.ForeignKey("runs.id", ondelete="CASCADE"), nullable=False),
    _col("case", sa.String(200)), _col("backend", sa.String(50)), _col("idx", sa.Integer),
    _col("seed", sa.BigInteger), _col("outcome", _OutcomeType), _col("reason", sa.Text),
    _col("started_at", sa.Float), _col("duration_s", sa.Float), _col("sim_time_s", sa.Float),
    _col("params", sa.JSON), _col("n_ticks", sa.Integer),
    _col("cell", sa.Integer, server_default=sa.text("0")), _col("config_hash", sa.String(64), True),
    sa.Index("ix_trials_case_backend_outcome", "case", "backend", "outcome"),
    sa.Index("ix_trials_case_config_hash_seed_idx", "case", "config_hash", "seed", "idx"),
    sa.UniqueConstraint("run_id", "idx"),  # a trial's index is its position in its run
)

#: One scalar metric of one trial (NaN is stored as NULL: SQLite has no NaN).
metrics = sa.Table(
    "metrics", metadata,
    _trial_fk(), sa.Column("name", sa.String(200), primary_key=True), _col("value", sa.Float, True),
    sa.Index("ix_metrics_name", "name"),
)

#: One hybrid-mode switch ``src -> dst`` fired by ``guard`` at ``t_s`` [s]; ``seq``: its order
#: in the trial; ``segment``: segments.seq (revision 0003).
transitions = sa.Table(
    "transitions", metadata,
    _trial_fk(), sa.Column("seq", sa.Integer, primary_key=True), _col("t_s", sa.Float),
    _col("src", sa.String(100)), _col("dst", sa.String(100)), _col("guard", sa.String(100)),
    _col("state", sa.JSON), _col("segment", sa.Integer, True),
)

#: A reset-map prediction and what the physics then did (``actual`` NULL if it never happened;
#: ``predicted`` NULL only for a NaN prediction). Values in SI units given by ``unit``.
predictions = sa.Table(
    "predictions", metadata,
    _trial_fk(), sa.Column("seq", sa.Integer, primary_key=True), _col("name", sa.String(200)),
    _col("t_s", sa.Float), _col("quantity", sa.String(200)), _col("unit", sa.String(50)),
    _col("predicted", sa.Float, True), _col("actual", sa.Float, True), _col("segment", sa.Integer, True),
)

SEGMENT_OUTCOMES = ("success", "failure", "truncated", "error", "not_reached")

#: One behavior's span of a trial (revision 0003): a task chains behaviors in one world and
#: judges each on its own segment; ``not_reached``: not run, an earlier one failed. ``t0_s`` /
#: ``t1_s`` [s] are NULL for a segment not reached.
segments = sa.Table(
    "segments", metadata,
    _trial_fk(), sa.Column("seq", sa.Integer, primary_key=True), _col("name", sa.String(100)),
    _col("behavior", sa.String(100)), _col("t0_s", sa.Float, True), _col("t1_s", sa.Float, True),
    _col("outcome", sa.String(16)), _col("reason", sa.Text),
    sa.CheckConstraint("outcome IN ('success', 'failure', 'truncated', 'error', 'not_reached')",
                       name="segment_outcome"),
)

#: A trial's recorded channels as one blob; ``channels`` = [{name, unit, dtype}, ...].
trajectories = sa.Table(
    "trajectories", metadata,
    _trial_fk(), _col("codec", sa.String(32)), _col("n_ticks", sa.Integer), _col("channels", sa.JSON),
    _col("data", sa.LargeBinary),
)


# --------------------------------------------------------------------------- schema files




def _alembic_config(script_location: Path, connection: sa.Connection | None = None) -> Any:
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(script_location))
    if connection is not None:
        cfg.attributes["connection"] = connection  # env.py migrates on this connection
    return cfg




def schema_sql() -> str:
    """Readable DDL of the schema the models define, as SQLite spells it (the content of
    ``trials.db-schema/schema.sql``; a test checks that file against a migrated database)."""
    from sqlalchemy.dialects import sqlite
    from sqlalchemy.schema import CreateIndex, CreateTable

    def ddl(element: Any) -> str:
        text = str(element.compile(dialect=sqlite.dialect())).strip()
        return "\n".join(line.rstrip() for line in text.splitlines()) + ";\n"

    out = [
        "-- pedictl trial database schema (SQLite), generated from the models in\n"
        "-- pedictl/store/writer.py.\n"
        "-- Regenerate with:\n"
        "--   python -c 'from pedictl.store.writer import schema_sql; print(schema_sql(), end=\"\")' \\\n"
        "--       > trials.db-schema/schema.sql\n"
        "-- A migrated database also holds Alembic's alembic_version table (one row: the revision\n"
        "-- id, prefixed pedictl_). Times are unix seconds [s]; enums are stored by value.\n"
    ]
    for table in metadata.sorted_tables:
        out.append(ddl(CreateTable(table)))
        for index in sorted(table.indexes, key=lambda i: i.name or ""):
            out.append(ddl(CreateIndex(index)))
    return "\n".join(out)


# --------------------------------------------------------------------------- opening


def _display(url_or_path: str | os.PathLike[str], url: URL) -> str:
    """How to name the database in messages: the path as given, or the URL sans password."""
    if isinstance(url_or_path, os.PathLike) or "://" not in str(url_or_path):
        return os.fspath(url_or_path)
    return url.render_as_string(hide_password=True)


def _to_url(url_or_path: str | os.PathLike[str]) -> URL:
    """A plain path becomes ``sqlite:///path``; anything with ``://`` is a SQLAlchemy URL.

    Raises :class:`BadDatabaseURL` for a URL that does not parse."""
    if isinstance(url_or_path, os.PathLike) or "://" not in str(url_or_path):
        # URL.create, not string formatting: paths may hold '?', '#', '%', '[', ']'.
        return URL.create("sqlite", database=os.fspath(url_or_path))
    try:
        return make_url(str(url_or_path))
    except (sa.exc.ArgumentError, ValueError) as exc:
        raise BadDatabaseURL(f"{url_or_path!s} is not a database URL ({_one_line(exc)})") from None


def is_in_memory(url_or_path: str | os.PathLike[str]) -> bool:
    """Whether ``url_or_path`` names an in-memory database, whose data dies with the
    process: ``''``, ``:memory:``, ``sqlite://``, ``sqlite:///:memory:``, ``mode=memory``."""
    return _is_sqlite_memory(_to_url(url_or_path))


def database_files(url_or_path: str | os.PathLike[str]) -> list[Path]:
    """The files of a file-backed SQLite database (the file, its -wal and -shm), for refusing
    to overwrite them; [] for any other kind of database."""
    path = _sqlite_file(_to_url(url_or_path))
    return [] if path is None else sqlite_files(path)


def _sqlite_file(url: URL) -> Path | None:
    """The database file of a file-backed SQLite URL; None for memory / URI / other backends."""
    if url.get_backend_name() != "sqlite":
        return None
    db = url.database
    if not db or db == ":memory:" or url.query.get("mode") == "memory":
        return None
    if db.startswith("file:") and _is_sqlite_memory(url):
        return None
    if db.startswith("file:") and str(url.query.get("uri", "")).lower() in ("true", "1"):
        # An SQLite URI names its file after "file:" (and "//" for an absolute path): checked
        # like a path, so that a read command never creates it.
        path = db[5:].split("?", 1)[0].split("#", 1)[0]
        return Path(path[2:] if path.startswith("//") else path) if path else None
    return Path(db)  # without uri=true, "file:x.db" is a file of that very name


def _is_sqlite_memory(url: URL) -> bool:
    if url.get_backend_name() != "sqlite":
        return False
    db = url.database or ""
    return (not db or db == ":memory:" or url.query.get("mode") == "memory"
            or (db.startswith("file:") and ("mode=memory" in db or db.startswith("file::memory:"))))




def _install_sqlite_pragmas(engine: Engine, *, wal: bool, query_only: bool) -> None:
    """Per-connection SQLite settings, applied by a connect listener to every new connection.

    WAL lets readers (report, show) run while the runner writes; the busy timeout makes a
    connection wait for the lock instead of failing at once. SQLAlchemy, not the sqlite3
    module, emits BEGIN, so every transaction (DDL included) is a real one.
    """

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn: Any, _record: Any) -> None:
        dbapi_conn.isolation_level = None  # sqlite3 module: stop emitting its own BEGINs
        cur = dbapi_conn.cursor()
        try:
            cur.execute(f"PRAGMA busy_timeout = {SQLITE_BUSY_TIMEOUT_MS}")
            cur.execute("PRAGMA foreign_keys = ON")
            if wal:
                cur.execute("PRAGMA journal_mode = WAL")
            if query_only:
                cur.execute("PRAGMA query_only = ON")  # enforce "read commands never write"
        finally:
            cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: sa.Connection) -> None:
        # Writers take the write lock up front (waiting up to the busy timeout) rather than
        # upgrading a read transaction later, which in WAL mode fails at once if it is stale.
        write = conn.get_execution_options().get("pedictl_write", False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if write else "BEGIN")


_DRIVER_HINTS = {"psycopg": "pip install 'psycopg[binary]'", "psycopg2": "pip install psycopg2-binary"}


def _make_engine(url: URL, *, wal: bool, query_only: bool, probe: bool = False,
                 shown: str = "", readonly_file: Path | None = None) -> Engine:
    """An engine for ``url``; ``readonly_file``: open that SQLite file through a read-only
    URI (``mode=ro``, or ``immutable=1`` where SQLite cannot make its -shm file) so that a
    read-only file or directory can still be read.

    Raises :class:`BadDatabaseURL` for an unknown kind of database and :class:`DatabaseError`
    for a driver that is not installed, each one line."""
    kwargs: dict[str, Any] = {"json_serializer": _json_dumps, "json_deserializer": _json_loads}
    is_sqlite = url.get_backend_name() == "sqlite"
    if _is_sqlite_memory(url):
        # One shared connection, or each checkout would see a fresh empty in-memory database.
        kwargs["poolclass"] = StaticPool
        kwargs["connect_args"] = {"check_same_thread": False}
    elif probe:
        kwargs["poolclass"] = NullPool
    if readonly_file is not None:
        kwargs["creator"] = _readonly_creator(readonly_file, shown)
        kwargs.setdefault("poolclass", sa.pool.QueuePool)
    if url.get_backend_name() == "postgresql" and url.get_driver_name() in ("psycopg", "psycopg2"):
        # An unreachable host fails in seconds, not after the OS's TCP timeout; read commands
        # run in read-only transactions (the server enforces "read commands never write").
        args: dict[str, Any] = {"connect_timeout": PG_CONNECT_TIMEOUT_S}
        if query_only:
            args["options"] = "-c default_transaction_read_only=on"
        kwargs["connect_args"] = args
    try:
        engine = sa.create_engine(url, **kwargs)
    except sa.exc.NoSuchModuleError:
        raise BadDatabaseURL(
            f"{shown or url}: unknown kind of database {url.drivername!r} "
            f"(use a file path, sqlite:///PATH or postgresql+psycopg://USER@HOST/DB)") from None
    except ImportError as exc:
        mod = getattr(exc, "name", None) or str(exc)
        hint = _DRIVER_HINTS.get(str(mod).split(".")[0], f"install the Python module {mod}")
        raise DatabaseError(f"{shown or url}: the database driver {mod!r} is not installed "
                            f"({hint})") from None
    except (sa.exc.ArgumentError, TypeError, ValueError) as exc:
        raise BadDatabaseURL(f"{shown or url}: {_one_line(exc)}") from None
    if is_sqlite:
        _install_sqlite_pragmas(engine, wal=wal, query_only=query_only)
    return engine






def _identify(conn: sa.Connection, known: frozenset[str], shown: str = "") -> _Identity:
    """Classify the database on ``conn`` (:func:`pedictl.store.reader.identify`), reading only;
    a pedictl database whose tables are not at its labelled revision raises SchemaMismatch."""
    inspector = sa.inspect(conn)
    tables = set(inspector.get_table_names())
    identity = identify(tables, lambda: [r for (r,) in conn.execute(sa.text("SELECT version_num FROM alembic_version"))],
                        known)
    check_schema_matches(identity, shown or "the database", tables,
                         lambda t: {c["name"] for c in inspector.get_columns(t)})
    return identity


def _create_at_head(conn: sa.Connection) -> None:
    """Create the schema of the models on an empty database and stamp it at the head revision,
    as ``alembic upgrade head`` would leave it (Alembic's own version table, same DDL)."""
    metadata.create_all(conn)
    if "alembic_version" not in sa.inspect(conn).get_table_names():
        version = sa.Table("alembic_version", sa.MetaData(), sa.Column("version_num", sa.String(32), nullable=False),
                           sa.PrimaryKeyConstraint("version_num", name="alembic_version_pkc"))
        version.create(conn)  # the table Alembic itself makes
    conn.execute(sa.text("INSERT INTO alembic_version (version_num) VALUES (:v)"),
                 {"v": known_revisions()[0]})


def _empty_regular_file(path: Path) -> bool:
    """An empty regular file (never a device such as /dev/null, which is empty too and must
    not be replaced)."""
    st = path.stat()
    return stat.S_ISREG(st.st_mode) and st.st_size == 0


def _create_sqlite_file(path: Path, shown: str) -> None:
    """Create a new SQLite database at ``path`` atomically: the schema is built at the head
    revision in a temporary file in the same directory, synced, then linked into place (a
    database another process created meanwhile is kept; an empty file is replaced). The
    temporary file is removed whatever happens (an interrupt included)."""
    import secrets

    parent = path.parent if str(path.parent) else Path(".")
    tmp = parent / f".{path.name}.pedictl-new-{os.getpid()}-{secrets.token_hex(4)}"
    # WAL is set here (it is persistent in the header); closing the last connection
    # checkpoints and removes the temporary file's -wal and -shm before the rename.
    engine = _make_engine(URL.create("sqlite", database=str(tmp)), wal=True, query_only=False,
                          probe=True, shown=shown)
    try:
        with _translate_errors(shown), engine.execution_options(pedictl_write=True).begin() as conn:
            _create_at_head(conn)
        engine.dispose()
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        try:
            os.link(tmp, path)  # fails if the target exists: a concurrent creator's file is kept
        except FileExistsError:
            with contextlib.suppress(OSError):
                if _empty_regular_file(path):  # an empty file holds nothing: take its place
                    os.replace(tmp, path)
        except OSError:  # a file system without hard links
            if not path.exists() or _empty_regular_file(path):
                os.replace(tmp, path)
        with contextlib.suppress(OSError):
            dir_fd = os.open(parent, os.O_RDONLY)
            try:
                os.fsync(dir_fd)  # the new name itself survives a power cut
            finally:
                os.close(dir_fd)
    except OSError as exc:
        raise DatabaseUnwritable(f"cannot create database {shown}: {exc.strerror or exc}") from None
    finally:
        engine.dispose()
        for leftover in (tmp, *(Path(f"{tmp}-{x}") for x in ("journal", "wal", "shm"))):
            with contextlib.suppress(FileNotFoundError):
                leftover.unlink()


def check_location(url_or_path: str | os.PathLike[str]) -> None:
    """Check, without creating or connecting to anything, that a writer could open
    ``url_or_path``: the URL parses, its driver is installed, a SQLite file's directory
    exists and is writable and the file (if any) is an SQLite file. Lets ``run`` refuse a
    bad ``--db`` before it spends time building worlds. Raises the errors of :meth:`Store.open`."""
    url = _to_url(url_or_path)
    shown = _display(url_or_path, url)
    path = _sqlite_file(url)
    if path is not None:
        _precheck_sqlite_file(path, shown, create=True)
    engine = _make_engine(url, wal=False, query_only=True, probe=True, shown=shown)
    try:
        if url.get_backend_name() != "sqlite":
            with _translate_errors(shown), engine.connect():
                pass  # a server that cannot be reached fails here, not after the world is built
    finally:
        engine.dispose()


# --------------------------------------------------------------------------- the store


class Store(ReadQueries):
    """The trial database. Open with :meth:`Store.open`; use as a context manager or close().

    Writes (the runner, the single writer): :meth:`begin_run`, :meth:`save_trial` (one
    transaction per trial), :meth:`end_run`, each a few SQLAlchemy Core statements. Reads return plain dataclasses.
    """

    def __init__(self, engine: Engine, name: str, *, readonly: bool, revision: str) -> None:
        self._engine = engine
        self._write_engine = engine.execution_options(pedictl_write=True)  # BEGIN IMMEDIATE on SQLite
        self.name = name  # path as given, or URL without password (for messages)
        self.readonly = readonly
        self.revision = revision

    # ---- opening

    @classmethod
    def open(cls, url_or_path: str | os.PathLike[str], create: bool = True) -> Store:
        """Open (and if needed create and migrate) a trial database.

        ``url_or_path``: a file path (becomes ``sqlite:///path``) or any SQLAlchemy URL.

        ``create=True`` (writers): a missing or empty database is created at the head
        revision; an older pedictl schema is upgraded with Alembic.
        ``create=False`` (read commands): nothing is created or written: a missing file raises
        :class:`DatabaseNotFound`, an older schema :class:`SchemaOutdated`, and SQLite
        connections are ``query_only``.

        Whatever ``create`` is, a database that is not pedictl's raises
        :class:`NotAPedictlDatabase` and a newer schema :class:`SchemaTooNew`, both before
        anything is written. Unwritable locations raise :class:`DatabaseUnwritable`.
        """
        url = _to_url(url_or_path)
        shown = _display(url_or_path, url)
        path = _sqlite_file(url)
        existing = not _is_sqlite_memory(url)
        if path is not None:
            existing = _precheck_sqlite_file(path, shown, create)
            if create and not existing:
                # Built beside the target and renamed into place: a signal or a crash while
                # the schema is created leaves no database at all, never a stub without tables.
                _create_sqlite_file(path, shown)
                existing = True
        head, known = known_revisions()
        # Read commands on a file they may not write (or in a read-only directory) read it
        # through a read-only URI; SQLite would otherwise fail to make its -shm file.
        ro_file = path if (path is not None and not create and existing
                           and not _writable_sqlite_file(path)) else None

        identity = _Identity("empty")
        if existing:
            # Identify through a query_only, unpooled engine that sets no persistent pragma
            # (journal_mode=WAL would rewrite a foreign file's header).
            probe = _make_engine(url, wal=False, query_only=True, probe=True, shown=shown,
                                 readonly_file=ro_file)
            try:
                with _translate_errors(shown), probe.connect() as conn:
                    identity = _identify(conn, known, shown)
            finally:
                probe.dispose()
        if not create:
            check_readable(identity, shown, known)
            engine = _make_engine(url, wal=False, query_only=True, shown=shown,
                                  readonly_file=ro_file)
            return cls(engine, shown, readonly=True, revision=head)

        check_ours(identity, shown, known)
        engine = _make_engine(url, wal=True, query_only=False, shown=shown)
        try:
            if identity.revision != head:
                cls._migrate(engine, shown, known)
        except BaseException:
            engine.dispose()
            raise
        return cls(engine, shown, readonly=False, revision=head)

    @staticmethod
    def _migrate(engine: Engine, shown: str, known: frozenset[str]) -> None:
        """Upgrade to head in one transaction (SQLite and PostgreSQL have transactional DDL).

        The transaction takes the write lock first (``BEGIN IMMEDIATE`` on SQLite), so two
        processes creating the same new database wait on the busy timeout instead of failing
        at once; the second then finds the first one's schema and has nothing to do.

        A new (empty) database gets the models' schema directly, stamped at the head revision
        (:func:`_create_at_head`): the same DDL the migrations end in (a test checks both ways
        against ``schema.sql``), without importing Alembic. An older schema is upgraded by the
        migrations.
        """
        with (_translate_errors(shown), schema_dir() as d,
              engine.execution_options(pedictl_write=True).begin() as conn):
            identity = _identify(conn, known, shown)  # again, under the lock
            if identity.kind == "foreign":
                raise NotAPedictlDatabase(f"{shown} is not a pedictl database ({identity.detail})")
            if identity.kind == "pedictl" and identity.revision not in known:
                raise SchemaTooNew(f"{shown} has schema revision {identity.revision!r}, "
                                   f"unknown to this pedictl; upgrade pedictl to write it")
            if conn.dialect.name == "postgresql":
                # Serialise concurrent creators of one PostgreSQL database, like SQLite's lock.
                conn.exec_driver_sql("SELECT pg_advisory_xact_lock(7220112911)")
                identity = _identify(conn, known, shown)  # a creator before us may have finished
            if identity.kind == "empty":
                _create_at_head(conn)
            elif identity.revision != known_revisions()[0]:
                from alembic import command  # ~0.15 s to import: only an older schema needs it

                command.upgrade(_alembic_config(d, conn), "head")

    def close(self) -> None:
        """Close every pooled connection."""
        self._engine.dispose()

    @property
    def engine(self) -> Engine:
        """The SQLAlchemy engine (for tests and ad-hoc queries)."""
        return self._engine

    @contextlib.contextmanager
    def _tx(self, write: bool = False) -> Iterator[sa.Connection]:
        """A connection in one transaction: commit on success, roll back on any exception."""
        if write and self.readonly:
            raise DatabaseUnwritable(f"database {self.name} was opened read-only")
        with _translate_errors(self.name), (self._write_engine if write else self._engine).begin() as c:
            yield c

    # ---- writes

    def begin_run(self, info: RunInfo, pid: int | None = None) -> int:
        """Record a new run (status running) in its own transaction; returns its id.

        ``pid``: the writing process (default this one), recorded with ``info.host`` and a
        first heartbeat so that a run its writer never ends can be told ``abandoned``."""
        if not 0 <= int(info.seed) <= MAX_ID:
            raise TrialNotSaved(f"run seed {info.seed} is outside 0..{MAX_ID}")
        with self._tx(write=True) as c:
            return _insert_run(c, info, None, RunStatus.RUNNING, os.getpid() if pid is None else pid, time.time())

    def reopen_run(self, run_id: int, host: str | None = None, pid: int | None = None) -> None:
        """Mark an unfinished run ``running`` again, written by this process (``--resume``)."""
        with self._tx(write=True) as c:
            self._run_hash(c, run_id)
            c.execute(runs.update().where(runs.c.id == run_id).values(
                status=RunStatus.RUNNING, ended_at=None, host=socket.gethostname() if host is None else host,
                pid=os.getpid() if pid is None else pid, heartbeat_at=time.time()))

    def heartbeat(self, run_id: int, at: float | None = None) -> None:
        """Record that the run's writer is alive at ``at`` [unix s] (default now)."""
        with self._tx(write=True) as c:
            c.execute(runs.update().where(runs.c.id == run_id).values(heartbeat_at=time.time() if at is None else at))

    def _run_hash(self, c: sa.Connection, run_id: int) -> str:
        """The configuration hash of run ``run_id`` (:class:`RunNotFound` if there is none)."""
        h = c.execute(sa.select(runs.c.config_hash).where(
            runs.c.id == _check_id(run_id, RunNotFound, "run", self.name))).first()
        if h is None:
            raise RunNotFound(f"no run with id {run_id} in {self.name}")
        return h[0]

    def save_trial(self, run_id: int, record: TrialRecord, *, cell: int = 0,
                   config_hash: str | None = None) -> int:
        """Save one trial in ONE transaction: the trial row, its metrics, transitions,
        predictions and trajectory blob are all written or (on any error) none is; the
        run's heartbeat is updated in the same transaction.

        ``cell``: the campaign cell; ``config_hash``: the trial's configuration hash (with
        case, seed and index its identity; default the run's hash).
        Returns the new trial id. Raises :class:`RunNotFound` for a bad ``run_id`` and
        :class:`TrialNotSaved` if the record cannot be stored (bad data, duplicate index).
        """
        encoded = _encode(record)  # CPU work outside the write transaction keeps the lock short
        try:
            with self._tx(write=True) as c:
                run_hash = self._run_hash(c, run_id)
                tid = _insert_trial(c, run_id, record, encoded, cell, config_hash or run_hash)
                c.execute(runs.update().where(runs.c.id == run_id).values(heartbeat_at=time.time()))
                return tid
        except (RunNotFound, DatabaseUnwritable):
            raise
        except (DatabaseError, TypeError, ValueError) as exc:
            raise TrialNotSaved(
                f"trial {record.case}#{record.index} not saved: {_one_line(exc)}"
            ) from exc

    def save_run_atomic(self, info: RunInfo, records: Sequence[TrialRecord], status: RunStatus,
                        ended_at: float, trial_config_hash: str | None = None) -> tuple[int, list[int]]:
        """Save a whole run -- its row, every trial with its children -- in ONE transaction
        (used by ``pedictl import``: a bad trial leaves nothing behind). ``trial_config_hash``:
        the trials' configuration hash (default the run's). Returns (run id, trial ids).
        Raises :class:`TrialNotSaved` if anything cannot be stored."""
        encoded = [_encode(rec) for rec in records]  # outside the write transaction
        h = trial_config_hash or info.config_hash
        try:
            with self._tx(write=True) as c:
                rid = _insert_run(c, info, ended_at, RunStatus(status), None, None)
                ids = [_insert_trial(c, rid, rec, enc, 0, h) for rec, enc in zip(records, encoded)]
                return rid, ids
        except DatabaseUnwritable:
            raise
        except (DatabaseError, TypeError, ValueError) as exc:
            raise TrialNotSaved(f"run of {info.case} not saved: {_one_line(exc)}") from exc

    def end_run(self, run_id: int, status: RunStatus, ended_at: float) -> None:
        """Mark a run finished with ``status`` at ``ended_at`` [unix s]."""
        with self._tx(write=True) as c:
            self._run_hash(c, run_id)
            c.execute(runs.update().where(runs.c.id == run_id).values(
                status=RunStatus(status), ended_at=ended_at, heartbeat_at=ended_at))

    # ---- reads (the queries: pedictl.store.reader.ReadQueries)

    @contextlib.contextmanager
    def _read(self) -> Iterator[Any]:
        """One read transaction; yields ``q(sql, params)`` -> the rows as tuples."""
        with _translate_errors(self.name), self._engine.connect() as conn, conn.begin():
            yield lambda sql, params=None: [tuple(r) for r in conn.execute(sa.text(sql), params or {})]


# --------------------------------------------------------------------------- helpers


def _segments_of(record: TrialRecord) -> tuple[list[SegmentRecord], list[int], list[int]]:
    """The record's behavior segments -- one spanning the whole trial for a single behavior --
    and the segment (its position) of each transition and of each prediction."""
    segs = list(record.segments)
    if not segs:
        t = record.trajectory.get("t") if record.trajectory is not None and len(record.trajectory) else None
        t0, t1 = (float(t[0]), float(t[-1])) if t is not None else (0.0, float(record.sim_time_s))
        name = str((record.params or {}).get("behavior") or record.case)
        segs = [SegmentRecord(name, name, t0, t1, Outcome(record.outcome).value, record.reason, {},
                              list(record.transitions), list(record.predictions))]

    def owners(items: Sequence[Any], per_segment: Sequence[int]) -> list[int]:
        if sum(per_segment) == len(items):  # a task lists its segments' items in order
            return [k for k, n in enumerate(per_segment) for _ in range(n)]
        starts = [(k, sg.t0_s) for k, sg in enumerate(segs) if math.isfinite(sg.t0_s)]
        return [max((k for k, t0 in starts if t0 <= it.t_s), default=0) for it in items]

    return (segs, owners(record.transitions, [len(sg.transitions) for sg in segs]),
            owners(record.predictions, [len(sg.predictions) for sg in segs]))


def _encode(record: TrialRecord) -> tuple[str, Any, bytes] | None:
    """The record's trajectory encoded for its blob (None without one); TrialNotSaved if it
    cannot be."""
    if record.trajectory is None:
        return None
    from pedictl.store import codec as trajectory_codec  # numpy: imported by writers only

    try:
        return trajectory_codec.encode(record.trajectory)
    except trajectory_codec.CodecError as exc:
        raise TrialNotSaved(f"trial {record.case}#{record.index} not saved: {exc}") from exc


def _insert_run(c: sa.Connection, info: RunInfo, ended_at: float | None, status: RunStatus,
                pid: int | None, heartbeat_at: float | None) -> int:
    return c.execute(runs.insert().values(
        command=info.command, case=info.case, backend=info.backend, seed=info.seed,
        n_trials=info.n_trials, config=info.config, config_hash=info.config_hash,
        versions=info.versions, git_commit=info.git_commit, host=info.host,
        started_at=info.started_at, ended_at=ended_at, status=status, pid=pid, heartbeat_at=heartbeat_at,
    )).inserted_primary_key[0]


def _insert_trial(c: sa.Connection, run_id: int, record: TrialRecord, encoded: tuple[str, Any, bytes] | None,
                  cell: int, config_hash: str | None) -> int:
    """Insert one trial's row and everything of it (metrics, segments, transitions,
    predictions, the trajectory blob ``encoded`` by :mod:`pedictl.store.codec`, or None);
    returns its id."""
    if not 0 <= int(record.seed) <= MAX_ID:
        raise ValueError(f"seed {record.seed} is outside 0..{MAX_ID}")
    tid = c.execute(trials.insert().values(
        run_id=run_id, case=record.case, backend=record.backend, idx=record.index,
        seed=record.seed, outcome=Outcome(record.outcome), reason=record.reason,
        started_at=record.started_at, duration_s=record.duration_s, sim_time_s=record.sim_time_s,
        params=record.params, n_ticks=len(record.trajectory) if record.trajectory is not None else 0,
        cell=cell, config_hash=config_hash,
    )).inserted_primary_key[0]
    segs, tr_seg, pr_seg = _segments_of(record)
    children = [
        (metrics, [{"trial_id": tid, "name": k, "value": _nan_to_null(v)} for k, v in record.metrics.items()]),
        (segments, [{"trial_id": tid, "seq": k, "name": sg.name, "behavior": sg.behavior,
                     "t0_s": _nan_to_null(sg.t0_s), "t1_s": _nan_to_null(sg.t1_s),
                     "outcome": str(sg.outcome), "reason": sg.reason} for k, sg in enumerate(segs)]),
        (transitions, [{"trial_id": tid, "seq": i, "t_s": tr.t_s, "src": tr.src, "dst": tr.dst, "guard": tr.guard,
                        "state": tr.state, "segment": tr_seg[i]} for i, tr in enumerate(record.transitions)]),
        (predictions, [{"trial_id": tid, "seq": i, "name": p.name, "t_s": p.t_s, "quantity": p.quantity,
                        "unit": p.unit, "predicted": _nan_to_null(p.predicted), "actual": p.actual,
                        "segment": pr_seg[i]} for i, p in enumerate(record.predictions)]),
    ]
    if encoded is not None:
        codec, meta, blob = encoded
        children.append((trajectories, [{"trial_id": tid, "codec": codec, "n_ticks": len(record.trajectory),
                                         "channels": list(meta), "data": blob}]))
    for table, rows in children:
        if rows:
            c.execute(table.insert(), rows)  # one executemany per table
    return tid


def _nan_to_null(v: float | None) -> float | None:
    """SQLite stores NaN as NULL anyway; make that explicit (and valid on other backends)."""
    if v is None:
        return None
    v = float(v)
    return None if math.isnan(v) else v








@contextlib.contextmanager
def _translate_errors(shown: str) -> Iterator[None]:
    """Turn SQLAlchemy/driver errors into one-line :class:`StoreError` subclasses."""
    try:
        yield
    except StoreError:
        raise
    except CorruptValue as exc:
        raise DatabaseError(f"database {shown}: {exc}") from None
    except sa.exc.StatementError as exc:
        orig = getattr(exc, "orig", None)
        if isinstance(orig, CorruptValue):
            raise DatabaseError(f"database {shown}: {orig}") from None
        orig = getattr(exc, "orig", None)
        msg = _one_line(orig if orig is not None else exc)
        full = disk_full_message(shown, msg)
        if full:
            raise DatabaseError(full) from exc
        if isinstance(exc, sa.exc.OperationalError) and any(h in msg for h in _READONLY_HINTS):
            raise DatabaseUnwritable(f"database {shown} is not writable: {msg}") from exc
        if isinstance(exc, sa.exc.DatabaseError) and "file is not a database" in msg:
            raise NotAPedictlDatabase(f"{shown} is not a pedictl database ({msg})") from exc
        raise DatabaseError(f"database {shown}: {msg}") from exc
    except sa.exc.SQLAlchemyError as exc:
        raise DatabaseError(f"database {shown}: {_one_line(exc)}") from exc
