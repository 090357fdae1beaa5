"""Campaigns (layer 2 and 4): trial identity and honest counts, fresh seeds, resume, campaign
files, the object file read once, and the local process pool (same trials as serial, bit for
bit; Ctrl-C; a worker killed). Fake backend unless stated."""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import campaign_fakes
from campaign_fakes import fake_world  # noqa: F401  (a fixture)
from fakes import PushBehavior
from pedictl.execution import backends
from pedictl.execution import catalog
from pedictl.execution import campaign as camp
from pedictl.execution.campaign_file import CampaignFileError, load_campaign
from pedictl.cli.main import cli
from pedictl.records import Outcome, RunStatus
from pedictl.execution.runner import TrialSettings
from pedictl.store.writer import Store

REPO = Path(__file__).resolve().parents[1]
WIDE_STOOL = REPO / "examples" / "objects" / "wide_stool.toml"
WALL_CLOCK_CHANNELS = {"tick_compute", "qp_time"}  # measured compute times, not the trial


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def run_push(db: Path, *extra: str):
    res = invoke("run", "push", "--backend", "fake", "--trials", "2", "--db", str(db), *extra)
    assert res.exit_code == 0, res.output
    return res


# --------------------------------------------------------------------------- identity


def test_a_rerun_with_the_same_seed_does_not_inflate_report(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    run_push(db, "--seed", "5")
    run_push(db, "--seed", "5")  # bit-identical copies of the same two trials
    rep = json.loads(invoke("report", "--json", "--db", str(db)).stdout)
    (g,) = rep["groups"]
    assert g["n"] == 2 and g["successes"] == 2 and g["duplicates"] == 2
    assert rep["duplicates_ignored"] == 2
    assert "2 duplicate trial(s) ignored" in invoke("report", "--db", str(db)).stderr
    run_push(db, "--seed", "6")  # another seed: new trials, counted
    (g,) = json.loads(invoke("report", "--json", "--db", str(db)).stdout)["groups"]
    assert g["n"] == 4 and g["duplicates"] == 2


def test_different_overrides_are_different_trials(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    run_push(db, "--seed", "5")
    run_push(db, "--seed", "5", "--set", "goal_m=0.011")
    a, b = json.loads(invoke("report", "--json", "--db", str(db)).stdout)["groups"]
    # Not copies of each other (no duplicates), and not one experiment either: two rows.
    assert (a["n"], b["n"]) == (2, 2) and a["duplicates"] == b["duplicates"] == 0
    assert (a["variant"], b["variant"]) == ("-", "goal_m=0.011")


def test_default_seed_is_fresh_per_run_recorded_and_reproducible(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    run_push(db)
    run_push(db)
    with Store.open(db, create=False) as s:
        a, b = s.list_runs()
        assert a.seed != b.seed
        assert f"--seed {a.seed}" in a.command and a.config["seed_given"] is False
        first = s.list_trials(run_id=a.id)
    run_push(db, "--seed", str(a.seed))  # reproduces run a: its trials are duplicates
    with Store.open(db, create=False) as s:
        again = s.list_trials(run_id=3)
        assert [t.key for t in again] == [t.key for t in first]
        assert np.array_equal(s.get_trajectory(again[0].id).get("x"), s.get_trajectory(first[0].id).get("x"))


def test_runs_lists_status_and_counts(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    run_push(db, "--seed", "1")
    res = invoke("runs", "--json", "--db", str(db))
    (r,) = json.loads(res.stdout)
    assert r["status"] == "completed" and r["n_saved"] == 2 and r["n_trials"] == 2
    assert r["pid"] == os.getpid()
    table = invoke("runs", "--db", str(db)).stdout
    assert "completed" in table and "2/2" in table
    assert invoke("runs", "--status", "abandoned", "--db", str(db)).stdout.strip() == "No runs match."


# --------------------------------------------------------------------------- resume


def test_resume_runs_only_the_missing_trials(tmp_path: Path, fake_world, monkeypatch) -> None:
    db = tmp_path / "t.db"
    real = camp.execute_task
    calls = {"n": 0}

    def interrupted_on_fourth(task):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(camp, "execute_task", interrupted_on_fourth)
    res = invoke("run", "push", "--backend", "fake", "--trials", "6", "--seed", "3", "--db", str(db))
    assert res.exit_code == 130
    monkeypatch.setattr(camp, "execute_task", real)
    res = invoke("run", "--resume", "1", "--db", str(db), "--json")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["skipped"] == 3
    with Store.open(db, create=False) as s:
        run = s.get_run(1)
        assert run.status == RunStatus.COMPLETED and run.n_saved == 6
        assert sorted(t.idx for t in s.list_trials(run_id=1)) == list(range(6))
        assert len(s.list_runs()) == 1  # resumed in place, not a new run


def test_resume_refuses_options_a_run_fixes(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    run_push(db, "--seed", "1")
    for extra in (["push"], ["--trials", "3"], ["--seed", "2"], ["--set", "goal_m=0.02"]):
        res = invoke("run", "--resume", "1", "--db", str(db), *extra)
        assert res.exit_code == 2, (extra, res.output)
    assert invoke("run", "--resume", "9", "--db", str(db)).exit_code == 2  # no such run


def test_resume_refuses_a_live_run_and_a_changed_configuration(tmp_path: Path, fake_world, monkeypatch) -> None:
    db = tmp_path / "t.db"
    with Store.open(db) as s:
        plan = camp.prepare([camp.Cell("push", 3, {}, "fake")], 1)
        rid = s.begin_run(camp.RunInfo(command="x", case="push", backend="fake", seed=1, n_trials=3,
                                       config=plan.config, config_hash="h", versions={},
                                       git_commit=None, host=camp.socket.gethostname(), started_at=0.0))
    res = invoke("run", "--resume", str(rid), "--db", str(db))
    assert res.exit_code == 2 and "still running" in res.stderr  # this very process is its writer
    with Store.open(db) as s:
        s.end_run(rid, RunStatus.INTERRUPTED, 1.0)
    monkeypatch.setitem(catalog.CASES, "push", catalog.Case(
        "push", "fake push", lambda overrides=None: PushBehavior(**(overrides or {})),
        {"goal_m": 0.01, "force": 2.0}))  # a default changed since the run started
    res = invoke("run", "--resume", str(rid), "--db", str(db))
    assert res.exit_code == 2 and "no longer hashes the same" in res.stderr


# --------------------------------------------------------------------------- objects


def test_the_object_file_is_read_once_per_run(tmp_path: Path, fake_world, monkeypatch) -> None:
    obj = tmp_path / "my_stool.toml"
    shutil.copy(WIDE_STOOL, obj)
    original = hashlib.sha256(obj.read_bytes()).hexdigest()

    real = camp.execute_task
    calls = {"n": 0}

    def edit_after_first(task):
        rec = real(task)
        calls["n"] += 1
        if calls["n"] == 1:  # someone edits the file while the run goes on
            obj.write_text(obj.read_text().replace("radius_m = 0.22", "radius_m = 0.25"))
        return rec

    monkeypatch.setattr(camp, "execute_task", edit_after_first)
    db = tmp_path / "t.db"
    res = invoke("run", "push-object", "--backend", "fake", "--trials", "3", "--seed", "1",
                 "--set", f"object={obj}", "--db", str(db))
    assert res.exit_code == 0, res.output
    with Store.open(db, create=False) as s:
        details = [s.get_trial(t.id) for t in s.list_trials()]
        run = s.list_runs()[0]
    assert [d.params["seen_object_sha256"] for d in details] == [original] * 3
    assert [d.params["object_file"]["sha256"] for d in details] == [original] * 3
    assert run.config["cells"][0]["object"]["sha256"] == original
    assert len({t.config_hash for t in details}) == 1
    # The edited file is a different object: resuming that run would mix two.
    with Store.open(db) as s:
        s.end_run(run.id, RunStatus.INTERRUPTED, 1.0)
    res = invoke("run", "--resume", str(run.id), "--db", str(db))
    assert res.exit_code == 2 and "changed since the run started" in res.stderr


# --------------------------------------------------------------------------- campaign files


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def test_campaign_file_matrix_is_one_run_with_its_cells(tmp_path: Path, fake_world) -> None:
    f = _write(tmp_path, """
        name = "tiny"
        seed = 11
        trials = 2
        [[cells]]
        cases = ["push", "push-far"]
        sets = [{}, {goal_m = 0.015}]
        backend = "fake"
        [[cells]]
        case = "push"
        trials = 3
        set = {force = 2.0}
        backend = "fake"
    """.replace("\n        ", "\n"))
    spec = load_campaign(f)
    assert [(c.case, c.overrides, c.n_trials) for c in spec.cells] == [
        ("push", {}, 2), ("push", {"goal_m": "0.015"}, 2), ("push-far", {}, 2),
        ("push-far", {"goal_m": "0.015"}, 2), ("push", {"force": "2.0"}, 3)]
    db = tmp_path / "t.db"
    res = invoke("run", "--campaign", str(f), "--db", str(db), "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["campaign"] == "tiny" and out["trials"] == 11 and out["seed"] == 11
    with Store.open(db, create=False) as s:
        (run,) = s.list_runs()
        trials = s.list_trials(run_id=run.id)
        assert run.case == "campaign tiny" and run.n_trials == 11
        assert [t.cell for t in trials] == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4]
        assert sorted(t.idx for t in trials) == list(range(11))
        assert len({t.config_hash for t in trials}) == 5
        assert "--campaign" in run.command


@pytest.mark.parametrize("text, needle", [
    ("cells = 3", "at least one"),
    ("[[cells]]\ntrials = 2", "missing case"),
    ("[[cells]]\ncase = 'push'\ntrials = 0", "trials = 0"),
    ("[[cells]]\ncase = 'push'\ncolor = 'red'", "unknown key color"),
    ("speed = 1\n[[cells]]\ncase = 'push'", "unknown key speed"),
    ("[[cells]]\ncase = 'push'\n[[cells]]\ncase = 'push'", r"already in cells\[0\]"),
    ("[[cells]\ncase = 'push'", "TOML syntax error"),
    ("seed = -1\n[[cells]]\ncase = 'push'", "seed = -1"),
])
def test_bad_campaign_files_are_one_line(tmp_path: Path, text: str, needle: str) -> None:
    with pytest.raises(CampaignFileError, match=needle) as err:
        load_campaign(_write(tmp_path, text))
    assert "\n" not in str(err.value) and "c.toml" in str(err.value)


@pytest.mark.parametrize("cell, needle", [
    ("case = 'hop-nowhere'", "unknown case"),
    ("case = 'push'\nset = {goal_m = 'nan'}", "goal_m"),
    ("case = 'push'\nset = {nope = 1}", "nope"),
    ("case = 'push'\nbackend = 'gazebo'", "gazebo"),
])
def test_campaign_cells_are_validated_before_anything_is_written(tmp_path: Path, fake_world, cell, needle) -> None:
    f = _write(tmp_path, f"[[cells]]\n{cell}\n")
    db = tmp_path / "t.db"
    res = invoke("run", "--campaign", str(f), "--db", str(db))
    assert res.exit_code == 2, res.output
    assert needle in res.stderr
    assert not db.exists()


def test_the_paper_campaign_names_only_existing_cases() -> None:
    spec = load_campaign(REPO / "campaigns" / "paper.toml")
    assert {c.case for c in spec.cells} <= set(catalog.CASES)
    assert {"hop-level", "mount-stool-level", "mount-stool-pitch", "mount-cart"} <= {c.case for c in spec.cells}
    assert all(c.n_trials == 5 for c in spec.cells)
    assert {"dismount-stool", "dismount-low-cart", "dismount-high-cart", "leap-low-box",
            "leap-high-box"} <= {c.case for c in spec.cells}  # the paper's 3 + 3 + 3 + 2 cases


# --------------------------------------------------------------------------- process pool


def _records(db: Path, run_id: int) -> list[tuple]:
    with Store.open(db, create=False) as s:
        out = []
        for t in sorted(s.list_trials(run_id=run_id), key=lambda t: t.idx):
            traj = s.get_trajectory(t.id)
            d = s.get_trial(t.id)
            chans = tuple((c.name, c.data.tobytes()) for c in traj.channels if c.name not in WALL_CLOCK_CHANNELS)
            out.append((t.idx, t.seed, t.outcome, t.config_hash, d.params["draws"], chans))
        return out


def test_jobs_give_the_same_trials_as_serial_bit_for_bit(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    for jobs in ("1", "2"):
        res = invoke("run", "push", "--backend", "fake", "--trials", "6", "--seed", "9",
                     "--jobs", jobs, "--db", str(db))
        assert res.exit_code == 0, res.output
    assert _records(db, 1) == _records(db, 2)
    assert mp.active_children() == []  # the pool is gone


def test_jobs_on_pybullet_are_bit_identical_to_serial(tmp_path: Path) -> None:
    """Two short real hop trials (0.3 s of simulated time each) serial and on two workers."""
    db = tmp_path / "t.db"
    for jobs in ("1", "2"):
        res = invoke("run", "hop-level", "--trials", "2", "--seed", "4", "--max-time", "0.3",
                     "--jobs", jobs, "--db", str(db))
        assert res.exit_code == 0, res.output
    serial, pooled = _records(db, 1), _records(db, 2)
    assert len(serial) == 2 and serial == pooled


def test_ctrl_c_stops_the_pool_and_keeps_finished_trials(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    seen = []

    def on_trial(rec, tid):
        seen.append(tid)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with Store.open(db) as s:
        plan = camp.prepare([camp.Cell("push", 40, {}, "fake")], 2, parallel=True)
        with pytest.raises(KeyboardInterrupt):
            camp.execute(s, plan, on_trial=on_trial, jobs=2)
        run = s.list_runs()[0]
        assert run.status == RunStatus.INTERRUPTED
        assert run.n_saved >= 2 and run.n_saved < 40
    assert mp.active_children() == []


def test_a_killed_worker_costs_only_its_trial(tmp_path: Path, fake_world, monkeypatch) -> None:
    from pedictl.execution.runner import trial_seed

    # Which start_x trial 3 draws (PushBehavior.scene draws it first from the trial's seed).
    rng = np.random.default_rng(trial_seed(5, 3))
    marker = tmp_path / "killed"
    monkeypatch.setenv(campaign_fakes.KILL_ENV, f"{marker}:{float(rng.uniform(-0.001, 0.001))!r}")
    db = tmp_path / "t.db"
    with Store.open(db) as s:
        plan = camp.prepare([camp.Cell("push", 8, {}, "fake")], 5, parallel=True)
        res = camp.execute(s, plan, jobs=2)
        assert res.status == RunStatus.COMPLETED
        assert sorted(t.idx for t in s.list_trials(run_id=res.run_id)) == list(range(8))
    assert marker.exists()


# --------------------------------------------------------------------------- Dask


def test_dask_cluster_with_a_killed_worker_stores_every_trial(tmp_path: Path, fake_world, monkeypatch) -> None:
    """A 10-trial campaign on a LocalCluster of 2 worker processes; the worker that runs
    trial 4 dies mid-trial (once). Every trial is stored, each once."""
    distributed = pytest.importorskip("distributed")
    from pedictl.execution.runner import trial_seed

    rng = np.random.default_rng(trial_seed(8, 4))
    marker = tmp_path / "killed"
    monkeypatch.setenv(campaign_fakes.KILL_ENV, f"{marker}:{float(rng.uniform(-0.001, 0.001))!r}")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
        db = tmp_path / "t.db"
        res = invoke("run", "push", "--backend", "fake", "--trials", "10", "--seed", "8",
                     "--executor", "dask", "--scheduler", cluster.scheduler_address,
                     "--db", str(db), "--json")
        assert res.exit_code == 0, res.output
    assert marker.exists()  # a worker really died
    with Store.open(db, create=False) as s:
        (run,) = s.list_runs()
        trials = s.list_trials(run_id=run.id)
        assert run.status == RunStatus.COMPLETED
        assert sorted(t.idx for t in trials) == list(range(10))
    # The same trials as a serial run of the same seed, bit for bit.
    res = invoke("run", "push", "--backend", "fake", "--trials", "10", "--seed", "8", "--db", str(db))
    assert res.exit_code == 0
    assert _records(db, 1) == _records(db, 2)


def test_dask_without_a_reachable_scheduler_is_one_line_exit_3(tmp_path: Path, fake_world, monkeypatch) -> None:
    pytest.importorskip("distributed")
    monkeypatch.setenv("PEDICTL_DASK_CONNECT_TIMEOUT_S", "1")
    db = tmp_path / "t.db"
    res = invoke("run", "push", "--backend", "fake", "--trials", "1", "--executor", "dask",
                 "--scheduler", "tcp://127.0.0.1:1", "--db", str(db))
    assert res.exit_code == 3, res.output
    assert "Dask scheduler" in res.stderr and "Traceback" not in res.output
    with Store.open(db, create=False) as s:
        assert s.list_runs() == []  # nothing recorded for a campaign that could not start


def test_an_interrupted_campaign_resumes_every_cell(tmp_path: Path, fake_world, monkeypatch) -> None:
    f = _write(tmp_path, "name = 'two'\nseed = 4\n[[cells]]\ncases = ['push', 'push-far']\n"
                         "trials = 3\nbackend = 'fake'\n")
    real = camp.execute_task
    calls = {"n": 0}

    def interrupted_on_third(task):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(camp, "execute_task", interrupted_on_third)
    db = tmp_path / "t.db"
    assert invoke("run", "--campaign", str(f), "--db", str(db)).exit_code == 130
    monkeypatch.setattr(camp, "execute_task", real)
    res = invoke("run", "--resume", "1", "--db", str(db), "--jobs", "2", "--json")
    assert res.exit_code == 0, res.output
    with Store.open(db, create=False) as s:
        trials = s.list_trials(run_id=1)
        assert s.get_run(1).status == RunStatus.COMPLETED
        assert sorted((t.cell, t.idx) for t in trials) == [(0, 0), (0, 1), (0, 2), (1, 3), (1, 4), (1, 5)]


def test_a_paired_campaign_draws_the_same_seeds_in_every_cell_and_resumes_so(tmp_path: Path, fake_world,
                                                                             monkeypatch) -> None:
    """``paired = true``: trial j of each cell runs on the seed of trial j of the first (the
    cells differ only by their setting); unpaired, every trial has its own. An interrupted paired
    run resumes with the same seeds, and the run records how its seeds were derived."""
    text = "name = 'ab'\nseed = 9\n{}[[cells]]\ncase = 'push'\ntrials = 3\nbackend = 'fake'\n" \
           "sets = [{{}}, {{goal_m = 0.015}}]\n"
    seeds = {}
    for paired in (False, True):
        f = _write(tmp_path, text.format("paired = true\n" if paired else ""))
        db = tmp_path / f"{paired}.db"
        real = camp.execute_task
        calls = {"n": 0}

        def interrupted_on_fifth(task):
            calls["n"] += 1
            if calls["n"] == 5:
                raise KeyboardInterrupt
            return real(task)

        monkeypatch.setattr(camp, "execute_task", interrupted_on_fifth)
        assert invoke("run", "--campaign", str(f), "--db", str(db)).exit_code == 130
        monkeypatch.setattr(camp, "execute_task", real)
        assert invoke("run", "--resume", "1", "--db", str(db)).exit_code == 0
        with Store.open(db, create=False) as s:
            trials = sorted(s.list_trials(run_id=1), key=lambda t: t.idx)
            seeds[paired] = [(t.cell, t.seed) for t in trials]
            assert ("paired" in s.get_run(1).config["seed_derivation"]) == paired
    by_cell = {p: [[sd for c, sd in seeds[p] if c == k] for k in (0, 1)] for p in seeds}
    assert by_cell[True][0] == by_cell[True][1] == by_cell[False][0]
    assert len(set(by_cell[False][0]) | set(by_cell[False][1])) == 6
    with pytest.raises(CampaignFileError, match="same number of trials"):
        load_campaign(_write(tmp_path, "paired = true\n[[cells]]\ncase = 'push'\ntrials = 2\n"
                                       "[[cells]]\ncase = 'push-far'\ntrials = 3\n"))
    with pytest.raises(CampaignFileError, match="paired = 'yes'"):
        load_campaign(_write(tmp_path, "paired = 'yes'\n[[cells]]\ncase = 'push'\n"))


def test_a_wall_clock_backend_refuses_parallel_runs(tmp_path: Path, fake_world, monkeypatch) -> None:
    class Robot(campaign_fakes.InfoBackend):
        clocked = True  # one physical robot

    monkeypatch.setitem(backends.BACKENDS, "robot", lambda **kw: Robot())
    camp.close_worker_backends()
    db = tmp_path / "t.db"
    res = invoke("run", "push", "--backend", "robot", "--trials", "2", "--jobs", "2", "--db", str(db))
    assert res.exit_code == 2 and "wall clock" in res.stderr
    assert not db.exists()
    assert invoke("run", "push", "--backend", "robot", "--trials", "2", "--db", str(db)).exit_code == 0
