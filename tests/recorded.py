"""Recorded trial databases made once per test session and copied into each test that reads them.

A real trial costs seconds of physics; the tests that only read its record (render, export, …)
need not run the same trial again each. The first test to ask for a database runs the CLI
command that writes it; every other test of the session, on any pytest-xdist worker, waits for
that one (a file lock beside the workers' shared temporary root) and copies the finished file.
"""

from __future__ import annotations

import fcntl
import shutil
import sqlite3
from pathlib import Path

import pytest
from click.testing import CliRunner

from pedictl.cli.main import cli

# name -> the ``pedictl`` arguments that record it (``--db PATH`` is appended).
COMMANDS: dict[str, list[str]] = {
    "mount-stool-level": ["run", "mount-stool-level", "--trials", "1"],  # a fresh seed, as a user's run
    "hop-level-seed-3": ["run", "hop-level", "--trials", "1", "--seed", "3"],
}


def _shared_root(factory: pytest.TempPathFactory) -> Path:
    """A directory every xdist worker of this session sees (the parent of the workers' own
    base temporaries); the session's base temporary when it runs alone."""
    base = factory.getbasetemp()
    return base.parent if base.name.startswith("popen-gw") else base


def recorded(factory: pytest.TempPathFactory, name: str) -> Path:
    """The session's database ``name`` (of COMMANDS): made by the first caller, read-only after.
    Copy it (:func:`copy_recorded`) before anything writes to it."""
    root = _shared_root(factory) / "recorded"
    root.mkdir(exist_ok=True)
    db = root / f"{name}.db"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file is closed
        if not db.exists():
            part = root / f"{name}.part.db"
            res = CliRunner().invoke(cli, [*COMMANDS[name], "--db", str(part)], catch_exceptions=False)
            assert res.exit_code == 0, res.output
            con = sqlite3.connect(part)  # everything into the main file: a copy of it is whole
            con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            con.close()
            assert not Path(f"{part}-wal").exists() or Path(f"{part}-wal").stat().st_size == 0
            part.rename(db)  # only a complete database goes by the final name
    return db


def copy_recorded(factory: pytest.TempPathFactory, name: str, dest: Path) -> Path:
    """A private copy of the session's database ``name`` at ``dest``."""
    shutil.copyfile(recorded(factory, name), dest)
    return dest
