"""Export of a trial's recorded trajectory to CSV.

One column per channel, headed ``name [unit]`` (just ``name`` when the unit is empty), one row
per control tick. Floats are written so that they read back exactly: float64 with Python's
``repr`` (shortest round-trip text), float32 with numpy's shortest float32 text; integers as
integers, bools as 0/1.
"""

from __future__ import annotations

import contextlib
import csv
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

import numpy as np

from pedictl.records import Trajectory


def column_header(name: str, unit: str) -> str:
    """``"x [m]"``, or ``"mode"`` for a dimensionless channel."""
    return f"{name} [{unit}]" if unit else name


def _column_text(data: np.ndarray) -> list[str]:
    """Exact text of every sample of one channel."""
    kind = data.dtype.kind
    if kind == "b":
        return ["1" if v else "0" for v in data.tolist()]
    if kind in "iu":
        return [str(v) for v in data.tolist()]
    if data.dtype == np.float64:
        return [repr(v) for v in data.tolist()]
    # float32/float16: numpy prints the shortest text that parses back to the same value
    # (tolist() would widen to float64 and print e.g. 0.10000000149011612 for 0.1f).
    return data.astype(str).tolist()


def write_csv(traj: Trajectory, out: TextIO) -> int:
    """Write ``traj`` as CSV to ``out``; returns the number of data rows (ticks)."""
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([column_header(c.name, c.unit) for c in traj.channels])
    columns = [_column_text(np.asarray(c.data)) for c in traj.channels]
    writer.writerows(zip(*columns))
    return len(traj)


class OutputRefused(ValueError):
    """The output path is a database (the one being read, or any SQLite file): refused."""


class OutputFailed(OSError):
    """The output could not be written (missing directory, permissions, a full disk)."""


SQLITE_HEADER = b"SQLite format 3\x00"


def check_output(path: str | os.PathLike[str], protected: Sequence[Path] = ()) -> None:
    """Refuse to write onto a database: any of ``protected`` (the database being read and
    its -wal/-shm files) or any existing SQLite file. Raises :class:`OutputRefused`."""
    p = Path(path)
    for db in protected:
        try:
            same = p.resolve() == db.resolve() or (p.exists() and db.exists() and os.path.samefile(p, db))
        except OSError:
            same = False
        if same:
            raise OutputRefused(f"{path} is the database being read ({db.name}); "
                                f"refusing to overwrite it")
    try:
        if p.is_file():
            with open(p, "rb") as fh:
                if fh.read(16) == SQLITE_HEADER:
                    raise OutputRefused(f"{path} is an SQLite database; refusing to overwrite it")
    except OSError:
        pass  # unreadable: the write below will say why


def write_csv_file(traj: Trajectory, path: str | os.PathLike[str],
                   protected: Sequence[Path] = ()) -> int:
    """Write ``traj`` as CSV to the file ``path``; returns the number of rows.

    A regular file is written to a temporary file beside it and renamed into place, so that
    a failure (a full disk) never leaves a half-written export nor destroys an older one. A
    device or pipe (``/dev/stdout``, a FIFO) is written directly. Raises
    :class:`OutputRefused` for a database and :class:`OutputFailed` for any I/O error."""
    check_output(path, protected)
    p = Path(path)
    try:
        if p.exists() and not p.is_file():
            with open(p, "w", encoding="utf-8", newline="") as fh:
                n = write_csv(traj, fh)
            return n
        parent = p.parent if str(p.parent) else Path(".")
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{p.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
                n = write_csv(traj, fh)
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, p)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        return n
    except OSError as exc:
        raise OutputFailed(exc.errno, f"cannot write {path}: {exc.strerror or exc}") from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
