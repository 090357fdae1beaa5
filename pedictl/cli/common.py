"""What every command shares: the exit codes, the CLI's exceptions, the option types, the
``--db`` and ``--json`` options, store errors mapped to exit codes, and the store opened
read-only.

Exit codes: 0 done; 1 a gate failed; 2 usage error (click's own), an asked-for trial or run
that does not exist, other bad input found after parsing; 3 database or harness error.
Imports nothing heavy (no SQLAlchemy, numpy or matplotlib): ``pedictl --help`` builds on it.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any, TypeVar

import click
from rich.console import Console

from pedictl.execution.validate import MAX_SEED as MAX_ID  # ids and seeds: signed 64-bit integers

if TYPE_CHECKING:  # the store is imported when a command runs
    from pedictl.store.reader import ReadQueries, StoreError

DEFAULT_DB = "./trials.db"
EXIT_GATE_FAILED = 1
EXIT_BAD_REFERENCE = 2
EXIT_HARNESS_ERROR = 3

F = TypeVar("F", bound=Callable[..., Any])


# --------------------------------------------------------------------------- errors


class HarnessError(click.ClickException):
    """A database or harness failure at the CLI edge: one line on stderr, exit code 3."""

    exit_code = EXIT_HARNESS_ERROR


class BadReference(click.ClickException):
    """A trial or run id that names nothing: bad input, exit 2 like click's usage errors
    (exit 1 is kept for failed gates, so a script can tell the two apart)."""

    exit_code = EXIT_BAD_REFERENCE


class BadInput(click.ClickException):
    """Bad input found after parsing (an in-memory --db for run, an output that is a
    database, a campaign that cannot run): one line on stderr, exit 2."""

    exit_code = EXIT_BAD_REFERENCE


def to_click_error(exc: StoreError) -> click.ClickException:
    """Map a store error to its CLI exception: a missing trial/run or a malformed --db is
    the user's bad input (exit 2); everything else is the database's or harness's (exit 3)."""
    from pedictl.store.reader import BadDatabaseURL, NoTrajectory, RunNotFound, TrialNotFound

    if isinstance(exc, (TrialNotFound, RunNotFound, NoTrajectory, BadDatabaseURL)):
        return BadReference(str(exc))
    return HarnessError(str(exc))


# --------------------------------------------------------------------------- option types


class _Id(click.ParamType):
    """A row id: an integer in 1..2^63-1 (a larger one cannot name a row in any database,
    and would overflow the driver)."""

    name = "ID"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> int:
        try:
            n = int(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not an integer id", param, ctx)
        if not 1 <= n <= MAX_ID:
            self.fail(f"{value} is not a valid id (1..{MAX_ID})", param, ctx)
        return n


ID_TYPE = _Id()


class FiniteFloat(click.ParamType):
    """A float in [lo, hi], refusing NaN and infinities (click's FloatRange lets NaN through:
    every comparison with NaN is false)."""

    name = "FLOAT"

    def __init__(self, lo: float, hi: float) -> None:
        self.lo, self.hi = lo, hi

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> float:
        try:
            v = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not (math.isfinite(v) and self.lo <= v <= self.hi):
            self.fail(f"{value} is not in the range {self.lo:g} <= x <= {self.hi:g}", param, ctx)
        return v


def Fraction() -> FiniteFloat:  # noqa: N802 (reads like a type)
    """A success-rate gate in [0, 1]; ``nan`` (which would pass every gate) is refused."""
    return FiniteFloat(0.0, 1.0)


def stderr_console() -> Console:
    """The console for progress and per-trial lines. When stderr is not a terminal (CI logs,
    a file), lines are never wrapped at 80 columns: one trial, one line."""
    console = Console(stderr=True, highlight=False)
    if not console.is_terminal:
        console = Console(stderr=True, highlight=False, soft_wrap=True)
    return console


@contextlib.contextmanager
def store_errors() -> Iterator[None]:
    """Convert :class:`StoreError` raised inside into the matching click exception."""
    try:
        yield
    except Exception as exc:
        # A StoreError can only come from an imported store: this import is then free.
        from pedictl.store.reader import StoreError

        if isinstance(exc, StoreError):
            raise to_click_error(exc) from exc
        raise


def is_in_memory(db: str) -> bool:
    """Whether ``--db`` names an in-memory SQLite database ('', ':memory:', 'sqlite://', ...).
    A plain file path is answered without importing SQLAlchemy."""
    from pedictl.store.connect import _is_file_path

    if _is_file_path(db):
        return False
    from pedictl.store.writer import is_in_memory as of_url

    with store_errors():
        try:
            return of_url(db)
        except ValueError:  # not a URL: Store.open names what is wrong with it
            return False


def refuse_in_memory(db: str, why: str) -> None:
    """Exit 2 for an in-memory ``--db``: a read would find nothing, a write would be lost."""
    if is_in_memory(db):
        raise BadInput(f"--db {db!r} is an in-memory database, which {why}; "
                       f"give a file path or a server URL")


@contextlib.contextmanager
def open_readonly(db: str) -> Iterator[ReadQueries]:
    """The store at ``db`` (path or URL), opened without creating or writing anything (a file
    path through the standard library's sqlite3: no SQLAlchemy import, see pedictl.store.reader)."""
    from pedictl.store.connect import open_reader

    refuse_in_memory(db, "holds no trials")
    with store_errors():
        store = open_reader(db)
        try:
            yield store
        finally:
            store.close()


def db_option(f: F) -> F:
    """The ``--db`` option shared by every command."""
    return click.option(
        "--db", default=DEFAULT_DB, show_default=True, metavar="PATH|URL",
        help="Trial database: a file path or an SQLAlchemy URL.",
    )(f)


def json_option(f: F) -> F:
    return click.option("--json", "as_json", is_flag=True, help="Print plain JSON instead.")(f)


# --------------------------------------------------------------------------- formatting


def _jsonable(obj: Any) -> Any:
    """NaN and ±inf have no JSON spelling: write them as null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj
