"""``pedictl tune`` (layers 2 and 4) on the fake ``aim`` case (tests/tune_fakes.py): the search
finds a known optimum, candidates share their trial seeds (common random numbers), every
evaluated trial is an ordinary recorded trial, a study resumes after its process was killed,
and bad input is refused with exit 2 before anything is recorded."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

import campaign_fakes
import tune_fakes
from pedictl.execution import backends, catalog
from pedictl.tuning import search as lib
from pedictl.cli.main import cli
from pedictl.store.writer import Store

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
SPACE = ("--param", "a_m=-0.5:0.8", "--param", "b_m=-0.6:0.6")


@pytest.fixture
def fake_world(monkeypatch):
    """The fake cases and backend here and in every pool worker."""
    from pedictl.execution import executors

    for name, case in {**campaign_fakes.CASES, **tune_fakes.CASES}.items():
        monkeypatch.setitem(catalog.CASES, name, case)
    monkeypatch.setitem(backends.BACKENDS, "fake", lambda **kw: campaign_fakes.InfoBackend())
    monkeypatch.setattr(executors, "WORKER_SETUP", ["tune_fakes:register"])


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def tune(db: Path, *extra: str, case: str | None = "aim"):
    return invoke("tune", *([case] if case else []), "--backend", "fake", "--db", str(db), *extra)


def runs_of(db: Path) -> list:
    with Store.open(db, create=False) as s:
        return s.list_runs()


def trials_of(db: Path, run_id: int) -> list:
    with Store.open(db, create=False) as s:
        return [s.get_trial(t.id) for t in s.list_trials(run_id=run_id)]


# --------------------------------------------------------------------------- the search


def test_the_search_finds_the_known_optimum_and_confirms_it_on_fresh_seeds(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    spec = lib.TuneSpec(case="aim", space=[lib.parse_param("a_m=-0.5:0.8"), lib.parse_param("b_m=-0.6:0.6")],
                        candidates=30, seeds=3, seed=11, confirm=12, backend="fake", study="find")
    spec, resumed = lib.resolve_spec(spec, str(db))
    assert not resumed and spec.confirm_seed != spec.seed
    with Store.open(db, create=True) as store:  # the library, without the CLI
        res = lib.tune(store, spec, str(db))
    best = res.best
    assert best is not None and best.state == "complete"
    err = math.hypot(best.params["a_m"] - tune_fakes.A_STAR, best.params["b_m"] - tune_fakes.B_STAR)
    assert err < tune_fakes.TOL_M - tune_fakes.NOISE_M  # every seed succeeds there
    assert best.successes == best.n == 3
    # The result is the confirmation: its own run, on seeds the search never used.
    conf = res.confirmation
    assert conf is not None and conf.n == 12 and conf.successes == 12 and conf.lower > 0.7
    confirm_seeds = {t.seed for t in trials_of(db, conf.run_id)}
    search_seeds = {t.seed for t in trials_of(db, best.run_id)}
    assert len(confirm_seeds) == 12 and not confirm_seeds & search_seeds
    # The winner, as --set and as a campaign cell, names exactly the tuned values.
    sets = res.best_sets()
    assert float(sets["a_m"]) == best.params["a_m"]
    assert 'cases = ["aim"]' in lib.campaign_cell("aim", sets, 20)


def test_every_trial_is_recorded_with_its_study_and_candidate_and_report_keeps_them_apart(
        tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    res = tune(db, *SPACE, "--candidates", "4", "--seeds", "2", "--seed", "5", "--pruner", "none",
               "--confirm", "3", "--study", "rows")
    assert res.exit_code == 0, res.output
    assert "confirmed:" in res.stdout and "95 % Wilson" in res.stdout and "--set a_m=" in res.stdout
    runs = runs_of(db)
    search = [r for r in runs if r.config["tune"]["phase"] == "search"]
    assert [r.config["tune"]["candidate"] for r in search] == [0, 1, 2, 3]
    assert all(r.config["tune"]["study"] == "rows" and r.n_saved == 2 for r in search)
    t = trials_of(db, search[0].id)[0]
    assert 0.0 <= t.metrics["tune_margin"] < 1.0
    assert t.metrics["tune_objective"] == pytest.approx((t.outcome.value == "success") + t.metrics["tune_margin"])
    rep = json.loads(invoke("report", "--json", "--db", str(db)).stdout)
    # Four candidates: four configurations (the confirmation pools with its candidate's row).
    assert len({g["config_hash"] for g in rep["groups"]}) == 4
    assert all(g["variant"].startswith("a_m=") for g in rep["groups"])
    # tune --show: history, best, importances and a figure.
    fig = tmp_path / "rows.png"
    shown = invoke("tune", "--show", "rows", "--db", str(db), "--figure", str(fig))
    assert shown.exit_code == 0, shown.output
    assert "best: candidate" in shown.stdout and "confirmed: candidate" in shown.stdout
    assert fig.stat().st_size > 1000
    # The study lives beside the trial database, never inside it.
    assert (tmp_path / "t.optuna.db").exists()
    with Store.open(db, create=False) as s:
        tables = {r[0] for r in s._engine.connect().exec_driver_sql("SELECT name FROM sqlite_master").fetchall()}
    assert "studies" not in tables


def test_candidates_are_judged_on_the_same_seeds_and_draws(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    res = tune(db, *SPACE, "--candidates", "3", "--seeds", "4", "--seed", "9", "--pruner", "none",
               "--confirm", "0", "--study", "crn")
    assert res.exit_code == 0, res.output
    search = [r for r in runs_of(db) if r.config["tune"]["phase"] == "search"]
    per_run = [[(t.idx, t.seed, t.params["draws"]) for t in trials_of(db, r.id)] for r in search]
    assert len(per_run) == 3 and all(len(p) == 4 for p in per_run)
    assert per_run[0] == per_run[1] == per_run[2]  # same indexes, seeds and noise draws
    assert len({d["noise_m"] for _, _, d in per_run[0]}) == 4  # ... which differ between seeds
    params = [r.config["overrides"] for r in search]
    assert len({(p["a_m"], p["b_m"]) for p in params}) == 3  # only the parameters differ


def test_two_jobs_evaluate_candidates_concurrently_with_the_same_seeds(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    res = tune(db, *SPACE, "--candidates", "4", "--seeds", "2", "--seed", "9", "--pruner", "none",
               "--confirm", "2", "--jobs", "2", "--study", "par")
    assert res.exit_code == 0, res.output
    search = [r for r in runs_of(db) if r.config["tune"]["phase"] == "search"]
    assert len(search) == 4 and all(r.n_saved == 2 and r.status.value == "completed" for r in search)
    seeds = {tuple(t.seed for t in trials_of(db, r.id)) for r in search}
    assert len(seeds) == 1


# --------------------------------------------------------------------------- resume


def test_a_killed_study_resumes_without_rerunning_finished_candidates(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    marker = tmp_path / "kill" / "killed"
    marker.parent.mkdir()
    args = ["tune", "aim", "--backend", "fake", "--db", str(db), *SPACE, "--candidates", "3", "--seeds", "3",
            "--seed", "4", "--pruner", "none", "--confirm", "2", "--study", "k"]
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import tune_fakes; tune_fakes.register(); "
            "from pedictl.cli.main import main; sys.argv = ['pedictl'] + sys.argv[2:]; main()")
    # The 5th judged trial (candidate 1, trial 1) kills its process: kill -9 of pedictl tune itself.
    env = {**os.environ, tune_fakes.KILL_ENV: f"{marker}:4"}
    proc = subprocess.run([sys.executable, "-c", code, str(TESTS), *args], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == -9, proc.stderr
    runs = runs_of(db)
    assert [(r.n_saved, r.shown_status) for r in runs] == [(3, "completed"), (1, "abandoned")]
    killed_params = runs[1].config["overrides"]

    res = invoke("tune", "--study", "k", "--db", str(db))  # everything else from the study
    assert res.exit_code == 0, res.output
    runs = runs_of(db)
    search = [r for r in runs if r.config["tune"]["phase"] == "search"]
    # Candidate 0 ran once; candidate 1's partial trial stays in its abandoned run; its
    # parameters ran again, whole, as candidate 2; then one new candidate; then the confirmation.
    assert [r.config["tune"]["candidate"] for r in search] == [0, 1, 2, 3]
    assert [(r.n_saved, r.shown_status) for r in search] == [(3, "completed"), (1, "abandoned"),
                                                             (3, "completed"), (3, "completed")]
    assert search[2].config["overrides"] == killed_params and set(killed_params) == {"a_m", "b_m"}
    # The resumed sampler draws on: the new candidate is not a repeat of the first one.
    assert search[3].config["overrides"] != search[0].config["overrides"]
    states = [c.state for c in lib.show(str(db), "k").candidates]
    assert states == ["complete", "fail", "complete", "complete"]
    assert sum(r.config["tune"]["phase"] == "confirm" for r in runs) == 1
    # Asked again: nothing left to run, nothing run again.
    again = invoke("tune", "--study", "k", "--db", str(db))
    assert again.exit_code == 0 and len(runs_of(db)) == len(runs)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("args, message", [
    (("--param", "zz_m=0:1"), "aim has no parameter 'zz_m'"),
    (("--param", "a_m=0.5:0.5"), "LO must be below HI"),
    (("--param", "a_m=0.6:0.2"), "LO must be below HI"),
    (("--param", "a_m=-2:0.5"), "leaves the parameter's bounds [-1, 1] m"),
    (("--param", "a_m=0:0.5:log"), "a log range must lie above 0"),
    (("--param", "a_m=-0.1:0.5:log"), "a log range must lie above 0"),
    (("--param", "a_m=0:1:cubic"), "the scale must be 'log' or 'int'"),
    (("--param", "a_m"), "is not KEY=LO:HI"),
    (("--param", "a_m=0:1", "--candidates", "0"), "at least 1 candidate"),
    (("--param", "a_m=0:1", "--seeds", "0"), "at least 1 trial per candidate"),
    (("--param", "max_object_shift_m=0:0.1"), "success criterion"),
    (("--param", "a_m=0:1", "--set", "max_object_shift_m=0.1"), "success criterion"),
    (("--param", "a_m=0:1", "--set", "a_m=0.1"), "also fixed by --set"),
    (("--param", "a_m=0:1", "--randomize"), "aim takes no --randomize"),
    ((), "nothing to search"),
])
def test_bad_input_is_one_line_exit_2_and_records_nothing(tmp_path: Path, fake_world, args, message) -> None:
    db = tmp_path / "t.db"
    res = tune(db, *args)
    assert res.exit_code == 2, res.output
    assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert not db.exists() and not (tmp_path / "t.optuna.db").exists()


def test_a_space_file_is_read_and_checked(tmp_path: Path, fake_world) -> None:
    good = tmp_path / "space.toml"
    good.write_text('case = "aim"\n[params]\na_m = {lo = -0.5, hi = 0.8}\nb_m = {lo = 0.01, hi = 0.6, log = true}\n'
                    '[sets]\ngoal_m = 0.003\n')
    sf = lib.load_space(good)
    assert [r.text() for r in sf.params] == ["a_m=-0.5:0.8", "b_m=0.01:0.6:log"] and sf.sets == {"goal_m": "0.003"}
    bad = tmp_path / "bad.toml"
    bad.write_text("[params]\na_m = {lo = 0.5, hi = 0.1}\n")
    db = tmp_path / "t.db"
    res = tune(db, "--space", str(bad))
    assert res.exit_code == 2 and "LO must be below HI" in res.stderr and not db.exists()
    res = tune(db, "--space", str(good), "--param", "a_m=0:1")
    assert res.exit_code == 2 and "not both" in res.stderr


def test_a_study_of_another_case_or_space_is_refused(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    first = tune(db, *SPACE, "--candidates", "1", "--seeds", "1", "--seed", "1", "--confirm", "0", "--study", "s")
    assert first.exit_code == 0, first.output
    n_runs = len(runs_of(db))
    for case, args, message in [
        ("push", ("--param", "goal_m=0.01:0.02"), "belongs to case aim, not push"),
        ("aim", ("--param", "a_m=-0.5:0.7", "--param", "b_m=-0.6:0.6"), "searches another space"),
        ("aim", (*SPACE, "--seeds", "5"), "was run with seeds = 1"),
        ("aim", (*SPACE, "--set", "goal_m=0.003"), "other fixed overrides"),
    ]:
        res = tune(db, *args, "--study", "s", case=case)
        assert res.exit_code == 2, res.output
        assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert len(runs_of(db)) == n_runs
    res = invoke("tune", "--study", "nope", "--db", str(db))
    assert res.exit_code == 2 and "no study 'nope' to resume" in res.stderr


def test_margins_are_below_one_and_a_success_outranks_them() -> None:
    assert lib.trial_margin({"dismount.front_hip_margin_m": 5.0, "liftoff_in_basin": 1.0}) < 1.0
    assert lib.trial_margin({"object_shift_max_m": 0.0}) > lib.trial_margin({"object_shift_max_m": 0.05})
    assert lib.trial_margin({"loop_s": 3.0}) == 0.0
    best_failures = [(1.0, lib.MARGIN_CAP)] * 3 + [(0.0, lib.MARGIN_CAP)]
    one_more = [(1.0, 0.0)] * 4
    assert lib.score(one_more) > lib.score(best_failures)
    assert lib.score([(1.0, 0.5), (0.0, 0.5)]) > lib.score([(1.0, 0.2), (0.0, 0.2)])


def test_a_worker_killed_mid_trial_costs_only_that_trial(tmp_path: Path, fake_world, monkeypatch) -> None:
    db = tmp_path / "t.db"
    marker = tmp_path / "kill" / "killed"
    marker.parent.mkdir()
    monkeypatch.setenv(tune_fakes.KILL_ENV, f"{marker}:2")  # the 3rd judged trial kills its worker
    res = tune(db, *SPACE, "--candidates", "3", "--seeds", "2", "--seed", "9", "--pruner", "none",
               "--confirm", "0", "--jobs", "2", "--study", "w")
    assert res.exit_code == 0, res.output
    assert marker.exists()
    search = [r for r in runs_of(db) if r.config["tune"]["phase"] == "search"]
    assert [(r.n_saved, r.status.value) for r in search] == [(2, "completed")] * 3
    assert [c.state for c in lib.show(str(db), "w").candidates] == ["complete"] * 3


def test_an_interrupted_search_keeps_its_trials_and_reruns_the_cut_candidate(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    spec = lib.TuneSpec(case="aim", space=[lib.parse_param("a_m=-0.5:0.8")], candidates=2, seeds=3, seed=2,
                        confirm=0, backend="fake", pruner="none", study="ctrl-c")
    spec, _ = lib.resolve_spec(spec, str(db))
    seen = []

    def stop(tid: int, rec) -> None:
        seen.append(tid)
        if len(seen) == 5:  # candidate 1, trial 1: as Ctrl-C would
            raise KeyboardInterrupt

    with Store.open(db, create=True) as store, pytest.raises(KeyboardInterrupt):
        lib.tune(store, spec, str(db), on_trial=stop)
    runs = runs_of(db)
    assert [(r.n_saved, r.shown_status) for r in runs] == [(3, "completed"), (2, "interrupted")]
    assert [c.state for c in lib.show(str(db), "ctrl-c").candidates] == ["complete", "fail", "waiting"]
    with Store.open(db, create=True) as store:
        res = lib.tune(store, lib.resolve_spec(lib.TuneSpec(study="ctrl-c"), str(db))[0], str(db))
    assert [c.state for c in res.candidates] == ["complete", "fail", "complete"]
    assert res.candidates[2].params == res.candidates[1].params and res.candidates[2].n == 3


@pytest.mark.parametrize("sampler", ["cmaes", "random", "tpe"])
def test_each_sampler_runs_and_an_integer_range_stays_whole(tmp_path: Path, fake_world, sampler: str) -> None:
    db = tmp_path / "t.db"
    res = tune(db, *SPACE, "--param", "repeats=1:4", "--candidates", "3", "--seeds", "1", "--seed", "3",
               "--confirm", "0", "--sampler", sampler, "--study", sampler, "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert len(out["candidates"]) == 3 and all(isinstance(c["params"]["repeats"], int) for c in out["candidates"])


def test_candidates_on_a_dask_cluster(tmp_path: Path, fake_world) -> None:
    distributed = pytest.importorskip("distributed")
    db = tmp_path / "t.db"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
        res = tune(db, *SPACE, "--candidates", "3", "--seeds", "2", "--seed", "9", "--pruner", "none",
                   "--confirm", "2", "--jobs", "2", "--executor", "dask", "--scheduler", cluster.scheduler_address,
                   "--study", "dask")
        assert res.exit_code == 0, res.output
    search = [r for r in runs_of(db) if r.config["tune"]["phase"] == "search"]
    assert [(r.n_saved, r.status.value) for r in search] == [(2, "completed")] * 3


def test_an_unreachable_scheduler_is_exit_3_and_leaves_no_study(tmp_path: Path, fake_world, monkeypatch) -> None:
    pytest.importorskip("distributed")
    monkeypatch.setenv("PEDICTL_DASK_CONNECT_TIMEOUT_S", "1")  # not the 10 s a cluster coming up gets
    db = tmp_path / "t.db"
    res = tune(db, *SPACE, "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1", "--study", "none")
    assert res.exit_code == 3, res.output
    assert "Dask scheduler" in res.stderr and "Traceback" not in res.output
    assert runs_of(db) == [] and "no study" in invoke("tune", "--show", "none", "--db", str(db)).stderr


@pytest.mark.slow
def test_a_small_study_on_pybullet(tmp_path: Path) -> None:
    """Two hop candidates of one trial each and a one-trial confirmation, on the real backend."""
    db = tmp_path / "t.db"
    res = invoke("tune", "hop-level", "--param", "zd_target_mps=1.4:1.6", "--candidates", "2", "--seeds", "1",
                 "--seed", "1000", "--confirm", "1", "--pruner", "none", "--db", str(db), "--study", "hop")
    assert res.exit_code == 0, res.output
    runs = runs_of(db)
    assert [r.config["tune"]["phase"] for r in runs] == ["search", "search", "confirm"]
    t = trials_of(db, runs[0].id)[0]
    assert "tune_margin" in t.metrics and "liftoff_in_basin" in t.metrics


def test_a_candidate_whose_run_ended_before_optuna_was_told_is_not_run_again(tmp_path: Path, fake_world,
                                                                             monkeypatch) -> None:
    """The process dies between ending a candidate's run and telling Optuna: the resume tells
    Optuna from the recorded trials."""
    import optuna

    db = tmp_path / "t.db"
    spec = lib.TuneSpec(case="aim", space=[lib.parse_param("a_m=-0.5:0.8")], candidates=2, seeds=2, seed=2,
                        confirm=0, backend="fake", pruner="none", study="tell")
    spec, _ = lib.resolve_spec(spec, str(db))
    real_tell = optuna.Study.tell

    def dying_tell(self, trial, *args, **kwargs):
        number = trial if isinstance(trial, int) else trial.number
        if number == 1 and kwargs.get("state") is None:
            raise KeyboardInterrupt  # as if killed right after the run's end was recorded
        return real_tell(self, trial, *args, **kwargs)

    monkeypatch.setattr(optuna.Study, "tell", dying_tell)
    monkeypatch.setattr(lib, "_pid_alive", lambda pid: False)  # this process plays the dead writer
    with Store.open(db, create=True) as store, pytest.raises(KeyboardInterrupt):
        lib.tune(store, spec, str(db))
    monkeypatch.setattr(optuna.Study, "tell", real_tell)
    # The Ctrl-C path did not see candidate 1 as in flight (its run had ended): still running.
    assert [c.state for c in lib.show(str(db), "tell").candidates] == ["complete", "running"]
    with Store.open(db, create=True) as store:
        res = lib.tune(store, lib.resolve_spec(lib.TuneSpec(study="tell"), str(db))[0], str(db))
    assert [c.state for c in res.candidates] == ["complete", "complete"]
    assert res.candidates[1].n == 2 and len(runs_of(db)) == 2  # told from its trials, not run again
