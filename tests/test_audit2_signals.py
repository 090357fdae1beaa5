"""Signals through the whole process (``pedictl.cli.main.main``): several SIGINTs in a burst
print one line; SIGTERM and SIGHUP, during the trials or before them (the world being built),
end the command like Ctrl-C: exit 130, one line, finished trials kept, the run interrupted."""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from pedictl.records import RunStatus
from pedictl.store.writer import Store

TESTS = Path(__file__).resolve().parent

_SCRIPT = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {tests!r})
    DB, MARKER, BUILD_S = sys.argv[1], sys.argv[2], float(sys.argv[3])
    from pathlib import Path
    from fakes import FakeBackend, PushBehavior
    from pedictl.execution import backends
    from pedictl.execution import catalog
    import pedictl.cli.main as cli_mod

    class Slow(FakeBackend):
        def step(self):
            time.sleep(0.0005)
            super().step()
        def engine_info(self):
            return {{"backend": "fake"}}

    def slow_to_build(**kw):
        Path(MARKER).write_text("building")  # the world is being built: signal now
        time.sleep(BUILD_S)
        return Slow()

    backends.BACKENDS["fake"] = slow_to_build
    catalog.CASES["push"] = catalog.Case(
        "push", "fake push", lambda overrides=None: PushBehavior(**(overrides or {{}})),
        {{"goal_m": 0.01, "force": 1.0}})
    sys.argv = ["pedictl", "run", "push", "--backend", "fake", "--trials", "60",
                "--seed", "5", "--db", DB]
    cli_mod.main()
""")


def _start(tmp_path: Path, db: Path, build_s: float) -> tuple[subprocess.Popen, Path]:
    script = tmp_path / "run_push.py"
    script.write_text(_SCRIPT.format(tests=str(TESTS)))
    marker = tmp_path / "building"
    proc = subprocess.Popen([sys.executable, str(script), str(db), str(marker), str(build_s)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, marker


def _wait(cond, proc: subprocess.Popen, timeout_s: float = 60) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the run ended early: {proc.stderr.read()}")
        if cond():
            return
        time.sleep(0.02)
    pytest.fail("timed out")


def _n_trials(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        con = sqlite3.connect(db, timeout=5)
        try:
            return con.execute("SELECT count(*) FROM trials").fetchone()[0]
        finally:
            con.close()
    except sqlite3.OperationalError:
        return 0


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("trial ")]
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_burst_of_signals_prints_one_line_and_exits_130(tmp_path: Path, sig: int) -> None:
    db = tmp_path / "t.db"
    proc, _ = _start(tmp_path, db, 0.0)
    _wait(lambda: _n_trials(db) >= 3, proc)
    for _ in range(5):  # 10 ms apart: the later ones land in the clean-up of the first
        proc.send_signal(sig)
        time.sleep(0.01)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in _one_line(err)
    with Store.open(db, create=False) as s:
        run = s.list_runs()[0]
        assert run.status == RunStatus.INTERRUPTED and run.ended_at is not None
        assert 3 <= run.n_saved < 60


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_signal_before_the_trials_exits_130_with_one_line(tmp_path: Path, sig: int) -> None:
    db = tmp_path / "t.db"
    proc, marker = _start(tmp_path, db, 30.0)
    _wait(marker.exists, proc)  # planning: the backend is being built, nothing recorded yet
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (proc.returncode, err)
    assert _one_line(err) == "interrupted"
    assert _n_trials(db) == 0
