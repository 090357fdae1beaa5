"""Robustness envelopes (pedictl.analysis.envelope) on hand-made trial databases: which trials
land on which axis and level, what is left out and why, the breakdown level, the figure."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from factories import make_run_info, make_trial_record
from pedictl.analysis import envelope as E
from pedictl.execution.catalog import get_case
from pedictl.store.writer import Store
from controllers.records import Outcome
from pedictl.store.writer import RunStatus

NOMINAL = {"motor_strength": 1.0, "ground_friction": 1.0, "latency_ticks": 0.0, "robot_mass_scale": 1.0}


STOOL = {"source": "stool", "sha256": "s"}


def _run(s: Store, outcomes: list[Outcome], overrides: dict, seed: int, backend: str = "pybullet",
         obj: dict | None = STOOL, command: str | None = None) -> None:
    info = make_run_info(backend=backend, seed=seed)
    info.config = {**info.config, "overrides": overrides, "object": obj}
    if command:
        info.command = command
    rid = s.begin_run(info)
    for i, oc in enumerate(outcomes):
        s.save_trial(rid, make_trial_record(backend=backend, index=i, outcome=oc, seed=seed * 100 + i,
                                            with_trajectory=False),
                     config_hash=f"h-{sorted(overrides.items())}-{obj}")
    s.end_run(rid, RunStatus.COMPLETED, time.time())


S, F, X = Outcome.SUCCESS, Outcome.FAILURE, Outcome.ERROR


def test_trials_land_on_their_axis_and_level_and_the_rest_is_left_out(tmp_path: Path) -> None:
    with Store.open(tmp_path / "t.db") as s:
        _run(s, [S, S, S, F], {}, 1)                                    # nominal: every axis
        _run(s, [S, F, F, F], {"motor_strength": 0.7}, 2)
        _run(s, [S, S, S, S], {"motor_strength": 0.9}, 3)
        _run(s, [S, S, F, X], {"latency_ticks": 4}, 4)                 # the error is not a trial
        _run(s, [S, S], {"motor_strength": 0.9, "latency_ticks": 2}, 5)  # two axes: left out
        _run(s, [S, S], {"zd_target_mps": 1.7}, 6)                      # another experiment
        _run(s, [S], {"randomize": True}, 7)
        _run(s, [S], {}, 8, obj={"source": "my_stool.toml", "sha256": "abc"})  # another object
        _run(s, [S, S, S, F], {}, 1)                                    # the same trials again
        _run(s, [F, F], {"motor_strength": 0.7}, 9, backend="hardware",
             command="pedictl run hop-level --backend hardware")         # another backend
        env = E.load_envelope(s, "hop-level", NOMINAL, default_object="stool")
    ms = {lv.value: (lv.successes, lv.n) for lv in env.axes["motor_strength"]}
    assert ms == {0.7: (1, 4), 0.9: (4, 4), 1.0: (3, 4)}
    assert {lv.value: (lv.successes, lv.n) for lv in env.axes["latency_ticks"]} == {0.0: (3, 4), 4.0: (2, 3)}
    assert [lv.value for lv in env.axes["ground_friction"]] == [1.0]  # the nominal level only
    assert env.n_used == 15
    assert env.left_out == {"several axes changed": 2, "other parameters changed": 3, "another object": 1,
                            "duplicate": 4, "harness error": 1}


def test_the_breakdown_is_the_first_level_below_80_percent_going_away_from_nominal() -> None:
    lv = lambda v, s, n: E.Level(v, s, n)  # noqa: E731
    env = E.Envelope("c", "pybullet", dict(NOMINAL), {
        "motor_strength": [lv(0.7, 0, 10), lv(0.8, 6, 10), lv(0.9, 9, 10), lv(1.0, 10, 10), lv(1.1, 5, 10)],
        "ground_friction": [lv(0.3, 9, 10), lv(1.0, 10, 10)],
        "latency_ticks": [lv(0.0, 10, 10), lv(2.0, 8, 10), lv(4.0, 7, 10), lv(8.0, 0, 10)],
        "robot_mass_scale": [],
    })
    # Weaker motors are harder: 0.9 holds (0.9), 0.8 is the first below 0.8; 1.1 (easier side) is not looked at.
    assert E.breakdown_level(env, "motor_strength") == 0.8
    assert E.breakdown_level(env, "ground_friction") is None  # every level measured holds
    assert E.breakdown_level(env, "latency_ticks") == 4.0  # 0.8 at 2 ticks is not below 0.8
    assert E.breakdown_level(env, "robot_mass_scale") is None
    rows = {r["axis"]: r for r in E.envelope_rows(env)}
    assert rows["motor_strength"]["breakdown"] == 0.8 and rows["motor_strength"]["harder"] == "lower"
    assert rows["latency_ticks"]["harder"] == "higher" and rows["latency_ticks"]["n"] == [10, 10, 10, 10]


def test_a_tasks_ground_is_its_mounts_and_the_nominal_comes_from_the_catalog() -> None:
    assert E.axis_of("mount.ground_friction") == "ground_friction"
    assert E.axis_of("motor_strength") == "motor_strength" and E.axis_of("zd_target_mps") is None
    nominal = E.case_nominal(get_case("dismount-stool").params)
    assert nominal["ground_friction"] == get_case("dismount-stool").params["mount.ground_friction"]
    assert nominal["motor_strength"] == 1.0 and nominal["latency_ticks"] == 0.0


def test_the_figure_has_a_panel_per_axis_with_the_cases_curves(tmp_path: Path) -> None:
    with Store.open(tmp_path / "t.db") as s:
        _run(s, [S, S, F], {}, 1)
        _run(s, [F, F, F], {"motor_strength": 0.7}, 2)
        env = E.load_envelope(s, "hop-level", NOMINAL, default_object="stool")
    fig = E.build_envelope_figure([env])
    axes = fig.get_axes()
    assert len(axes) == 4
    assert [ax.get_xlabel() for ax in axes] == [a[1] for a in E.AXES]
    # motor strength: the case's two levels drawn (an errorbar line with two points)
    ys = [list(ln.get_ydata()) for ln in axes[0].lines if ln.get_marker() == "o"]
    assert ys and ys[0] == pytest.approx([0.0, 2 / 3])
    out = tmp_path / "env.png"
    E.write_envelope_figure([env], out, "png")
    assert out.stat().st_size > 10_000


def test_plot_envelope_writes_the_figure_and_prints_each_axis(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from pedictl.cli.main import cli

    db = tmp_path / "t.db"
    with Store.open(db) as s:
        _run(s, [S, S, S, S, S], {}, 1, obj=None)  # a hop: no object
        _run(s, [S, F, F, F, F], {"motor_strength": 0.8}, 2, obj=None)
    out = tmp_path / "env.png"
    res = CliRunner().invoke(cli, ["plot", "hop-level", "--figure", "envelope", "--db", str(db), "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "hop-level motor_strength: below 80 % at 0.8 (levels 0.8, 1; 1/5, 5/5)" in res.stdout
    assert "hop-level latency_ticks: holds at every level (levels 0; 5/5)" in res.stdout
    assert out.stat().st_size > 10_000
    two = CliRunner().invoke(cli, ["plot", "hop-level", "--figure", "envelope", "--db", str(db), "--db", str(db),
                                   "--run", "1", "-o", str(out)])
    assert two.exit_code == 2 and "one database" in two.stderr
