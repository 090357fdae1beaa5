"""``pedictl compare``: the exact Fisher test, the time warp, zero and constant differences,
refused selections (layers 1 and 4 on fake records), and one real sim-vs-emulator hop."""

from __future__ import annotations

import copy
import csv
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from factories import make_run_info, make_trial_record
from pedictl.analysis import compare as C
from pedictl.cli.main import cli
from pedictl.records import Channel, Outcome, RunStatus, Trajectory, TransitionRecord
from pedictl.store.writer import Store


def _run(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def _save(store: Store, backend: str, records: list) -> list[int]:
    rid = store.begin_run(make_run_info("hop-level", backend, n_trials=len(records)))
    ids = [store.save_trial(rid, r) for r in records]
    store.end_run(rid, RunStatus.COMPLETED, 1.0)
    return ids


# --------------------------------------------------------------------------- Fisher


@pytest.mark.parametrize("table, p", [
    ((5, 0, 1, 4), 10 / 210),           # C(6,5)C(4,0)/C(10,5) + the mirror table
    ((3, 1, 1, 3), 0.4857142857142857),  # R: fisher.test(matrix(c(3,1,1,3),2))$p.value
    ((1, 9, 11, 3), 0.002759456185220),  # scipy's documented example
    ((0, 0, 0, 0), 1.0),
    ((4, 0, 4, 0), 1.0),
])
def test_fisher_exact_matches_known_values(table, p):
    assert C.fisher_exact(*table) == pytest.approx(p, rel=1e-9)


def test_fisher_exact_is_symmetric_in_rows_and_columns():
    assert C.fisher_exact(7, 2, 3, 8) == pytest.approx(C.fisher_exact(3, 8, 7, 2), rel=1e-12)
    assert C.fisher_exact(7, 2, 3, 8) == pytest.approx(C.fisher_exact(7, 3, 2, 8), rel=1e-12)


# --------------------------------------------------------------------------- warp


def test_warp_puts_the_anchors_on_the_reference_and_shifts_outside():
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.5, 0.9])
    w = C.warp(t, [0.1, 0.3], [0.2, 0.6])
    assert w.tolist() == pytest.approx([0.1, 0.2, 0.4, 0.6, 0.8, 1.2])


def _phase_trial(index: int, t_switch: float, t_end: float, backend: str = "pybullet"):
    """A trial whose channel 'z' is a function of the phase: 0 -> 1 linearly up to the switch,
    then 1 -> 3 linearly up to t_end; a transition A -> B at t_switch and B -> C at t_end."""
    rec = make_trial_record("hop-level", backend, index=index, n_ticks=10)
    t = np.arange(0.0, t_end + 0.2 + 1e-9, 0.001)
    z = np.where(t < t_switch, t / t_switch,
                 np.where(t < t_end, 1 + 2 * (t - t_switch) / (t_end - t_switch), 3.0))
    rec.trajectory = Trajectory([Channel("t", "s", t), Channel("z", "m", z)])
    rec.transitions = [TransitionRecord(t_switch, "A", "B", "g1", {}),
                       TransitionRecord(t_end, "B", "C", "g2", {})]
    rec.sim_time_s = float(t[-1])
    return rec


def test_trials_of_different_durations_align_on_their_transitions(tmp_path):
    with Store.open(tmp_path / "t.db") as store:
        _save(store, "pybullet", [_phase_trial(0, 0.2, 0.5), _phase_trial(1, 0.2, 0.5)])
        _save(store, "hardware", [_phase_trial(0, 0.3, 0.8, "hardware"), _phase_trial(1, 0.25, 0.7, "hardware")])
        res = C.compare_stores(store, {"backend": "pybullet"}, store, {"backend": "hardware"}, ["z"])
    assert [a["ref_t_s"] for a in res.anchors] == pytest.approx([0.2375, 0.625])
    rows = {r["mode"]: r for r in res.channels}
    # Between the transitions the warp stretches each phase onto the reference: the
    # phase-locked traces agree (to interpolation error) although B lasts 0.3-0.5 s ...
    assert rows["B"]["max_abs_diff"] < 0.02 and rows["C"]["max_abs_diff"] < 1e-9
    # ... before the first one it only shifts (slope 1), so A's different ramps stay apart.
    assert rows["A"]["max_abs_diff"] > 0.1
    # ... and the timing tables report the raw differences: 0.2 - {0.3, 0.25} and 0.5 - {0.8, 0.7}.
    timing = {r["transition"]: r for r in res.timing}
    assert timing["A->B"]["diff_median_s"] == pytest.approx(-0.075)
    assert timing["B->C"]["diff_median_s"] == pytest.approx(-0.25)
    # pairs: -0.3, -0.3, -0.2, -0.2 -> quartiles -0.3 and -0.2 (numpy linear percentiles)
    assert timing["B->C"]["diff_iqr_s"] == pytest.approx(0.1)


# --------------------------------------------------------------------------- zero / constant


@pytest.fixture()
def twin_db(tmp_path):
    """Three fake trials saved as pybullet, the same three as hardware with z + 0.01 m, and a
    'mount' trial whose transitions share no mode with them."""
    db = tmp_path / "t.db"
    recs = [make_trial_record("hop-level", "pybullet", index=i, n_ticks=300) for i in range(3)]
    recs[2].outcome = Outcome.FAILURE
    shifted = []
    for r in recs:
        s = copy.deepcopy(r)
        s.backend = "hardware"
        for c in s.trajectory.channels:
            if c.name == "z":
                c.data = c.data + 0.01
        shifted.append(s)
    other = make_trial_record("mount-stool-level", "pybullet", index=0)
    other.transitions = [TransitionRecord(0.1, "CROUCH", "DSG", "settled", {})]
    with Store.open(db) as store:
        _save(store, "pybullet", recs)
        _save(store, "hardware", shifted)
        rid = store.begin_run(make_run_info("mount-stool-level", "pybullet", n_trials=1))
        store.save_trial(rid, other)
    return str(db)


def test_a_selection_against_itself_differs_by_nothing(twin_db):
    with Store.open(twin_db, create=False) as store:
        res = C.compare_stores(store, {"case": "hop-level", "backend": "pybullet"},
                               store, {"case": "hop-level", "backend": "pybullet"})
    assert res.channels and all(r["rms_diff"] == 0.0 and r["max_abs_diff"] == 0.0 for r in res.channels)
    assert all(r["spread_a"] == r["spread_b"] for r in res.channels)
    assert all(r["diff_median_s"] == 0.0 and r["diff_iqr_s"] == 0.0 for r in res.timing)
    assert res.success["fisher_p"] == 1.0 and res.success["A"]["successes"] == 2


def test_a_constant_offset_on_one_channel_is_reported_as_that_constant(twin_db):
    res = _run("compare", "--db", twin_db, "--case", "hop-level", "--a", "backend=hardware",
               "--b", "backend=pybullet", "--channel", "z", "--channel", "x", "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    z = [r for r in out["channels"] if r["channel"] == "z"]
    x = [r for r in out["channels"] if r["channel"] == "x"]
    assert {r["mode"] for r in z} == {"stance", "flight", "all"}
    for r in z:
        assert r["rms_diff"] == pytest.approx(0.01, abs=1e-12)
        assert r["max_abs_diff"] == pytest.approx(0.01, abs=1e-12)
        assert r["mean_diff"] == pytest.approx(0.01, abs=1e-12)
    assert all(r["max_abs_diff"] == 0.0 for r in x)
    # Predictions: the fake records' one realised prediction, error 0.0608 - 0.065 on both sides.
    (p,) = out["predictions"]
    assert p["a_median"] == pytest.approx(-0.0042) and p["b_median"] == pytest.approx(-0.0042)


def test_markdown_and_plot(twin_db, tmp_path):
    png = tmp_path / "o.png"
    res = _run("compare", "--db", twin_db, "--case", "hop-level", "--a", "backend=hardware",
               "--b", "backend=pybullet", "--md", "--plot", str(png))
    assert res.exit_code == 0, res.output
    assert "| channel | unit | mode |" in res.stdout and "Fisher exact p = 1" in res.stdout
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args, message", [
    (["--a", "backend=hardware", "--b", "backend=nope"], "matches no trials"),
    (["--a", "case=hop-level", "--b", "case=mount-stool-level"], "share no mode graph"),
    (["--a", "colour=red", "--b", "backend=pybullet"], "unknown selection key"),
    ([], "give two selections"),
    # No --b: B would be everything, A included (Fisher p = 1 against itself): refused.
    (["--a", "trial=1"], "--b missing"),
    (["--b", "backend=hardware"], "--a missing"),
    (["--a", "trial=1,2", "--b", "backend=pybullet"], "share 2 trial(s) (1, 2)"),
    # A repeated key is refused (not the last one silently kept)...
    (["--a", "backend=hardware", "--a", "backend=pybullet", "--b", "trial=1"], "given twice"),
])
def test_refused_selections_exit_2_with_one_line(twin_db, args, message):
    res = _run("compare", "--db", twin_db, *args)
    assert res.exit_code == 2
    assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_repeated_trial_ids_accumulate(twin_db):
    # ... but trial= ids combine: --a trial=4 --a trial=5 is trials 4 and 5.
    res = _run("compare", "--db", twin_db, "--a", "trial=4", "--a", "trial=5", "--b", "trial=1",
               "--b", "2", "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["success"]["A"]["n"] == 2 and out["success"]["B"]["n"] == 2


# --------------------------------------------------------------------------- real


def _mode_switch_times(csv_text: str, modes: list[str] | None = None) -> dict:
    """Transition times read back from an exported CSV's mode channel: the first tick of each
    new mode (the recorder writes the row after the mode switched), keyed like compare's
    anchors, (src, dst, occurrence); mode indices name ``modes`` (the recorded graph's order)."""
    rows = list(csv.DictReader(csv_text.splitlines()))
    t = [float(r["t [s]"]) for r in rows]
    m = [int(r["mode [index]"]) for r in rows]
    name = (lambda i: modes[i]) if modes else str
    out, seen = {}, {}
    for i in range(1, len(m)):
        if m[i] != m[i - 1]:
            key = (name(m[i - 1]), name(m[i]))
            seen[key] = seen.get(key, 0) + 1
            out[(*key, seen[key])] = t[i]
    return out


def _sim_vs_emulator(tmp_path, case: str, n: int) -> dict:
    """n trials of ``case`` on pybullet and n on the hardware backend against an emulator with
    mismatch (motor strength -10 %, ground mu 0.45, latency 2 ms); ``compare --json`` of them,
    checked against the transition times read back from every trial's exported CSV. The emulator
    runs in lockstep, so its latency and the host's ticks are counted, not timed: a busy machine
    gives the same trials (in real time it stalled the link into error trials, or failed a run)."""
    from hw_helpers import EmulatorProcess

    db = str(tmp_path / "t.db")
    assert _run("run", case, "--trials", str(n), "--db", db).exit_code == 0
    emu = EmulatorProcess("--lockstep", "--motor-strength", "0.9", "--ground-friction", "0.45", "--latency-ms", "2")
    try:
        res = _run("run", case, "--trials", str(n), "--db", db, "--backend", "hardware",
                   "--robot", emu.url, "--yes")
        assert res.exit_code == 0, res.output
    finally:
        emu.close()
    res = _run("compare", "--db", db, "--case", case, "--a", "backend=pybullet",
               "--b", "backend=hardware", "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    with Store.open(db, create=False) as store:
        sides = [[t for t in store.list_trials(backend=b) if t.outcome != "error"]
                 for b in ("pybullet", "hardware")]
    assert sides[0] and sides[1], "every emulated trial ended in error"
    with Store.open(db, create=False) as store:
        modes = list(store.get_trial(sides[0][0].id).params["graph"]["modes"])
    switches = [[_mode_switch_times(_run("export", str(t.id), "--db", db).stdout, modes) for t in side]
                for side in sides]
    # The transitions every trial of both sides went through: at least the take-off's start. Under
    # this mismatch the emulated robot often fails (weaker motors end DSG on the stroke before
    # guard (5); a slipping leg trips the joint limit, a failure of the behavior), so later
    # transitions need not be shared.
    assert len(out["timing"]) >= 1
    for row in out["timing"]:
        key = (row["src"], row["dst"], row["occurrence"])
        pairs = [a[key] - b[key] for a in switches[0] for b in switches[1]]
        assert row["diff_median_s"] == pytest.approx(float(np.median(pairs)), abs=1e-9)
        assert row["diff_iqr_s"] == pytest.approx(
            float(np.percentile(pairs, 75) - np.percentile(pairs, 25)), abs=1e-9)
    assert out["success"]["A"]["n"] == n
    return out


@pytest.mark.slow
def test_sim_against_the_emulated_robot_with_mismatch(tmp_path):
    """Two hop-level trials per side (a joint-limit trip is a failure and is compared): compare
    runs and its timing matches the exported CSVs."""
    out = _sim_vs_emulator(tmp_path, "hop-level", 2)
    z = next(r for r in out["channels"] if r["channel"] == "com_z" and r["mode"] == "all")
    assert 0 < z["rms_diff"] < 0.1 and math.isfinite(z["spread_a"])


@pytest.mark.slow
def test_five_mount_trials_each_side_against_the_emulated_robot(tmp_path):
    """The issue's check: 5 pybullet and 5 emulated mount-stool-level trials with mismatch."""
    out = _sim_vs_emulator(tmp_path, "mount-stool-level", 5)
    modes = {r["mode"] for r in out["channels"]}
    # Per-mode rows exist for the modes every compared trial went through: at least the
    # take-off's (an emulated trial under this mismatch may fail in DSG: a joint-limit trip).
    assert {"all", "CROUCH", "DSG"} <= modes
