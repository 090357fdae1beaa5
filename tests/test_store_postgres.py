"""Every command against a real PostgreSQL server (``postgresql+psycopg://``): migrations, run,
report, show, export, runs, resume, read-only transactions.

The server is ``PEDICTL_TEST_PG_URL`` when set; otherwise this module starts a throwaway one
(Debian's ``postgresql`` binaries: initdb + pg_ctl in a temp directory, on a free loopback
port, as the ``postgres`` user when run as root) and stops it at the end. Skipped when
neither is possible, unless ``PEDICTL_TEST_PG_REQUIRED=1`` (CI), where that is a failure.
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import socket
import subprocess
import tempfile
import uuid
from pathlib import Path

import pytest
from click.testing import CliRunner

import campaign_fakes
from campaign_fakes import fake_world  # noqa: F401  (a fixture)
from pedictl.execution import backends
from pedictl.execution import catalog
from pedictl.execution import campaign as camp
from pedictl.cli.main import cli
from pedictl.records import RunStatus
from pedictl.store.writer import Store, known_revisions

REQUIRED = os.environ.get("PEDICTL_TEST_PG_REQUIRED") == "1"


def _unavailable(why: str):
    if REQUIRED:
        pytest.fail(f"PostgreSQL tests required but: {why}")
    pytest.skip(why)


def _pg_bin(name: str) -> str | None:
    found = shutil.which(name)
    if found:
        return found
    hits = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return hits[-1] if hits else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def pg_server():
    """A server URL without a database name (each test makes its own database)."""
    try:
        import psycopg  # noqa: F401
    except ImportError:
        _unavailable("the psycopg driver is not installed (pip install 'psycopg[binary]')")
    url = os.environ.get("PEDICTL_TEST_PG_URL")
    if url:
        yield url.rsplit("/", 1)[0]
        return
    initdb, pg_ctl = _pg_bin("initdb"), _pg_bin("pg_ctl")
    if not (initdb and pg_ctl):
        _unavailable("no PostgreSQL server binaries (apt-get install postgresql)")
    root = Path(tempfile.mkdtemp(prefix="pedictl-pg-"))
    as_user: list[str] = []
    if os.geteuid() == 0:  # postgres refuses to run as root
        if shutil.which("runuser") is None:
            _unavailable("running as root without runuser(1)")
        shutil.chown(root, "postgres")
        as_user = ["runuser", "-u", "postgres", "--"]
    port = _free_port()
    data = root / "data"
    try:
        subprocess.run(as_user + [initdb, "-D", str(data), "-A", "trust", "-U", "pedictl"],
                       check=True, capture_output=True, timeout=120)
        subprocess.run(as_user + [pg_ctl, "-D", str(data), "-l", str(root / "log"), "-w", "-t", "60",
                                  "-o", f"-k {root} -p {port} -c listen_addresses=127.0.0.1 -c fsync=off",
                                  "start"], check=True, capture_output=True, timeout=120)
    except (subprocess.SubprocessError, OSError) as exc:
        shutil.rmtree(root, ignore_errors=True)
        _unavailable(f"cannot start a PostgreSQL server: {exc}")
    try:
        yield f"postgresql+psycopg://pedictl@127.0.0.1:{port}"
    finally:
        subprocess.run(as_user + [pg_ctl, "-D", str(data), "-m", "fast", "-w", "stop"],
                       capture_output=True, timeout=120)
        shutil.rmtree(root, ignore_errors=True)


@pytest.fixture
def pg_url(pg_server: str) -> str:
    """A fresh, empty database on the server."""
    import psycopg

    name = f"t_{uuid.uuid4().hex[:12]}"
    plain = pg_server.replace("postgresql+psycopg://", "postgresql://")
    with psycopg.connect(f"{plain}/postgres", autocommit=True) as con:
        con.execute(f"CREATE DATABASE {name}")
    return f"{pg_server}/{name}"


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def test_every_command_on_postgresql(pg_url: str, fake_world, tmp_path: Path, monkeypatch) -> None:
    # run (the migrations create the schema), interrupted after 3 of 6 trials
    real = camp.execute_task
    calls = {"n": 0}

    def interrupted_on_fourth(task):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(camp, "execute_task", interrupted_on_fourth)
    res = invoke("run", "push", "--backend", "fake", "--trials", "6", "--seed", "3", "--db", pg_url)
    assert res.exit_code == 130, res.output
    monkeypatch.setattr(camp, "execute_task", real)
    # runs, resume
    (r,) = json.loads(invoke("runs", "--json", "--db", pg_url).stdout)
    assert r["status"] == "interrupted" and r["n_saved"] == 3
    res = invoke("run", "--resume", "1", "--db", pg_url, "--json")
    assert res.exit_code == 0, res.output
    # the same seed again: duplicates, not new trials
    assert invoke("run", "push", "--backend", "fake", "--trials", "6", "--seed", "3",
                  "--db", pg_url).exit_code == 0
    rep = json.loads(invoke("report", "--json", "--db", pg_url).stdout)
    (g,) = rep["groups"]
    assert g["n"] == 6 and g["duplicates"] == 6
    # show, trials, export
    show = json.loads(invoke("show", "1", "--json", "--db", pg_url).stdout)
    assert show["run"]["status"] == "completed" and show["case"] == "push"
    assert len(json.loads(invoke("trials", "--json", "--db", pg_url).stdout)) == 12
    out = tmp_path / "t1.csv"
    res = invoke("export", "1", "--db", pg_url, "-o", str(out))
    assert res.exit_code == 0, res.output
    assert out.read_text().splitlines()[0].startswith("t [s],")
    with Store.open(pg_url, create=False) as s:
        assert s.get_run(1).status == RunStatus.COMPLETED
        assert sorted(t.idx for t in s.list_trials(run_id=1)) == list(range(6))


def test_postgresql_stores_strict_json_and_reads_read_only(pg_url: str) -> None:
    import sqlalchemy as sa
    from factories import make_run_info, make_trial_record

    with Store.open(pg_url) as s:
        rid = s.begin_run(make_run_info())
        rec = make_trial_record()
        rec.params["draws"] = {"x": float("nan"), "y": float("inf")}
        tid = s.save_trial(rid, rec)
        assert s.revision == known_revisions()[0]
    with Store.open(pg_url, create=False) as s:
        assert s.get_trial(tid).params["draws"] == {"x": None, "y": None}
        with s.engine.connect() as conn, pytest.raises(sa.exc.DBAPIError, match="read-only"):
            conn.exec_driver_sql("DELETE FROM trials")


def test_unreachable_server_is_one_line_exit_3(fake_world) -> None:
    pytest.importorskip("psycopg")
    url = f"postgresql+psycopg://pedictl@127.0.0.1:{_free_port()}/x"
    for args in (["report"], ["run", "push", "--backend", "fake", "--trials", "1"]):
        res = invoke(*args, "--db", url)
        assert res.exit_code == 3, res.output
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and "connection" in lines[0].lower()
