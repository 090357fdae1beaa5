"""The paper's figures from both backends at once (robot solid, simulation dotted): Fig. 6 with
hardware and pybullet trials of one case, Fig. 8 of fake mount → dismount task trials (the front
hip's height over the dismount segment, the limit), Fig. 10 of two leap cases, and ``pedictl
plot`` picking the figure for the cases' behavior. Fake stores, no physics."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from click.testing import CliRunner  # noqa: E402

from factories import DT_S, make_run_info  # noqa: E402
from pedictl.cli.plot import plot_command  # noqa: E402
from pedictl.analysis.plot import (  # noqa: E402
    build_fig8,
    build_fig10,
    build_figure,
    figure_for,
    load_cases,
    load_dismount_cases,
    plot_figure,
)
from pedictl.records import (  # noqa: E402
    Channel,
    Outcome,
    RunStatus,
    SegmentRecord,
    Trajectory,
    TransitionRecord,
    TrialRecord,
)
from pedictl.store.writer import Store  # noqa: E402
from test_plot import hop_like  # noqa: E402

# One xdist worker runs the module (pyproject.toml: --dist loadgroup): its module-scoped world once.
pytestmark = pytest.mark.xdist_group("plot_figures")

HIP_D_M = 0.21  # Minitaur's hip offset from the base origin (robots/minitaur/constants.py)
SEG = (0.6, 1.3)  # the dismount segment's span [s]
LIMITS = {"dismount-stool": 0.35, "dismount-cart": 0.43}


def dismount_like(case: str, index: int, backend: str, *, amp: float = 0.06,
                  outcome: Outcome = Outcome.SUCCESS, reached: bool = True) -> TrialRecord:
    """A mount → dismount task trial: 1.5 s of base x, z, phi, the dismount segment SEG with the
    case's limit in its metrics (and in the trial's, prefixed), as the task records them."""
    n = 1500
    t = np.arange(n) * DT_S
    x = 0.4 + 0.3 * t
    z = 0.30 + amp * np.sin(2 * np.pi * t) + 0.001 * index
    phi = 0.25 * np.sin(np.pi * t)
    traj = Trajectory([Channel("t", "s", t), Channel("x", "m", x), Channel("z", "m", z),
                       Channel("phi", "rad", phi)])
    limit = LIMITS[case]
    t0, t1 = SEG if reached else (math.nan, math.nan)
    segs = [
        SegmentRecord("mount", "mount", 0.0, SEG[0], "success", "", {}, [], []),
        SegmentRecord("dismount", "dismount", t0, t1, outcome.value if reached else "not_reached", "",
                      {"front_hip_limit_m": limit} if reached else {}, [], []),
    ]
    return TrialRecord(
        case=case, backend=backend, index=index, seed=index, outcome=outcome, reason="",
        started_at=1.7e9 + index, duration_s=1.0, sim_time_s=n * DT_S,
        metrics={"dismount.front_hip_limit_m": limit} if reached else {},
        params={"task": case, "behaviors": ["mount", "dismount"], "mount": {"behavior": "mount"},
                "dismount": {"behavior": "dismount"}},
        transitions=[TransitionRecord(0.1, "CROUCH", "DSG", "settled", {})], predictions=[],
        trajectory=traj, segments=segs,
    )


def leap_like(case: str, index: int, backend: str) -> TrialRecord:
    n = 600
    t = np.arange(n) * DT_S
    path = ["CROUCH", "DSG", "SSG", "A1", "DSS", "A2", "LAND"]
    params = {"behavior": "leap", "targets": {
        "xd_target_mps": 1.0, "zd_target_mps": 1.9, "eps_x_mps": 0.1, "eps_z_mps": 0.1,
        "dss_xd_target_mps": 0.9, "dss_zd_target_mps": 1.8}}
    traj = Trajectory([Channel("t", "s", t), Channel("com_xd", "m/s", np.sin(t) + 0.01 * index),
                       Channel("com_zd", "m/s", np.cos(t)), Channel("phi", "rad", 0.1 * t),
                       Channel("z", "m", 0.2 + 0 * t)])
    trs = [TransitionRecord(0.05 + 0.08 * j + 0.002 * index, a, b, "g", {})
           for j, (a, b) in enumerate(zip(path, path[1:]))]
    return TrialRecord(case=case, backend=backend, index=index, seed=index,
                       outcome=Outcome.SUCCESS, reason="", started_at=1.7e9, duration_s=1.0,
                       sim_time_s=n * DT_S, metrics={}, params=params, transitions=trs,
                       predictions=[], trajectory=traj)


def save(store: Store, case: str, backend: str, records: list[TrialRecord]) -> list[int]:
    rid = store.begin_run(make_run_info(case, backend, n_trials=len(records)))
    ids = [store.save_trial(rid, r) for r in records]
    store.end_run(rid, RunStatus.COMPLETED, 1.7e9 + 100)
    return ids


@pytest.fixture(scope="module")
def db(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    path = tmp_path_factory.mktemp("figs") / "trials.db"
    ids: dict[str, list[int]] = {}
    with Store.open(path) as store:
        sim = [hop_like("hop-level", i, 0.0, 0.09) for i in range(3)]
        hw = [dataclasses.replace(hop_like("hop-level", i, 0.0, 0.1), backend="hardware")
              for i in range(2)]
        ids["hop-sim"] = save(store, "hop-level", "pybullet", sim)
        ids["hop-hw"] = save(store, "hop-level", "hardware", hw)
        for case in LIMITS:
            ids[f"{case}-sim"] = save(store, case, "pybullet",
                                      [dismount_like(case, i, "pybullet") for i in range(3)])
            ids[f"{case}-hw"] = save(store, case, "hardware",
                                     [dismount_like(case, i, "hardware", amp=0.05) for i in range(2)]
                                     + [dismount_like(case, 9, "hardware", reached=False,
                                                      outcome=Outcome.FAILURE)])
        for case in ("leap-low-box", "leap-high-box"):
            ids[f"{case}-sim"] = save(store, case, "pybullet", [leap_like(case, i, "pybullet") for i in range(2)])
            ids[f"{case}-hw"] = save(store, case, "hardware", [leap_like(case, i, "hardware") for i in range(2)])
    return {"path": path, "ids": ids}


def traces(fig: Any) -> dict[str, Any]:
    return {ln.get_gid(): ln for ax in fig.get_axes() for ln in ax.lines
            if (ln.get_gid() or "").startswith("trace:")}


# --------------------------------------------------------------------------- Fig. 6


def test_fig6_draws_both_backends_hardware_solid_simulation_dotted(db: dict[str, Any]) -> None:
    with Store.open(db["path"], create=False) as store:
        (ct,) = load_cases(store, "hop-level")
    assert sorted(tr.backend for tr in ct.traces) == ["hardware"] * 2 + ["pybullet"] * 3
    fig = build_figure([ct])
    lines = traces(fig)
    for tid in db["ids"]["hop-hw"]:
        assert lines[f"trace:hop-level:{tid}"].get_linestyle() == "-"
    for tid in db["ids"]["hop-sim"]:
        assert lines[f"trace:hop-level:{tid}"].get_linestyle() == ":"
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "robot (hardware): solid" in texts and "simulation (pybullet): dotted" in texts
    assert any("5 trials" in t and "(hardware 2, pybullet 3)" in t for t in texts)


# --------------------------------------------------------------------------- Fig. 8


def test_fig8_front_hip_height_over_the_dismount_segment_with_the_limit(db: dict[str, Any]) -> None:
    with Store.open(db["path"], create=False) as store:
        cases = load_dismount_cases(store, ["dismount-stool", "dismount-cart"])
        traj = store.get_trajectory(db["ids"]["dismount-stool-sim"][0])
    stool, cart = cases
    assert [len(c.traces) for c in cases] == [5, 5]
    assert [(s.trial_id, s.reason) for s in stool.skipped] == [
        (db["ids"]["dismount-stool-hw"][-1], "dismount not_reached")]
    assert stool.limits == [0.35] and cart.limits == [0.43]
    # The height is the front hip's, z + d sin(phi), on the segment, time from its start.
    t, z, phi = (np.asarray(traj.get(n)) for n in ("t", "z", "phi"))
    on = (t >= SEG[0] - 1e-9) & (t <= SEG[1] + 1e-9)
    tr = stool.traces[0]
    assert tr.t[0] == pytest.approx(0.0) and tr.t[-1] == pytest.approx(SEG[1] - SEG[0])
    assert np.allclose(tr.height, z[on] + HIP_D_M * np.sin(phi[on]), atol=1e-12)
    nose_up = phi[on] > 0.1  # pitched nose-up, the front hip rides above the base; down, below
    assert nose_up.any() and (~nose_up).any()
    assert np.all((tr.height - z[on])[nose_up] > 0.02)
    assert np.all((tr.height - z[on])[phi[on] < 0] < 0)

    fig = build_fig8(cases)
    axes = fig.get_axes()
    assert len(axes) == 2 and axes[1].get_xlabel() == "time since the dismount's start [s]"
    for ax, case in zip(axes, LIMITS):
        (lim,) = [ln for ln in ax.lines if ln.get_gid() == f"limit:{case}"]
        assert lim.get_ydata()[0] == pytest.approx(LIMITS[case])
        assert matplotlib.colors.to_rgb(lim.get_color()) == (1.0, 0.0, 0.0)
        assert case in ax.get_title(loc="left") and "limit 0." in ax.get_title(loc="left")
    lines = traces(fig)
    assert len(lines) == 10
    for tid in db["ids"]["dismount-stool-sim"]:
        ln = lines[f"trace:dismount-stool:{tid}"]
        assert ln.get_linestyle() == ":" and matplotlib.colors.to_rgb(ln.get_color()) == (0, 0, 0)
    for tid in db["ids"]["dismount-cart-hw"][:2]:
        ln = lines[f"trace:dismount-cart:{tid}"]
        assert ln.get_linestyle() == "-" and matplotlib.colors.to_rgb(ln.get_color()) != (0, 0, 0)
    assert np.allclose(lines[f"trace:dismount-stool:{db['ids']['dismount-stool-sim'][0]}"].get_ydata(),
                       tr.height)


def test_plot_picks_the_figure_for_the_behavior(db: dict[str, Any], tmp_path: Path) -> None:
    with Store.open(db["path"], create=False) as store:
        d = store.get_trial(db["ids"]["dismount-cart-sim"][0])
        assert figure_for(d.params, d.segments) == "8"
        assert figure_for(store.get_trial(db["ids"]["leap-low-box-sim"][0]).params) == "10"
        assert figure_for(store.get_trial(db["ids"]["hop-sim"][0]).params) == "6"
        s = plot_figure(store, ["dismount-stool", "dismount-cart"], tmp_path / "f8.png")
    assert (s.figure, s.trials_drawn, s.trials_skipped) == ("8", 10, 2)
    run = CliRunner().invoke
    db_path = str(db["path"])
    for suffix, magic in ((".png", b"\x89PNG"), (".pdf", b"%PDF")):
        out = tmp_path / f"fig8{suffix}"
        r = run(plot_command, ["dismount-stool", "-o", str(out), "--db", db_path])
        assert r.exit_code == 0, r.output
        assert "(Fig. 8)" in r.stdout and "5 trial(s) drawn, 1 skipped" in r.stdout
        assert "dismount not_reached" in r.stderr
        assert out.read_bytes().startswith(magic)
    r = run(plot_command, ["leap-low-box", "leap-high-box", "-o", str(tmp_path / "f10.png"),
                           "--db", db_path])
    assert r.exit_code == 0 and "(Fig. 10)" in r.stdout and "8 trial(s) drawn" in r.stdout
    r = run(plot_command, ["hop-level", "-o", str(tmp_path / "f6.png"), "--db", db_path])
    assert r.exit_code == 0 and "Fig." not in r.stdout and "5 trial(s) drawn" in r.stdout
    r = run(plot_command, ["hop-level", "dismount-stool", "-o", str(tmp_path / "mixed.png"),
                           "--db", db_path])
    assert r.exit_code == 2 and "different figures" in r.stderr
    assert "hop-level: Fig. 6" in r.stderr and "dismount-stool: Fig. 8" in r.stderr
    assert not (tmp_path / "mixed.png").exists()
    r = run(plot_command, ["dismount-stool", "-o", str(tmp_path / "f.gif"), "--db", db_path])
    assert r.exit_code == 2 and "unsupported output format '.gif'" in r.stderr
    r = run(plot_command, ["hop-level", "--figure", "8", "-o", str(tmp_path / "f.png"),
                           "--db", db_path])  # asked for: hop trials have no dismount segment
    # An empty figure is refused: exit 2, one line, no file.
    assert r.exit_code == 2 and "no trial of hop-level has a dismount segment (Fig. 8)" in r.stderr, r.output
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "f.png").exists()


# --------------------------------------------------------------------------- Fig. 10


def test_fig10_one_column_per_case_hardware_solid_simulation_dotted(db: dict[str, Any]) -> None:
    with Store.open(db["path"], create=False) as store:
        fig = build_fig10(store, ["leap-low-box", "leap-high-box"])
    assert len(fig.get_axes()) == 8
    lines = traces(fig)
    assert len(lines) == 4 * 8
    for case in ("leap-low-box", "leap-high-box"):
        for tid in db["ids"][f"{case}-hw"]:
            assert lines[f"trace:{tid}:com_xd"].get_linestyle() == "-"
        for tid in db["ids"][f"{case}-sim"]:
            assert lines[f"trace:{tid}:com_xd"].get_linestyle() == ":"
    # One colour per case (a family), the same on both backends.
    low = {matplotlib.colors.to_hex(lines[f"trace:{t}:z"].get_color())
           for t in db["ids"]["leap-low-box-sim"] + db["ids"]["leap-low-box-hw"]}
    high = {matplotlib.colors.to_hex(lines[f"trace:{t}:z"].get_color())
            for t in db["ids"]["leap-high-box-sim"] + db["ids"]["leap-high-box-hw"]}
    assert len(low) == 1 and len(high) == 1 and low != high


# --------------------------------------------------------------------------- several databases


def test_trials_of_several_databases_are_drawn_together(tmp_path: Path) -> None:
    sim_db, lab_db = tmp_path / "sim.db", tmp_path / "lab.db"
    with Store.open(sim_db) as store:
        save(store, "dismount-stool", "pybullet", [dismount_like("dismount-stool", i, "pybullet") for i in range(3)])
        save(store, "hop-level", "pybullet", [hop_like("hop-level", 0, 0.0, 0.09)])
    with Store.open(lab_db) as store:
        save(store, "dismount-stool", "hardware", [dismount_like("dismount-stool", i, "hardware") for i in range(2)])
    with Store.open(sim_db, create=False) as s1, Store.open(lab_db, create=False) as s2:
        (dc,) = load_dismount_cases([s1, s2], "dismount-stool")
        assert sorted(tr.backend for tr in dc.traces) == ["hardware"] * 2 + ["pybullet"] * 3
        with pytest.raises(ValueError, match="one database"):
            load_dismount_cases([s1, s2], "dismount-stool", run_id=1)
    run = CliRunner().invoke
    out = tmp_path / "f8.png"
    r = run(plot_command, ["dismount-stool", "-o", str(out), "--db", str(sim_db), "--db", str(lab_db)])
    assert r.exit_code == 0, r.output
    assert "(Fig. 8); 5 trial(s) drawn, 0 skipped" in r.stdout and out.exists()
    r = run(plot_command, ["dismount-stool", "-o", str(out), "--db", str(lab_db)])
    assert r.exit_code == 0 and "2 trial(s) drawn" in r.stdout
    r = run(plot_command, ["dismount-stool", "--run", "1", "-o", str(out), "--db", str(sim_db),
                           "--db", str(lab_db)])
    assert r.exit_code == 2 and "one database" in r.stderr
    r = run(plot_command, ["hop-level", "-o", str(out), "--db", str(lab_db), "--db", str(sim_db)])
    assert r.exit_code == 0 and "1 trial(s) drawn" in r.stdout  # a case in only one database
    r = run(plot_command, ["leap-low-box", "-o", str(out), "--db", str(lab_db), "--db", str(sim_db)])
    assert r.exit_code == 2 and "cases present: dismount-stool, hop-level" in r.stderr


def test_fig6_of_a_task_reads_the_take_off_of_its_first_behavior(tmp_path: Path) -> None:
    rec = hop_like("mount-dismount", 0, 0.2, 0.1)
    mount_params = dict(rec.params, takeoff_mode="DSG")
    rec = dataclasses.replace(rec, params={"task": "mount-dismount", "behaviors": ["mount", "dismount"],
                                           "mount": mount_params, "dismount": {}})
    with Store.open(tmp_path / "t.db") as store:
        save(store, "mount-dismount", "pybullet", [rec])
        (ct,) = load_cases(store, "mount-dismount")
    assert ct.basin == {"phi": (0.2, 0.05), "xd": (0.65, 0.1), "zd": (1.5, 0.1)}
    assert len(ct.traces) == 1 and ct.traces[0].basin_exit
