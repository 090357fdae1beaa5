"""``pedictl bench``'s per-phase profile of a tick: its structure, never its speed (no wall time
is asserted; docs/speed.md holds the measured figures)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from pedictl.bench import loop as bench_loop
from pedictl.bench.profile import PHASES, TickProfile
from pedictl.cli.main import cli
from pedictl.execution.catalog import get_case
from pedictl.execution.runner import TrialSettings, run_trial, trial_seed
from fakes import FakeBackend, PushBehavior


def test_the_phases_are_the_spans_between_the_readings() -> None:
    p = TickProfile()
    # start, read, control, apply, record, step start, step end [s]; QP time [s]
    p.tick(0.0, 1.0, 4.0, 4.5, 5.0, 5.25, 9.0, 2.0)
    p.tick(10.0, 11.0, 12.0, 12.5, 13.0, 13.25, 17.0, 3.0)  # a QP "longer" than its control call
    ph = p.phases()
    assert ph["read"].tolist() == [1.0, 1.0]
    assert ph["controller"].tolist() == [1.0, 0.0]  # the control span minus the QP, never < 0
    assert ph["qp"].tolist() == [2.0, 1.0]
    assert ph["apply"].tolist() == [0.5, 0.5] and ph["record"].tolist() == [0.5, 0.5]
    assert ph["other"].tolist() == [0.25, 0.25] and ph["step"].tolist() == [3.75, 3.75]
    assert ph["tick"].tolist() == [9.0, 7.0]
    s = p.summary()
    assert s["ticks"] == 2 and s["qp_ticks"] == 2
    assert sum(s["phases"][n]["share"] for n in PHASES) == pytest.approx(1.0)
    assert s["phases"]["step"]["p50_us"] == pytest.approx(3.75e6)


def test_a_profiled_trial_records_exactly_what_an_unprofiled_one_does() -> None:
    """The hook changes nothing recorded but the wall-clock tick time; every tick but the
    last (which ends the trial before any step) is profiled, with no QP without a driver."""
    settings = TrialSettings(max_time_s=2.0)
    plain = run_trial(FakeBackend(), PushBehavior(), "push", 0, 11, settings)
    prof = TickProfile()
    timed = run_trial(FakeBackend(), PushBehavior(), "push", 0, 11, settings, profile=prof)
    a, b = plain.trajectory, timed.trajectory
    assert a.names() == b.names()
    for n in a.names():
        if n != "tick_compute":
            assert np.array_equal(a.get(n), b.get(n)), n
    assert plain.outcome is timed.outcome
    assert len(prof) == len(b) - 1
    assert not prof.phases()["qp"].any()


def test_bench_reports_every_phase_and_each_median_fits_in_the_tick() -> None:
    # No warm-up trial: it only steadies the rates, which no test asserts.
    res = bench_loop.run_bench(n_trials=1, case_name="hop-level", warmup=False)
    prof = res["profile"]
    assert prof["ticks"] == res["ticks"] - 1  # the trial's last tick has no step
    assert prof["qp_ticks"] > 0  # a hop stands on the QP before take-off
    assert set(prof["phases"]) == set(PHASES) | {"tick"}
    for name, ph in prof["phases"].items():
        assert ph["p50_us"] >= 0 and ph["p99_us"] >= ph["p50_us"] and 0 <= ph["share"] <= 1, name
    # Each phase is part of every tick, so each order statistic of a phase is at most the tick's
    # (the sum of the phases' medians is not bounded by the tick's median, so that is not asserted).
    for n in PHASES:
        assert prof["phases"][n]["p50_us"] <= prof["phases"]["tick"]["p50_us"] * (1 + 1e-9), n
        assert prof["phases"][n]["p99_us"] <= prof["phases"]["tick"]["p99_us"] * (1 + 1e-9), n
    assert sum(prof["phases"][n]["share"] for n in PHASES) == pytest.approx(1.0)
    # The peer loop ran beside it for as many ticks (pybullet ships pybullet_envs).
    assert res["peer_steps_per_s"] > 0
    assert res["loop_vs_peer"] == pytest.approx(res["loop_steps_per_s"] / res["peer_steps_per_s"])


def _fake_bench(n_trials: int, case_name: str) -> dict:
    p = TickProfile()
    p.tick(0.0, 1e-5, 2e-5, 3e-5, 4e-5, 4.1e-5, 1e-4, 5e-6)
    return {"case": case_name, "trials": n_trials, "ticks": 2, "successes": n_trials,
            "realtime_factor_median": 1.0, "tick_p50_us": 40.0, "tick_p99_us": 40.0,
            "loop_steps_per_s": 1e4, "bare_steps_per_s": 2e4, "ratio": 0.5,
            "ratio_median_of_trials": 0.5, "cpu_ratio_median_of_trials": 0.5, "profile": p.summary()}


def test_bench_cli_times_each_case_given(monkeypatch) -> None:
    monkeypatch.setattr(bench_loop, "run_bench", _fake_bench)
    r = CliRunner().invoke(cli, ["bench", "--trials", "2", "--case", "hop-level", "--case", "mount-stool-level",
                                 "--case", "hop-level", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    assert [x["case"] for x in out] == ["hop-level", "mount-stool-level"]
    assert all(set(x["profile"]["phases"]) == set(PHASES) | {"tick"} for x in out)
    one = json.loads(CliRunner().invoke(cli, ["bench", "--case", "leap-low-box", "--json"]).output)
    assert one["case"] == "leap-low-box"  # one case: one object, as before
    text = CliRunner().invoke(cli, ["bench", "--case", "hop-level"]).output
    assert "controller" in text and "share of tick" in text


def test_process_and_campaign_benches_take_one_case() -> None:
    r = CliRunner().invoke(cli, ["bench", "--process", "--case", "hop-level", "--case", "hop-high"])
    assert r.exit_code == 2
    assert "one --case" in r.output
