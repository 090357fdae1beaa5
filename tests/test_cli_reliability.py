"""Bad input and faults through the CLI (layer 4): each row of issue 11's defect list, with
its exit code and message, on fake cases (no physics) unless a real world is needed."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from fakes import FakeBackend, PushBehavior
from pedictl.execution import backends
from pedictl.execution import catalog
from pedictl.cli.main import cli
from pedictl.records import RunStatus
from pedictl.store.writer import Store

TESTS = Path(__file__).resolve().parent
LONG_REASON = "the toe slipped " * 20  # ~320 characters: would wrap at 80 columns


class SlowBackend(FakeBackend):
    """A fake world that takes ``tick_s`` of wall time per tick (for signal tests)."""

    def __init__(self, tick_s: float = 0.0, **kw: object) -> None:
        super().__init__(**kw)
        self.tick_s = tick_s

    def step(self) -> None:
        if self.tick_s:
            time.sleep(self.tick_s)
        super().step()

    def engine_info(self) -> dict:
        return {"backend": "fake"}


class LongReasonPush(PushBehavior):
    def judge(self, traj, transitions, predictions, truncated):
        j = super().judge(traj, transitions, predictions, truncated)
        j.reasons = [LONG_REASON]  # type: ignore[attr-defined]
        return j


@pytest.fixture
def fake_world(monkeypatch):
    monkeypatch.setitem(backends.BACKENDS, "fake", lambda **kw: SlowBackend())
    case = catalog.Case("push", "fake push", lambda overrides=None: PushBehavior(**(overrides or {})),
                        {"goal_m": 0.01, "force": 1.0})
    monkeypatch.setitem(catalog.CASES, "push", case)


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def one_line(text: str) -> str:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1, text
    assert "Traceback" not in text
    return lines[0]


def filled_db(tmp_path: Path) -> Path:
    from factories import fill_store

    db = tmp_path / "r.db"
    with Store.open(db) as s:
        fill_store(s, n_ticks=50)
    return db


# --------------------------------------------------------------------------- data kept


def test_export_refuses_to_overwrite_the_database(tmp_path: Path) -> None:
    db = filled_db(tmp_path)
    before = db.read_bytes()
    for target in (db, Path(f"{db}-wal"), tmp_path / "." / "r.db"):
        res = invoke("export", "1", "--db", str(db), "-o", str(target))
        assert res.exit_code == 2, res.output
        assert "refusing to overwrite" in one_line(res.stderr)
    assert db.read_bytes() == before
    with Store.open(db, create=False) as s:
        assert len(s.list_trials()) == 10


def test_export_refuses_to_overwrite_any_sqlite_database(tmp_path: Path) -> None:
    db = filled_db(tmp_path)
    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE t (a)")
    con.commit()
    con.close()
    before = other.read_bytes()
    res = invoke("export", "1", "--db", str(db), "-o", str(other))
    assert res.exit_code == 2 and "SQLite database" in res.stderr
    assert other.read_bytes() == before


@pytest.mark.parametrize("mem", ["", "sqlite://", ":memory:", "sqlite:///:memory:"])
def test_run_refuses_in_memory_databases(tmp_path: Path, mem: str, fake_world) -> None:
    res = invoke("run", "push", "--backend", "fake", "--trials", "1", "--db", mem)
    assert res.exit_code == 2
    assert "in-memory" in one_line(res.stderr)


def test_export_to_an_unwritable_path_exits_3(tmp_path: Path) -> None:
    db = filled_db(tmp_path)
    res = invoke("export", "1", "--db", str(db), "-o", str(tmp_path / "no" / "dir" / "x.csv"))
    assert res.exit_code == 3
    assert "cannot write" in one_line(res.stderr)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_export_to_a_full_disk_is_one_line_exit_3(tmp_path: Path) -> None:
    db = filled_db(tmp_path)
    res = invoke("export", "1", "--db", str(db), "-o", "/dev/full")
    assert res.exit_code == 3
    assert "No space left" in one_line(res.stderr)


def test_a_failed_export_leaves_an_older_file_intact(tmp_path: Path, monkeypatch) -> None:
    from pedictl.analysis import export as export_lib

    db = filled_db(tmp_path)
    out = tmp_path / "x.csv"
    out.write_text("older export\n")

    def broken(traj, fh):
        fh.write("half a ro")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(export_lib, "write_csv", broken)
    res = invoke("export", "1", "--db", str(db), "-o", str(out))
    assert res.exit_code == 3
    assert out.read_text() == "older export\n"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".x.csv")) == []


# --------------------------------------------------------------------------- bad values


@pytest.mark.parametrize("args, needle", [
    (["--max-time", "nan"], "--max-time"),
    (["--max-time", "inf"], "--max-time"),
    (["--max-time", "1e300"], "--max-time"),
    (["--seed", str(2**63)], "--seed"),
    (["--seed", "-1"], "--seed"),
    (["--min-success", "nan"], "--min-success"),
    (["--set", "goal_m=nan"], "goal_m"),
    (["--set", "goal_m=inf"], "goal_m"),
    (["--set", "goal_m=5"], "goal_m"),
    (["--jobs", "0"], "--jobs"),
    (["--resume", str(2**63)], "--resume"),
    (["--executor", "dask"], "--scheduler"),
])
def test_out_of_range_options_exit_2_and_leave_no_run(tmp_path: Path, fake_world, args, needle) -> None:
    db = tmp_path / "t.db"
    res = invoke("run", "push", "--backend", "fake", "--trials", "1", "--db", str(db), *args)
    assert res.exit_code == 2, res.output
    assert needle in res.output
    assert "Traceback" not in res.output
    assert not db.exists()  # nothing created, so no empty failed run


def test_range_checks_of_real_case_parameters(tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    for bad in ("ground_friction=nan", "ground_friction=-5", "ground_friction=0",
                "crouch_extension_m=nan", "crouch_extension_m=0.5", "mu=inf"):
        res = invoke("run", "hop-level", "--trials", "1", "--db", str(db), "--set", bad)
        assert res.exit_code == 2, (bad, res.output)
        assert bad.split("=")[0] in res.output and "out of range" in res.output
    assert not db.exists()


@pytest.mark.parametrize("args", [
    ["report", "--min-success", "nan"],
    ["show", str(2**63)],
    ["export", str(2**63)],
    ["trials", "--run", str(2**64)],
    ["report", "--run", str(2**63)],
    ["show", "0"],
])
def test_read_commands_refuse_bad_numbers_with_exit_2(tmp_path: Path, args) -> None:
    db = filled_db(tmp_path)
    res = invoke(*args, "--db", str(db))
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output


def test_report_and_trials_of_a_missing_run_exit_2(tmp_path: Path) -> None:
    db = filled_db(tmp_path)
    for cmd in ("report", "trials"):
        res = invoke(cmd, "--run", "999", "--db", str(db))
        assert res.exit_code == 2
        assert "no run with id 999" in one_line(res.stderr)


# --------------------------------------------------------------------------- no tracebacks


def test_a_url_whose_driver_is_missing_is_one_line_exit_3(tmp_path: Path, fake_world) -> None:
    pytest.importorskip("sqlalchemy")
    try:
        import psycopg  # noqa: F401
        pytest.skip("psycopg is installed")
    except ImportError:
        pass
    url = "postgresql+psycopg://u@127.0.0.1:1/x"
    for args in (["run", "push", "--backend", "fake", "--trials", "1"], ["report"], ["runs"]):
        res = invoke(*args, "--db", url)
        assert res.exit_code == 3, res.output
        assert "driver 'psycopg' is not installed" in one_line(res.stderr)


def test_an_unknown_kind_of_database_is_usage_exit_2(tmp_path: Path) -> None:
    res = invoke("report", "--db", "foo://bar")
    assert res.exit_code == 2 and "unknown kind of database" in one_line(res.stderr)


def test_corrupt_json_in_the_database_is_one_line_exit_3(tmp_path: Path) -> None:
    db = filled_db(tmp_path)
    con = sqlite3.connect(db)
    con.execute("UPDATE trials SET params = '{bad' WHERE id = 1")
    con.execute("UPDATE runs SET config = 'nope' WHERE id = 1")
    con.commit()
    con.close()
    res = invoke("show", "1", "--db", str(db))
    assert res.exit_code == 3 and "corrupt" in one_line(res.stderr)
    res = invoke("runs", "--db", str(db))
    assert res.exit_code == 3 and "corrupt" in one_line(res.stderr)
    assert invoke("trials", "--db", str(db)).exit_code == 0  # listing never parses params


def test_paths_with_rich_markup_brackets(tmp_path: Path, fake_world) -> None:
    d = tmp_path / "x[" / "]y"  # the path holds "x[/]y": rich's closing tag
    d.mkdir(parents=True)
    db = d / "[bold]t.db"
    res = invoke("run", "push", "--backend", "fake", "--trials", "1", "--db", str(db))
    assert res.exit_code == 0, res.output
    assert f"recorded in {db}" in res.stderr  # printed literally, not read as markup
    for cmd in (["report"], ["runs"], ["trials"], ["show", "1"]):
        res = invoke(*cmd, "--db", str(db))
        assert res.exit_code == 0, (cmd, res.output)


def test_ctrl_c_outside_the_trial_loop_exits_130(tmp_path: Path, monkeypatch) -> None:
    import pedictl.cli.main as cli_mod
    import pedictl.store.reader as store_read

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    # A read command opens a file path through the sqlite3 reader.
    monkeypatch.setattr(store_read.SqliteReader, "open", classmethod(lambda cls, *a, **kw: interrupted()))
    monkeypatch.setattr(sys, "argv", ["pedictl", "report", "--db", str(tmp_path / "x.db")])
    with pytest.raises(SystemExit) as exc:
        cli_mod.main()
    assert exc.value.code == 130


def test_gui_without_a_display_exits_2_before_anything(tmp_path: Path, monkeypatch) -> None:
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is for X11/Wayland")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    db = tmp_path / "t.db"
    res = invoke("run", "hop-level", "--gui", "--db", str(db))
    assert res.exit_code == 2 and "display" in res.stderr
    assert not db.exists()


# --------------------------------------------------------------------------- logs


def test_trial_lines_are_one_line_each_when_stderr_is_not_a_terminal(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(backends.BACKENDS, "fake", lambda **kw: SlowBackend())
    case = catalog.Case("push-long", "push, long reason",
                        lambda overrides=None: LongReasonPush(goal_m=10.0), {"goal_m": 10.0})
    monkeypatch.setitem(catalog.CASES, "push-long", case)
    db = tmp_path / "t.db"
    res = invoke("run", "push-long", "--backend", "fake", "--trials", "2", "--max-time", "0.1",
                 "--db", str(db))
    assert res.exit_code == 0, res.output
    trial_lines = [ln for ln in res.stderr.splitlines() if ln.startswith("trial ")]
    assert len(trial_lines) == 2
    for ln in trial_lines:
        assert ln.rstrip().endswith(LONG_REASON.strip()), ln


# --------------------------------------------------------------------------- signals

_SCRIPT = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {tests!r})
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

    backends.BACKENDS["fake"] = lambda **kw: Slow()
    catalog.CASES["push"] = catalog.Case(
        "push", "fake push", lambda overrides=None: PushBehavior(**(overrides or {{}})),
        {{"goal_m": 0.01, "force": 1.0}})
    sys.argv = ["pedictl", "run", "push", "--backend", "fake", "--trials", "40",
                "--seed", "5", "--db", sys.argv[1]]
    cli_mod.main()
""")


def _start_run(tmp_path: Path, db: Path) -> subprocess.Popen:
    script = tmp_path / "run_push.py"
    script.write_text(_SCRIPT.format(tests=str(TESTS)))
    return subprocess.Popen([sys.executable, str(script), str(db)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_for_trials(db: Path, n: int, proc: subprocess.Popen, timeout_s: float = 60) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"run ended early: {proc.stderr.read()}")
        if db.exists():
            try:
                con = sqlite3.connect(db, timeout=5)
                k = con.execute("SELECT count(*) FROM trials").fetchone()[0]
                con.close()
                if k >= n:
                    return
            except sqlite3.OperationalError:
                pass
        time.sleep(0.05)
    pytest.fail("trials did not appear")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_signals_end_the_run_honestly(tmp_path: Path, sig: int) -> None:
    db = tmp_path / "t.db"
    proc = _start_run(tmp_path, db)
    _wait_for_trials(db, 3, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    with Store.open(db, create=False) as s:
        run = s.list_runs()[0]
        assert run.status == RunStatus.INTERRUPTED and run.shown_status == "interrupted"
        assert 3 <= run.n_saved < 40
        assert run.ended_at is not None


def test_a_killed_run_is_abandoned_and_resume_completes_it(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    proc = _start_run(tmp_path, db)
    _wait_for_trials(db, 5, proc)
    proc.kill()
    proc.wait(timeout=30)
    res = invoke("runs", "--json", "--db", str(db))
    assert res.exit_code == 0
    (run,) = json.loads(res.stdout)
    assert run["status"] == "abandoned" and run["stored_status"] == "running"
    assert run["pid"] == proc.pid
    rep = invoke("report", "--json", "--db", str(db))
    assert json.loads(rep.stdout)["unfinished_runs"] == [{"run": 1, "status": "abandoned"}]
    assert "abandoned" in invoke("report", "--db", str(db)).stderr
    # --resume runs exactly the missing trials: 40 distinct trials, the run completed.
    res = invoke("run", "--resume", "1", "--db", str(db), "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["resumed"] and out["skipped"] == run["n_saved"]
    with Store.open(db, create=False) as s:
        r = s.get_run(1)
        assert r.status == RunStatus.COMPLETED and r.shown_status == "completed"
        trials = s.list_trials(run_id=1)
        assert sorted(t.idx for t in trials) == list(range(40))
        assert len({t.key for t in trials}) == 40
    assert json.loads(invoke("report", "--json", "--db", str(db)).stdout)["unfinished_runs"] == []
    # Nothing left to resume: exit 0, nothing run.
    again = invoke("run", "--resume", "1", "--db", str(db))
    assert again.exit_code == 0 and "nothing to resume" in again.stderr
