"""Reading the trial database: the read queries (written once, as plain SQL), what they
return, and the errors of the store -- everything here works without SQLAlchemy.

:class:`ReadQueries` holds every read; :class:`pedictl.store.writer.Store` (SQLAlchemy, the writer
and any database URL) and :class:`SqliteReader` (the standard library's ``sqlite3``, what the
read commands open for a file path) both run them. A read command then never imports
SQLAlchemy, whose import alone costs ~0.2 s of the 0.4 s a command may take to start.
:mod:`pedictl.store.writer` re-exports every public name here.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import functools
import importlib.resources
import json
import math
import os
import re
import socket
import sqlite3
import stat
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from pedictl.records import (
    Outcome,
    PredictionRecord,
    RunStatus,
    SegmentRecord,
    Trajectory,
    TransitionRecord,
)

SQLITE_BUSY_TIMEOUT_MS = 30_000  # a reader waits this long for the single writer [ms]
SQLITE_HEADER = b"SQLite format 3\x00"  # first 16 bytes of every SQLite 3 database file
REVISION_PREFIX = "pedictl_"  # every Alembic revision id of ours starts with this
MAX_ID = 2**63 - 1  # ids and seeds are signed 64-bit integers in every database we support
PG_CONNECT_TIMEOUT_S = 10  # a PostgreSQL server that does not answer in this long is unreachable [s]
HEARTBEAT_STALE_S = 120.0  # a running run whose writer has been silent this long is abandoned [s]


# --------------------------------------------------------------------------- errors


class StoreError(Exception):
    """Base of every error raised by the store. ``str(e)`` is a one-line message."""


class DatabaseNotFound(StoreError):
    """A read-only open (``create=False``) of a database file that does not exist."""


class NotAPedictlDatabase(StoreError):
    """The file or database exists but is not a pedictl trial database; it was not modified."""


class SchemaTooNew(StoreError):
    """The database's schema revision is unknown to this pedictl (written by a newer one)."""


class SchemaOutdated(StoreError):
    """A read-only open found an older schema revision; a writable open would upgrade it."""


class SchemaMismatch(StoreError):
    """The database's version label (alembic_version) and its tables disagree: a migration
    would fail half-way (``duplicate column name``) or reads would miss columns."""


class DatabaseUnwritable(StoreError):
    """The database (or the directory that would hold it) cannot be created or written."""


class DatabaseError(StoreError):
    """Any other failure of the database engine (locked past the busy timeout, I/O, a
    missing driver, an unreachable server, a corrupt stored value, ...)."""


class BadDatabaseURL(StoreError):
    """The ``--db`` text is not a usable location: a malformed URL, an unknown kind of
    database, or an in-memory database where the data must outlive the process."""


class TrialNotSaved(StoreError):
    """save_trial failed; nothing of that trial was written (the transaction rolled back)."""


class TrialNotFound(StoreError, LookupError):
    """No trial with that id."""


class RunNotFound(StoreError, LookupError):
    """No run with that id."""


class NoTrajectory(StoreError, LookupError):
    """The trial exists but was saved without a trajectory."""



class CorruptValue(ValueError):
    """A stored JSON value that does not parse (hand-edited or damaged database)."""


def _json_loads(text: str) -> Any:
    try:
        return json.loads(text)
    except (TypeError, ValueError) as exc:
        raise CorruptValue(f"a stored JSON value is corrupt ({_one_line(exc)})") from None



def _null_to_nan(v: float | None) -> float:
    return math.nan if v is None else v


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


# --------------------------------------------------------------------------- read results


def _finite_or_none(v: float | None) -> float | None:
    """For JSON output: NaN and ±inf have no JSON spelling."""
    return None if v is None or not math.isfinite(v) else v


@dataclasses.dataclass
class RunSummary:
    """A run as read back (times in unix seconds)."""

    id: int
    command: str
    case: str
    backend: str
    seed: int
    n_trials: int  # planned
    config: dict[str, Any]
    config_hash: str
    versions: dict[str, str]
    git_commit: str | None
    host: str
    started_at: float
    ended_at: float | None
    status: RunStatus
    n_saved: int  # trials actually in the database
    pid: int | None = None  # the writer's process id on ``host`` (None before revision 0002)
    heartbeat_at: float | None = None  # last sign of life of the writer [unix s]
    shown_status: str = ""  # status, or "abandoned" for a running run whose writer is gone

    def __post_init__(self) -> None:
        if not self.shown_status:
            self.shown_status = run_state(self.status, self.host, self.pid,
                                          self.heartbeat_at, self.started_at)

    @property
    def abandoned(self) -> bool:
        """Left ``running`` by a writer that is gone (killed, crashed, lost its machine)."""
        return self.shown_status == "abandoned"

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["status"] = self.status.value
        return d


def _pid_alive(pid: int) -> bool:
    """Whether a process with this id exists on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return pid > 0  # PermissionError: it exists, owned by someone else
    except OSError:
        return True
    return True


def _pid_started_at(pid: int) -> float | None:
    """When process ``pid`` started [unix s, to about a second], from Linux's /proc; None
    where that cannot be read (another system, no such process)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as f:
            fields = f.read().rpartition(")")[2].split()  # after "(comm)", which may hold spaces
        ticks = int(fields[19])  # field 22, starttime [clock ticks after boot]
        with open("/proc/stat", encoding="ascii") as f:
            btime = next(int(ln.split()[1]) for ln in f if ln.startswith("btime "))
        return btime + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


#: Slack [s] when comparing a process's start with a run's last heartbeat (/proc's boot time
#: is whole seconds).
_START_SLACK_S = 2.0


def repeatable(backend: str, command: str | None) -> bool:
    """Whether a later trial with the same key (case, configuration, seed, index) is the same
    experiment again, counted once: on a simulated backend it is the bit-identical replay, and
    an imported log's seed is its content's hash (the same log imported twice). A trial run live
    on the robot (``run --backend hardware``) is not: the same seed there gives a new physical
    trial, and every one counts."""
    return backend != "hardware" or (command or "").startswith("pedictl import ")


def run_state(status: RunStatus | str, host: str, pid: int | None, heartbeat_at: float | None,
              started_at: float, now: float | None = None) -> str:
    """The status to show for a run: its stored status, except that a ``running`` run whose
    writer is gone is ``abandoned``.

    On this host the pid decides: gone if no such process exists, or if the process of that
    id started after the run's last heartbeat (a reused pid); a live writer is ``running``
    however long it has been silent (stopped with SIGSTOP, a debugger). On another host, only
    silence tells: no heartbeat for :data:`HEARTBEAT_STALE_S` (writers beat every few tens of
    seconds).
    """
    status = RunStatus(status)
    if status is not RunStatus.RUNNING:
        return status.value
    now = time.time() if now is None else now
    last = heartbeat_at if heartbeat_at is not None else started_at
    if pid is not None and host == socket.gethostname():
        if not _pid_alive(pid):
            return "abandoned"
        began = _pid_started_at(pid)
        if began is not None and began > last + _START_SLACK_S:
            return "abandoned"  # that pid is another process now
        return status.value
    if now - last > HEARTBEAT_STALE_S:
        return "abandoned"
    return status.value


@dataclasses.dataclass
class TrialSummary:
    """One row of :meth:`Store.list_trials`. ``metrics`` holds only the names asked for."""

    id: int
    run_id: int
    case: str
    backend: str
    idx: int
    seed: int
    outcome: Outcome
    reason: str
    started_at: float  # unix time [s]
    duration_s: float  # wall time [s]
    sim_time_s: float  # simulated time [s]
    n_ticks: int
    metrics: dict[str, float] = dataclasses.field(default_factory=dict)
    cell: int = 0  # campaign cell (0 for a one-case run)
    config_hash: str | None = None  # with case, seed and idx: the trial's identity

    @property
    def key(self) -> tuple[str, str | None, int, int]:
        """The trial's identity: (case, config hash, seed, index). Two trials with the same
        key are the same experiment run twice (bit-identical on the pybullet backend)."""
        return (self.case, self.config_hash, self.seed, self.idx)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["outcome"] = self.outcome.value
        d["metrics"] = {k: _finite_or_none(v) for k, v in self.metrics.items()}
        return d


@dataclasses.dataclass
class TrialDetail(TrialSummary):
    """Everything about one trial but its trajectory (see :meth:`Store.get_trajectory`):
    its summary (``metrics`` all of them, NaN where a NaN was saved) and the rest."""

    params: dict[str, Any] = dataclasses.field(default_factory=dict)
    transitions: list[TransitionRecord] = dataclasses.field(default_factory=list)
    predictions: list[PredictionRecord] = dataclasses.field(default_factory=list)
    channels: list[dict[str, str]] = dataclasses.field(default_factory=list)  # [{name, unit, dtype}]
    run: RunSummary | None = None
    # Behavior segments, each with its own transitions and predictions and, for a task, its own
    # metrics (the trial's ``NAME.*`` metrics without the prefix); one for a single behavior.
    segments: list[SegmentRecord] = dataclasses.field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON view; predictions gain ``error`` = actual - predicted (None if unknown)."""
        preds = []
        for p in self.predictions:
            err = None if p.actual is None else p.actual - p.predicted
            preds.append(
                {**dataclasses.asdict(p), "predicted": _finite_or_none(p.predicted),
                 "actual": _finite_or_none(p.actual), "error": _finite_or_none(err)}
            )
        d = super().to_dict()
        d.update(predictions=preds, run=self.run.to_dict() if self.run else None,
                 segments=[{**sg.to_dict(), "t0_s": _finite_or_none(sg.t0_s), "t1_s": _finite_or_none(sg.t1_s),
                            "metrics": {k: _finite_or_none(v) for k, v in sg.metrics.items()},
                            "transitions": len(sg.transitions), "predictions": len(sg.predictions)}
                           for sg in self.segments])
        return d


@dataclasses.dataclass
class OutcomeCount:
    """Number of trials of one (case, backend) that ended with ``outcome``."""

    case: str
    backend: str
    outcome: Outcome
    count: int


@dataclasses.dataclass
class UniqueCounts:
    """Outcome counts of one group -- (case, segment, backend, configuration) -- with each
    trial key counted once.

    segment: the behavior segment (a single behavior's name, or for a task ``TASK_SEGMENT``,
    the whole task, and each of its behaviors); config_hash: the trials' configuration (what
    determines a trial but its seed and index: parameters, object content, backend, settings),
    so that different experiments are never pooled. counts: outcome -> distinct trials (the
    first saved of each key); not_reached: a task's behavior not run (an earlier one failed);
    duplicates: trials ignored because an earlier one had the same key; unfinished_runs: ids
    of the runs that contributed trials but did not complete."""

    case: str
    backend: str
    counts: dict[Outcome, int]
    duplicates: int
    unfinished_runs: list[int]
    segment: str = ""
    config_hash: str | None = None
    not_reached: int = 0


TASK_SEGMENT = "task"  # the group of a task trial judged as a whole (its behaviors have their own)


def _check_id(n: int, missing: type[StoreError], what: str, name: str) -> int:
    """``n`` if it can be a row id; ids beyond a signed 64-bit integer name nothing (and
    would overflow the driver), so they raise ``missing`` like any absent id."""
    if not isinstance(n, int) or not 0 <= n <= MAX_ID:
        raise missing(f"no {what} with id {n} in {name}")
    return n


def trial_groups(case: str, outcome: str, segments: Sequence[tuple[str, str]]) -> list[tuple[str, str]]:
    """The (segment, outcome) groups one trial counts in: a single behavior in its own (with the
    trial's outcome); a task as a whole (``TASK_SEGMENT``) and in each of its behaviors."""
    if len(segments) > 1:
        return [(TASK_SEGMENT, outcome), *segments]
    return [(segments[0][0] if segments else case, outcome)]


# --------------------------------------------------------------------------- schema files


@contextlib.contextmanager
def schema_dir() -> Iterator[Path]:
    """Filesystem path of the Alembic script directory (package ``pedictl._schema``)."""
    with importlib.resources.as_file(importlib.resources.files("pedictl._schema")) as p:
        yield Path(p)


_REV_RE = re.compile(r"""^revision(?:\s*:[^=]+)?\s*=\s*["']([^"']+)["']""", re.M)
_DOWN_RE = re.compile(r"""^down_revision(?:\s*:[^=]+)?\s*=\s*(?:None|["']([^"']+)["'])""", re.M)


@functools.lru_cache(maxsize=1)
def known_revisions() -> tuple[str, frozenset[str]]:
    """(head revision id, every revision id) of the migrations shipped with this pedictl.

    Read from the revision files' ``revision`` / ``down_revision`` lines, not through
    Alembic: importing Alembic costs ~0.1 s, and a read command never migrates."""
    with schema_dir() as d:
        revs: dict[str, str | None] = {}
        for f in sorted((d / "versions").glob("*.py")):
            text = f.read_text(encoding="utf-8")
            m = _REV_RE.search(text)
            if m is None:
                continue
            down = _DOWN_RE.search(text)
            revs[m.group(1)] = down.group(1) if down else None
    assert revs, "no Alembic revisions in pedictl._schema/versions"
    heads = set(revs) - {r for r in revs.values() if r}
    assert len(heads) == 1, f"the shipped migrations have {len(heads)} heads: {sorted(heads)}"
    return heads.pop(), frozenset(revs)


# --------------------------------------------------------------------------- SQLite files


def _precheck_sqlite_file(path: Path, shown: str, create: bool) -> bool:
    """Refuse, before SQLite touches anything, files that cannot be our database.

    Returns True if the file exists and is non-empty (an existing database to identify).
    """
    try:
        st = path.stat()
    except FileNotFoundError:
        if not create:
            raise DatabaseNotFound(f"{shown}: no such database file") from None
        parent = path.parent if str(path.parent) else Path(".")
        if not parent.is_dir():
            raise DatabaseUnwritable(
                f"cannot create database {shown}: directory {parent} does not exist"
            ) from None
        if not os.access(parent, os.W_OK | os.X_OK):
            raise DatabaseUnwritable(
                f"cannot create database {shown}: directory {parent} is not writable"
            ) from None
        return False
    except OSError as exc:
        raise DatabaseUnwritable(f"cannot access database {shown}: {exc.strerror}") from None
    if path.is_dir():
        raise NotAPedictlDatabase(f"{shown} is not a pedictl database (it is a directory)")
    if not stat.S_ISREG(st.st_mode):  # /dev/null, a FIFO: SQLite would see an empty database
        raise NotAPedictlDatabase(f"{shown} is not a pedictl database (not a regular file)")
    if st.st_size == 0:
        if not create:
            raise NotAPedictlDatabase(f"{shown} is not a pedictl database (empty file)")
        return False
    try:
        with open(path, "rb") as f:
            header = f.read(16)
    except OSError as exc:
        raise DatabaseUnwritable(f"cannot read database {shown}: {exc.strerror}") from None
    if header != SQLITE_HEADER:
        raise NotAPedictlDatabase(f"{shown} is not a pedictl database (not an SQLite file)")
    if create:
        # SQLite needs the file and, for WAL's -wal/-shm files, its directory writable.
        parent = path.parent if str(path.parent) else Path(".")
        if not os.access(path, os.W_OK) or not os.access(parent, os.W_OK | os.X_OK):
            raise DatabaseUnwritable(f"database {shown} is not writable (file or its directory)")
    return True


def _writable_sqlite_file(path: Path) -> bool:
    parent = path.parent if str(path.parent) else Path(".")
    return os.access(path, os.W_OK) and os.access(parent, os.W_OK | os.X_OK)


def _readonly_creator(path: Path, shown: str) -> Any:
    """A DBAPI connect function opening ``path`` read-only.

    Without a -wal file (nothing uncheckpointed, no writer) ``immutable=1``, which creates no
    file; with one, ``mode=ro``, which reads the log through its -shm file (made if it can
    be); in a read-only directory with no -shm, a -wal file holding data cannot be read."""
    import sqlite3
    import urllib.parse

    base = "file:" + urllib.parse.quote(os.path.abspath(path)) + "?mode=ro"
    wal = Path(f"{path}-wal")

    def creator() -> Any:
        if not wal.exists():
            # Nothing waits in a write-ahead log (and no writer has the file open: it would
            # have made one). Read it as immutable, which makes no -wal or -shm: mode=ro would
            # leave both behind, read-only like the file, in the way of its next writer.
            return sqlite3.connect(base + "&immutable=1", uri=True, check_same_thread=False)
        con = sqlite3.connect(base, uri=True, check_same_thread=False)
        try:
            con.execute("SELECT count(*) FROM sqlite_master").fetchone()
        except sqlite3.OperationalError:
            con.close()
            if wal.exists():
                raise DatabaseError(
                    f"cannot read {shown}: its directory is read-only and its write-ahead log "
                    f"{wal.name} holds data not yet in the file") from None
            con = sqlite3.connect(base + "&immutable=1", uri=True, check_same_thread=False)
        return con

    return creator


_READONLY_HINTS = ("readonly database", "read-only", "unable to open database file")


# --------------------------------------------------------------------------- identifying


@dataclasses.dataclass
class _Identity:
    kind: str  # "empty" | "pedictl" | "foreign"
    revision: str | None = None
    detail: str = ""


def identify(tables: set[str], versions: Callable[[], list[str]], known: frozenset[str]) -> _Identity:
    """Classify a database from its table names and (if it has that table) the rows of
    alembic_version, which ``versions()`` reads; reading only."""
    if not tables:
        return _Identity("empty")
    if "alembic_version" not in tables:
        return _Identity("foreign", detail="no alembic_version table")
    revs = versions()
    if not revs and tables == {"alembic_version"}:
        return _Identity("empty")  # an Alembic database at base (e.g. downgraded): nothing to lose
    if len(revs) != 1:
        return _Identity("foreign", detail=f"alembic_version holds {len(revs)} revisions")
    rev = revs[0]
    if rev in known:
        return _Identity("pedictl", revision=rev)
    if rev.startswith(REVISION_PREFIX) or {"runs", "trials"} <= tables:
        return _Identity("pedictl", revision=rev)  # ours, but from a newer pedictl
    return _Identity("foreign", detail=f"alembic revision {rev!r} is not a pedictl revision")


def check_ours(identity: _Identity, shown: str, known: frozenset[str]) -> None:
    """Raise for a database so identified that no open may touch: not pedictl's, or written
    by a newer pedictl (checked before anything is written)."""
    if identity.kind == "foreign":
        raise NotAPedictlDatabase(f"{shown} is not a pedictl database ({identity.detail})")
    if identity.kind == "pedictl" and identity.revision not in known:
        raise SchemaTooNew(
            f"{shown} has schema revision {identity.revision!r}, unknown to this pedictl "
            f"(newest known {known_revisions()[0]!r}); upgrade pedictl to read it"
        )


#: What each revision adds, as (table, column) (column None: the table itself): how the
#: tables tell which revision they are at, whatever alembic_version says.
REVISION_MARKS: dict[str, tuple[tuple[str, str | None], ...]] = {
    "pedictl_0002": (("runs", "pid"), ("runs", "heartbeat_at"), ("trials", "cell"), ("trials", "config_hash")),
    "pedictl_0003": (("segments", None), ("transitions", "segment"), ("predictions", "segment")),
}


def check_schema_matches(identity: _Identity, shown: str, tables: set[str],
                         columns: Callable[[str], set[str]]) -> None:
    """Raise :class:`SchemaMismatch` when a pedictl database's tables are not at the revision
    its label names: a later revision's tables or columns already there (an upgrade would fail
    on them), or a revision's the label includes missing. ``columns(table)``: its column names."""
    if identity.kind != "pedictl" or identity.revision not in _ordered_revisions():
        return
    order = _ordered_revisions()
    label = order.index(identity.revision)
    for rev, marks in REVISION_MARKS.items():
        if rev not in order:
            continue
        have = [(t, c) for t, c in marks if (t in tables if c is None else t in tables and c in columns(t))]
        later = order.index(rev) > label
        if later and have:
            t, c = have[0]
            raise SchemaMismatch(
                f"{shown}: its version label says schema revision {identity.revision!r} but its tables "
                f"are already at {rev!r} or later ({t}{'.' + c if c else ''} exists); the label is wrong "
                f"(fix alembic_version, e.g. to the revision the tables are at); nothing was changed")
        if not later and len(have) < len(marks):
            t, c = next(m for m in marks if m not in have)
            raise SchemaMismatch(
                f"{shown}: its version label says schema revision {identity.revision!r} but its tables "
                f"lack {t}{'.' + c if c else ''} (added by {rev!r}); the label is wrong; nothing was changed")


@functools.lru_cache(maxsize=1)
def _ordered_revisions() -> list[str]:
    """The shipped revisions, oldest first (ids sort in order: pedictl_0001, pedictl_0002, ...)."""
    return sorted(known_revisions()[1])


def check_readable(identity: _Identity, shown: str, known: frozenset[str]) -> None:
    """Raise what a read-only open of a database so identified must raise (nothing is written
    either way): not ours, an empty one, a newer or an older schema revision."""
    head = known_revisions()[0]
    check_ours(identity, shown, known)
    if identity.kind == "empty":
        raise NotAPedictlDatabase(f"{shown} is not a pedictl database (no pedictl tables)")
    if identity.revision != head:
        raise SchemaOutdated(
            f"{shown} has schema revision {identity.revision!r}, this pedictl needs "
            f"{head!r}; open it once for writing (e.g. pedictl run) to upgrade it"
        )


# --------------------------------------------------------------------------- reading

#: Run a statement (SQL text with ``:name`` parameters) in the current read transaction and
#: return every row as a tuple.
Query = Callable[..., list]

_RUN_COLS = ('r.id, r.command, r."case", r.backend, r.seed, r.n_trials, r.config, r.config_hash, '
             'r.versions, r.git_commit, r.host, r.started_at, r.ended_at, r.status, r.pid, r.heartbeat_at, '
             '(SELECT count(*) FROM trials c WHERE c.run_id = r.id)')
_TRIAL_COLS = ('t.id, t.run_id, t."case", t.backend, t.idx, t.seed, t.outcome, t.reason, t.started_at, '
               't.duration_s, t.sim_time_s, t.n_ticks, t.cell, t.config_hash')


def _json(v: Any) -> Any:
    """A JSON column's value: SQLite gives its text, PostgreSQL's drivers the parsed value."""
    return _json_loads(v) if isinstance(v, (str, bytes)) else v


def _enum(kind: type[enum.Enum], v: Any) -> Any:
    try:
        return kind(v)
    except ValueError:
        raise CorruptValue(f"a stored {kind.__name__} value {v!r} is not one of "
                           f"{[m.value for m in kind]}") from None


def _run_summary(row: Sequence[Any]) -> RunSummary:
    (rid, command, case, backend, seed, n_trials, config, config_hash, versions, git_commit, host,
     started_at, ended_at, status, pid, heartbeat_at, n_saved) = row
    return RunSummary(
        id=rid, command=command, case=case, backend=backend, seed=seed, n_trials=n_trials,
        config=_json(config), config_hash=config_hash, versions=_json(versions), git_commit=git_commit,
        host=host, started_at=started_at, ended_at=ended_at, status=_enum(RunStatus, status),
        n_saved=int(n_saved), pid=pid, heartbeat_at=heartbeat_at,
    )


def _trial_summary(row: Sequence[Any]) -> TrialSummary:
    (tid, run_id, case, backend, idx, seed, outcome, reason, started_at, duration_s, sim_time_s,
     n_ticks, cell, config_hash) = row[:14]
    return TrialSummary(
        id=tid, run_id=run_id, case=case, backend=backend, idx=idx, seed=seed,
        outcome=_enum(Outcome, outcome), reason=reason, started_at=started_at, duration_s=duration_s,
        sim_time_s=sim_time_s, n_ticks=n_ticks, cell=cell if cell is not None else 0, config_hash=config_hash,
    )


def _trial_detail(base: TrialSummary, params: Any, metrics: dict[str, float], tr_rows: list, pr_rows: list,
                  seg_rows: list, channels: list, run: RunSummary) -> TrialDetail:
    """A :class:`TrialDetail` from its rows: each segment gets its transitions and predictions
    and, for a task, its own metrics (the trial's ``NAME.*`` ones without the prefix)."""
    transitions = [TransitionRecord(t_s=t, src=src, dst=dst, guard=guard, state=_json(state))
                   for t, src, dst, guard, state, _ in tr_rows]
    predictions = [PredictionRecord(name=n, t_s=t, quantity=qty, unit=u, predicted=_null_to_nan(pv), actual=av)
                   for n, t, qty, u, pv, av, _ in pr_rows]
    segments = []
    for seq, name, behavior, t0, t1, outcome, reason in seg_rows:
        prefix = f"{name}."
        own = ({k[len(prefix):]: v for k, v in metrics.items() if k.startswith(prefix)}
               if len(seg_rows) > 1 else {})
        segments.append(SegmentRecord(
            name, behavior, _null_to_nan(t0), _null_to_nan(t1), outcome, reason, own,
            [tr for tr, row in zip(transitions, tr_rows) if (row[5] or 0) == seq],
            [pr for pr, row in zip(predictions, pr_rows) if (row[6] or 0) == seq]))
    common = {f.name: getattr(base, f.name) for f in dataclasses.fields(TrialSummary)}
    return TrialDetail(
        **{**common, "metrics": metrics}, params=params, transitions=transitions,
        predictions=predictions, channels=list(channels[0] or []) if channels else [], run=run,
        segments=segments,
    )


def _where(conds: list[str]) -> str:
    return (" WHERE " + " AND ".join(conds)) if conds else ""


class ReadQueries:
    """Every read of the trial database, written once as plain SQL that SQLite and PostgreSQL
    both run, over any connection that can execute it (:meth:`_read` gives one transaction).

    :class:`pedictl.store.writer.Store` runs these through SQLAlchemy; :class:`SqliteReader` runs
    them through the standard library's ``sqlite3`` for the read commands, which then never
    import SQLAlchemy (its import alone is ~0.2 s of a command's start). Results are plain
    dataclasses."""

    name: str

    def _read(self) -> contextlib.AbstractContextManager[Query]:  # pragma: no cover - abstract
        raise NotImplementedError

    def close(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _filters(self, case: str | None, backend: str | None, run_id: int | None,
                 alias: str = "t") -> tuple[list[str], dict[str, Any]]:
        """WHERE conditions (and their parameters) for the trials of ``case``, ``backend`` and
        ``run_id`` (those given)."""
        conds: list[str] = []
        params: dict[str, Any] = {}
        if run_id is not None:
            _check_id(run_id, RunNotFound, "run", self.name)
            conds.append(f"{alias}.run_id = :run_id")
            params["run_id"] = run_id
        if case is not None:
            conds.append(f'{alias}."case" = :case')
            params["case"] = case
        if backend is not None:
            conds.append(f"{alias}.backend = :backend")
            params["backend"] = backend
        return conds, params

    def list_runs(self) -> list[RunSummary]:
        """Every run, oldest first, with its number of saved trials."""
        with self._read() as q:
            return [_run_summary(r) for r in q(f"SELECT {_RUN_COLS} FROM runs r ORDER BY r.id")]

    def _run(self, q: Query, run_id: int) -> RunSummary:
        rows = q(f"SELECT {_RUN_COLS} FROM runs r WHERE r.id = :id",
                 {"id": _check_id(run_id, RunNotFound, "run", self.name)})
        if not rows:
            raise RunNotFound(f"no run with id {run_id} in {self.name}")
        return _run_summary(rows[0])

    def get_run(self, run_id: int) -> RunSummary:
        """One run (:class:`RunNotFound` if absent)."""
        with self._read() as q:
            return self._run(q, run_id)

    def saved_indexes(self, run_id: int) -> set[int]:
        """Indexes of the trials of ``run_id`` already in the database (for ``--resume``)."""
        with self._read() as q:
            self._run(q, run_id)
            return {i for (i,) in q("SELECT idx FROM trials WHERE run_id = :id", {"id": run_id})}

    @staticmethod
    def _segment_outcomes(q: Query, conds: list[str], params: dict[str, Any]) -> dict[int, list[tuple[str, str]]]:
        """(name, outcome) of each segment, in order, of the trials the conditions select."""
        out: dict[int, list[tuple[str, str]]] = {}
        for tid, name, outcome in q(
                "SELECT s.trial_id, s.name, s.outcome FROM segments s WHERE s.trial_id IN "
                f"(SELECT t.id FROM trials t{_where(conds)}) ORDER BY s.trial_id, s.seq", params):
            out.setdefault(tid, []).append((name, outcome))
        return out

    def segment_outcomes(self, case: str | None = None, backend: str | None = None,
                         run_id: int | None = None) -> dict[int, list[tuple[str, str]]]:
        """Trial id -> [(segment name, outcome), ...] in order, for the trials matching."""
        conds, params = self._filters(case, backend, run_id)
        with self._read() as q:
            return self._segment_outcomes(q, conds, params)

    def count_unique(
        self, case: str | None = None, backend: str | None = None, run_id: int | None = None
    ) -> list[UniqueCounts]:
        """Outcome counts per (case, segment, backend, configuration hash) with each trial key
        (case, config hash, seed, index) counted once: the first saved trial of a key stands
        for it, later copies are counted in ``duplicates``. A task trial counts in its
        ``TASK_SEGMENT`` group and in each of its behaviors' groups. Sorted by case, backend,
        configuration (first seen first), then segment order."""
        conds, params = self._filters(case, backend, run_id)
        groups: dict[tuple[Any, ...], UniqueCounts] = {}
        order: dict[tuple[Any, ...], tuple[Any, ...]] = {}
        with self._read() as q:
            segs = self._segment_outcomes(q, conds, params)
            rows = q('SELECT t.id, t."case", t.backend, t.config_hash, t.seed, t.idx, t.outcome, t.run_id, '
                     "r.status, r.host, r.pid, r.heartbeat_at, r.started_at, r.command "
                     f"FROM trials t JOIN runs r ON r.id = t.run_id{_where(conds)} ORDER BY t.id", params)
            self._count(rows, segs, groups, order)
        first: dict[tuple[Any, ...], int] = {}
        for gk, (c, b, n, pos) in order.items():  # a configuration's groups stay together
            first.setdefault((c, b, gk[2]), n)
        return [groups[k] for k in sorted(groups, key=lambda k: (k[0], k[1], first[(k[0], k[1], k[2])], order[k][3]))]

    @staticmethod
    def _count(rows: list, segs: dict[int, list[tuple[str, str]]], groups: dict[tuple[Any, ...], UniqueCounts],
               order: dict[tuple[Any, ...], tuple[Any, ...]]) -> None:
        """Count ``rows`` (trial and run columns, oldest first) into ``groups``, each key once."""
        seen: set[tuple[Any, ...]] = set()
        run_states: dict[int, str] = {}
        # One pass in Python over narrow rows: ~10k trials in a few tens of ms, and the same
        # code on every database (no dialect-specific DISTINCT ON / window functions).
        for tid, c, b, h, seed, idx, outcome, rid, status, host, pid, hb, started, command in rows:
            # A live robot's same-seed trials are new experiments, each counted; elsewhere the
            # same key is the same trial again (see repeatable).
            key = (c, b, h, seed, idx) if repeatable(b, command) else (c, b, h, "trial", tid)
            dup = key in seen
            seen.add(key)
            if rid not in run_states:
                run_states[rid] = run_state(_enum(RunStatus, status), host, pid, hb, started)
            for pos, (seg, o) in enumerate(trial_groups(c, _enum(Outcome, outcome).value, segs.get(tid, []))):
                gk = (c, b, h, seg)
                g = groups.get(gk)
                if g is None:
                    g = groups[gk] = UniqueCounts(c, b, {}, 0, [], seg, h)
                    order[gk] = (c, b, len(order), pos)
                if dup:  # counted once per trial: in its first group
                    g.duplicates += pos == 0
                    continue
                if o == "not_reached":
                    g.not_reached += 1
                else:
                    g.counts[Outcome(o)] = g.counts.get(Outcome(o), 0) + 1
                if run_states[rid] != RunStatus.COMPLETED.value and rid not in g.unfinished_runs:
                    g.unfinished_runs.append(rid)

    def list_trials(
        self,
        case: str | None = None,
        outcome: Outcome | str | None = None,
        run_id: int | None = None,
        backend: str | None = None,
        limit: int | None = None,
        metrics: Sequence[str] = (),
    ) -> list[TrialSummary]:
        """Trials matching every given filter, oldest first.

        ``limit``: keep only the newest ``limit`` matches (still listed oldest first).
        ``metrics``: metric names to include in each row's ``metrics`` (absent ones omitted).
        """
        conds, params = self._filters(case, backend, run_id)
        if outcome is not None:
            conds.append("t.outcome = :outcome")
            params["outcome"] = Outcome(outcome).value
        sql = f"SELECT {_TRIAL_COLS} FROM trials t{_where(conds)}"
        if limit is not None:
            sql += " ORDER BY t.id DESC LIMIT :limit"
            params["limit"] = int(limit)
        else:
            sql += " ORDER BY t.id"
        with self._read() as q:
            rows = q(sql, params)
            if limit is not None:
                rows.reverse()
            out = [_trial_summary(r) for r in rows]
            if metrics and out:
                by_id = {t.id: t for t in out}
                names = {f"m{k}": str(m) for k, m in enumerate(metrics)}
                # The trials selected again as a subquery rather than every id bound: a long
                # list would exceed SQLite's limit on bound parameters.
                for tid, name, value in q(
                        f"SELECT m.trial_id, m.name, m.value FROM metrics m WHERE m.trial_id IN (SELECT id FROM "
                        f"({sql}) listed) AND m.name IN ({', '.join(':' + k for k in names)})",
                        {**params, **names}):
                    by_id[tid].metrics[name] = _null_to_nan(value)
            return out

    def get_trial(self, trial_id: int) -> TrialDetail:
        """Everything about one trial except its trajectory, with its run's provenance."""
        p = {"id": _check_id(trial_id, TrialNotFound, "trial", self.name)}
        with self._read() as q:
            rows = q(f"SELECT {_TRIAL_COLS}, t.params FROM trials t WHERE t.id = :id", p)
            if not rows:
                raise TrialNotFound(f"no trial with id {trial_id} in {self.name}")
            base = _trial_summary(rows[0])
            params = _json(rows[0][14])
            metrics = {name: _null_to_nan(v) for name, v in
                       q("SELECT name, value FROM metrics WHERE trial_id = :id ORDER BY name", p)}
            tr_rows = q("SELECT t_s, src, dst, guard, state, segment FROM transitions "
                        "WHERE trial_id = :id ORDER BY seq", p)
            pr_rows = q("SELECT name, t_s, quantity, unit, predicted, actual, segment FROM predictions "
                        "WHERE trial_id = :id ORDER BY seq", p)
            seg_rows = q("SELECT seq, name, behavior, t0_s, t1_s, outcome, reason FROM segments "
                         "WHERE trial_id = :id ORDER BY seq", p)
            channels = [_json(c) for (c,) in q("SELECT channels FROM trajectories WHERE trial_id = :id", p)]
            run = self._run(q, base.run_id)
            return _trial_detail(base, params, metrics, tr_rows, pr_rows, seg_rows, channels, run)

    def get_trajectory(self, trial_id: int) -> Trajectory:
        """The trial's recorded channels, decoded (:class:`NoTrajectory` if none was saved)."""
        p = {"id": _check_id(trial_id, TrialNotFound, "trial", self.name)}
        with self._read() as q:
            rows = q("SELECT codec, channels, data, n_ticks FROM trajectories WHERE trial_id = :id", p)
            if not rows:
                if not q("SELECT id FROM trials WHERE id = :id", p):
                    raise TrialNotFound(f"no trial with id {trial_id} in {self.name}")
                raise NoTrajectory(f"trial {trial_id} was saved without a trajectory")
            codec, meta, blob, n = rows[0]
            meta = _json(meta)
        from pedictl.store import codec as trajectory_codec

        try:
            return trajectory_codec.decode(meta, bytes(blob), n, codec=codec)
        except trajectory_codec.CodecError as exc:
            raise DatabaseError(f"trial {trial_id} in {self.name}: {exc}") from exc

    def count_outcomes(
        self, case: str | None = None, backend: str | None = None, run_id: int | None = None
    ) -> list[OutcomeCount]:
        """Trials per (case, backend, outcome) matching the filters, sorted by case, backend."""
        conds, params = self._filters(case, backend, run_id)
        with self._read() as q:
            rows = q(f'SELECT t."case", t.backend, t.outcome, count(*) FROM trials t{_where(conds)} '
                     'GROUP BY t."case", t.backend, t.outcome ORDER BY t."case", t.backend', params)
            return [OutcomeCount(c, b, _enum(Outcome, o), int(n)) for c, b, o, n in rows]


# --------------------------------------------------------------------------- SQLite without SQLAlchemy


DISK_NEARLY_FULL_BYTES = 1 << 20  # less free space than this [B] makes "disk I/O error" a full disk


def disk_full_message(shown: str, msg: str) -> str | None:
    """The one-line message for a database write that failed for want of disk space, or None.

    SQLite says ``database or disk is full`` (SQLITE_FULL) when a page cannot be added, but
    only ``disk I/O error`` when its -wal or -shm file cannot grow (ENOSPC on a WAL database):
    that one is called a full disk when the database's file system has less than
    :data:`DISK_NEARLY_FULL_BYTES` free."""
    full = "database or disk is full" in msg or "no space left on device" in msg.lower()
    if not full and "disk i/o error" not in msg.lower():
        return None
    where, free = "", None
    if "://" not in shown and not shown.startswith("file:"):
        parent = Path(shown).parent if str(Path(shown).parent) else Path(".")
        with contextlib.suppress(OSError):
            st = os.statvfs(parent)
            free = st.f_bavail * st.f_frsize
            where = f"; {free // 1024} KiB free in {parent}"
    if not full and (free is None or free >= DISK_NEARLY_FULL_BYTES):
        return None  # an I/O error with room to spare: not a full disk
    return (f"database {shown}: the disk is full (SQLITE_FULL/ENOSPC{where}); "
            f"free some space and run again (what is recorded is kept)")


def _sqlite_error(shown: str, exc: BaseException) -> StoreError:
    """The one-line :class:`StoreError` for an sqlite3 error on database ``shown``."""
    msg = _one_line(exc)
    full = disk_full_message(shown, msg)
    if full:
        return DatabaseError(full)
    if "file is not a database" in msg:
        return NotAPedictlDatabase(f"{shown} is not a pedictl database ({msg})")
    return DatabaseError(f"database {shown}: {msg}")


class SqliteReader(ReadQueries):
    """A read-only SQLite trial database through the standard library's ``sqlite3``: what the
    read commands open for a file path (``Store.open(path, create=False)`` gives the same
    answers through SQLAlchemy). Connections are ``query_only``; a file or directory that may
    not be written is opened through a read-only URI. Use as a context manager or close()."""

    readonly = True

    def __init__(self, con: sqlite3.Connection, name: str, revision: str) -> None:
        self._con = con
        self.name = name
        self.revision = revision

    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> SqliteReader:
        """Open the database file ``path`` for reading, with the checks and errors of
        ``Store.open(path, create=False)``."""
        shown = os.fspath(path)
        path = Path(path)
        _precheck_sqlite_file(path, shown, create=False)
        try:
            if _writable_sqlite_file(path):
                con = sqlite3.connect(path, check_same_thread=False)
            else:
                con = _readonly_creator(path, shown)()
            con.isolation_level = None  # transactions are the reader's own BEGIN ... COMMIT
            con.execute(f"PRAGMA busy_timeout = {SQLITE_BUSY_TIMEOUT_MS}")
            con.execute("PRAGMA query_only = ON")  # "read commands never write", enforced
        except sqlite3.Error as exc:
            raise _sqlite_error(shown, exc) from None
        reader = cls(con, shown, "")
        try:
            known = known_revisions()[1]
            with reader._read() as q:
                tables = {n for (n,) in q("SELECT name FROM sqlite_master WHERE type = 'table' "
                                          "AND name NOT LIKE 'sqlite~_%' ESCAPE '~'")}
                ident = identify(tables, lambda: [r for (r,) in q("SELECT version_num FROM alembic_version")], known)
                check_schema_matches(ident, shown, tables,
                                     lambda t: {row[1] for row in q(f'PRAGMA table_info("{t}")')})
            check_readable(ident, shown, known)
        except BaseException:
            con.close()
            raise
        reader.revision = ident.revision or ""
        return reader

    @contextlib.contextmanager
    def _read(self) -> Iterator[Query]:
        con, shown = self._con, self.name

        def q(sql: str, params: Any = ()) -> list:
            return con.execute(sql, params).fetchall()

        try:
            con.execute("BEGIN")  # one snapshot for every statement of the read
            try:
                yield q
            finally:
                con.execute("ROLLBACK")  # nothing was written: just end the transaction
        except StoreError:
            raise
        except CorruptValue as exc:
            raise DatabaseError(f"database {shown}: {exc}") from None
        except sqlite3.Error as exc:
            raise _sqlite_error(shown, exc) from None

    def close(self) -> None:
        self._con.close()


def sqlite_files(path: Path) -> list[Path]:
    """The files of the SQLite database ``path``: itself, its -wal, -shm and -journal."""
    return [path, Path(f"{path}-wal"), Path(f"{path}-shm"), Path(f"{path}-journal")]
