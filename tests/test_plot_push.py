"""The push's figure (rearrangement): the object's displacement along the heading and its yaw
over the push segment, per repetition, with the goal band; fake mount -> push -> dismount task
trials in a fake store, no physics."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from click.testing import CliRunner  # noqa: E402

from factories import DT_S, make_run_info  # noqa: E402
from pedictl.analysis.plot import build_push_figure, figure_for, load_push_cases, plot_figure  # noqa: E402
from pedictl.cli.plot import plot_command  # noqa: E402
from pedictl.records import Channel, Outcome, RunStatus, SegmentRecord, Trajectory, TrialRecord  # noqa: E402
from pedictl.store.writer import Store  # noqa: E402

SEG = (1.0, 3.0)  # the push segment [s]


def rearrange_like(index: int, *, yaw: float = 0.0, reached: bool = True, goal: float = 0.5) -> TrialRecord:
    """A mount -> push -> dismount trial: the object pushed ``goal`` along a robot heading ``yaw``
    during SEG, turning 2 degrees."""
    n = 4000
    t = np.arange(n) * DT_S
    u = np.clip((t - SEG[0]) / (SEG[1] - SEG[0]), 0.0, 1.0) if reached else np.zeros(n)
    d = goal * u + 0.002 * index
    traj = Trajectory([Channel("t", "s", t), Channel("yaw", "rad", np.full(n, yaw)),
                       Channel("obj_x", "m", 0.7 + d * math.cos(yaw)), Channel("obj_y", "m", d * math.sin(yaw)),
                       Channel("obj_yaw", "rad", yaw + math.radians(2.0) * u)])
    t0, t1 = SEG if reached else (math.nan, math.nan)
    segs = [SegmentRecord("mount", "mount", 0.0, SEG[0], "success", "", {}, [], []),
            SegmentRecord("push", "push", t0, t1, "success" if reached else "not_reached", "",
                          {"push_goal_m": goal} if reached else {}, [], []),
            SegmentRecord("dismount", "dismount", SEG[1], 4.0, "success", "", {}, [], [])]
    return TrialRecord(case="rearrange-low-cart", backend="pybullet", index=index, seed=index,
                       outcome=Outcome.SUCCESS if reached else Outcome.FAILURE, reason="", started_at=1.7e9,
                       duration_s=1.0, sim_time_s=n * DT_S, metrics={"push.push_goal_m": goal} if reached else {},
                       params={"task": "rearrange-low-cart", "behaviors": ["mount", "push", "dismount"]},
                       transitions=[], predictions=[], trajectory=traj, segments=segs)


@pytest.fixture()
def db(tmp_path: Path) -> Path:
    path = tmp_path / "trials.db"
    with Store.open(path) as store:
        rid = store.begin_run(make_run_info("rearrange-low-cart", n_trials=3))
        for r in (rearrange_like(0), rearrange_like(1, yaw=0.6), rearrange_like(2, reached=False)):
            store.save_trial(rid, r)
        store.end_run(rid, RunStatus.COMPLETED, 1.7e9 + 100)
    return path


def test_the_push_figure_draws_displacement_along_the_heading_and_yaw_with_the_goal_band(db: Path) -> None:
    with Store.open(db, create=False) as store:
        traces, skipped = load_push_cases(store, ["rearrange-low-cart"])
        trial = store.get_trial(1)
    assert figure_for(trial.params, trial.segments) == "push"  # not Fig. 8, though it has a dismount
    trs = traces["rearrange-low-cart"]
    assert len(trs) == 2 and [s.reason for s in skipped] == ["push not_reached"]
    for tr in trs:  # along the heading whatever the heading is; time from the push's start
        assert tr.t[0] == pytest.approx(0.0) and tr.t[-1] == pytest.approx(SEG[1] - SEG[0])
        assert tr.along[-1] == pytest.approx(0.5, abs=1e-9) and tr.yaw_deg[-1] == pytest.approx(2.0)
        assert tr.goal_m == 0.5
    fig = build_push_figure(traces)
    ax_x, ax_y = fig.get_axes()
    band = [p for p in ax_x.patches if p.get_gid() == "goal:rearrange-low-cart"]
    assert len(band) == 1
    ys = band[0].get_transform().transform(band[0].get_path().vertices)[:, 1]
    lo, hi = ax_x.transData.inverted().transform([[0, min(ys)], [0, max(ys)]])[:, 1]
    assert (lo, hi) == pytest.approx((0.45, 0.55), abs=1e-6)
    assert {ln.get_gid() for ln in ax_y.lines} >= {f"trace:rearrange-low-cart:{tr.trial_id}:yaw" for tr in trs}


def test_pedictl_plot_writes_the_push_figure(db: Path, tmp_path: Path) -> None:
    out = tmp_path / "push.png"
    r = CliRunner().invoke(plot_command, ["rearrange-low-cart", "-o", str(out), "--db", str(db)])
    assert r.exit_code == 0, r.output
    assert "(push)" in r.stdout and "2 trial(s) drawn, 1 skipped" in r.stdout
    assert out.read_bytes().startswith(b"\x89PNG")
    with Store.open(db, create=False) as store:
        s = plot_figure(store, ["rearrange-low-cart"], tmp_path / "p.svg", figure="push")
    assert s.figure == "push" and s.trials_drawn == 2 and (tmp_path / "p.svg").exists()
