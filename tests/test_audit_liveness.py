"""A run whose writer is alive on this host is running, however long it is silent (stopped
with SIGSTOP): not abandoned, not resumable. A writer that finds its next trial index saved by
another (the run resumed meanwhile) says so and leaves the run's status alone."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

import campaign_fakes
from factories import make_run_info
from pedictl.execution import backends, catalog
from pedictl.store import reader as store_read
from pedictl.execution import campaign as camp
from pedictl.cli.main import cli
from pedictl.records import RunStatus
from pedictl.store.writer import Store
from pedictl.store.reader import run_state


@pytest.fixture
def fake_world(monkeypatch):
    for name, case in campaign_fakes.CASES.items():
        monkeypatch.setitem(catalog.CASES, name, case)
    monkeypatch.setitem(backends.BACKENDS, "fake", lambda **kw: campaign_fakes.InfoBackend())


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def test_a_live_writer_is_running_however_silent_and_a_reused_pid_is_not() -> None:
    host = socket.gethostname()
    began = store_read._pid_started_at(os.getpid())
    if began is None:
        pytest.skip("needs /proc")
    beat = began + 5.0  # this process beat after it started, then went silent for 1000 s
    assert run_state("running", host, os.getpid(), beat, beat, beat + 1000) == "running"
    # A heartbeat from before this process started: the pid was another writer's.
    old = began - 100.0
    assert run_state("running", host, os.getpid(), old, old, began + 10) == "abandoned"


def test_a_stopped_writer_is_not_abandoned_and_resume_is_refused(tmp_path: Path, fake_world,
                                                                  monkeypatch) -> None:
    monkeypatch.setattr(store_read, "HEARTBEAT_STALE_S", 0.0)  # every heartbeat already stale
    db = tmp_path / "t.db"
    writer = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        os.kill(writer.pid, signal.SIGSTOP)
        plan = camp.prepare([camp.Cell("push", 2, {}, "fake")], 1)
        info = dataclasses.replace(make_run_info("push", "fake", seed=1, n_trials=2), config=plan.config,
                                   host=socket.gethostname(), started_at=time.time())
        with Store.open(db) as s:
            s.begin_run(info, pid=writer.pid)
        (run,) = json.loads(invoke("runs", "--json", "--db", str(db)).stdout)
        assert run["status"] == "running"
        res = invoke("run", "--resume", "1", "--db", str(db))
        assert res.exit_code == 2 and f"pid {writer.pid}" in res.stderr and "still running" in res.stderr
        with Store.open(db, create=False) as s:
            assert s.saved_indexes(1) == set()
    finally:
        writer.kill()
        writer.wait()
    (run,) = json.loads(invoke("runs", "--json", "--db", str(db)).stdout)
    assert run["status"] == "abandoned"


def test_a_writer_whose_run_was_resumed_meanwhile_leaves_it_completed(tmp_path: Path, fake_world,
                                                                       monkeypatch) -> None:
    db = tmp_path / "t.db"
    real = camp.execute_task
    calls = {"n": 0}

    def resumed_elsewhere_during_the_second(task):
        calls["n"] += 1
        rec = real(task)
        if calls["n"] == 2:  # while this writer was stopped, another resumed and completed the run
            with Store.open(db) as other:
                other.reopen_run(1, host="otherhost", pid=4242)
                other.save_trial(1, rec, config_hash=task.config_hash)
                other.end_run(1, RunStatus.COMPLETED, time.time())
        return rec

    monkeypatch.setattr(camp, "execute_task", resumed_elsewhere_during_the_second)
    res = invoke("run", "push", "--backend", "fake", "--trials", "2", "--seed", "1", "--db", str(db))
    assert res.exit_code == 3, res.output
    assert "trial index 1 was saved meanwhile by another writer" in res.stderr
    assert "UNIQUE" not in res.stderr
    with Store.open(db, create=False) as s:
        run = s.get_run(1)
        assert run.status is RunStatus.COMPLETED and run.n_saved == 2 and run.host == "otherhost"
