"""``pedictl import``: a CSV of 5 trials logged elsewhere (written here from a pybullet trial,
with noise) imports, is judged, reports and compares; malformed files name their line and
column and leave the store unchanged; missing channels are named, not guessed."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest
from click.testing import CliRunner

from pedictl.cli.main import cli
from pedictl.store.writer import Store
from recorded import copy_recorded

# One xdist worker runs the module (pyproject.toml: --dist loadgroup): its module-scoped world once.
pytestmark = pytest.mark.xdist_group("import")

MOCAP = ["x", "y", "z", "phi", "roll", "yaw", "xd", "yd", "zd", "phid", "roll_rate", "yaw_rate",
         "com_x", "com_z", "com_xd", "com_zd"]
LEGS = ("FL", "RL", "FR", "RR")


def _run(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """One real hop-level trial on pybullet (``pedictl run hop-level --trials 1 --seed 3``, the
    session's, copied), and its trajectory and transitions."""
    d = tmp_path_factory.mktemp("imp")
    db = str(copy_recorded(tmp_path_factory, "hop-level-seed-3", d / "src.db"))
    with Store.open(db, create=False) as store:
        return {"db": db, "dir": d, "traj": store.get_trajectory(1), "detail": store.get_trial(1)}


def _write(path, header: list[str], rows: list[list]) -> str:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return str(path)


def _logged_csv(source, path, n_trials: int = 5, columns: list[str] | None = None, noise: bool = True) -> str:
    """The source trial as a lab's logger would write it: mocap pose + velocities with noise,
    joint angles, toe tips and contacts, mode names and the guard at each switch."""
    traj, d = source["traj"], source["detail"]
    modes = list(d.params["graph"]["modes"])
    names = columns or (MOCAP + [n for n in traj.names() if n.startswith(("q.", "toe_x.", "toe_z.", "toe_ground.",
                                                                         "toe_object."))]
                        + ["ground_contact_links", "object_contact_links"])
    units = {c.name: c.unit for c in traj.channels}
    header = ["trial", "t [s]"] + [f"{n} [{units[n]}]" for n in names] + ["mode", "guard"]
    guards = {round(tr.t_s, 6): tr.guard for tr in d.transitions}
    t = traj.get("t")
    mode = [modes[i] for i in traj.get("mode")]
    rows = []
    for k in range(n_trials):
        rng = np.random.default_rng(k)
        cols = []
        for n in names:
            v = np.asarray(traj.get(n))
            if noise and n in MOCAP:  # 0.2 mm / 1 mrad poses, 2 mm/s / 5 mrad/s velocities
                scale = {"m": 2e-4, "rad": 1e-3, "m/s": 2e-3, "rad/s": 5e-3}[units[n]]
                v = v + scale * rng.standard_normal(len(v))
            cols.append(v.astype(int).tolist() if v.dtype.kind in "biu" else [repr(float(x)) for x in v])
        for i in range(len(t)):
            g = guards.get(round(float(t[i]), 6), "") if i and mode[i] != mode[i - 1] else ""
            rows.append([k, repr(float(t[i]))] + [c[i] for c in cols] + [mode[i], g])
    return _write(path, header, rows)


def _counts(db: str) -> tuple[int, int]:
    with Store.open(db, create=False) as store:
        return len(store.list_runs()), len(store.list_trials())


def test_five_logged_trials_import_judged_report_and_compare(source, tmp_path):
    f = _logged_csv(source, tmp_path / "lab.csv")
    db = str(tmp_path / "t.db")
    res = _run("import", f, "--case", "hop-level", "--db", db, "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert len(out["trials"]) == 5
    with Store.open(db, create=False) as store:
        trials = store.list_trials(metrics=["takeoff_err_zd_mps", "apex_rise_frac_of_target"])
        d = store.get_trial(trials[0].id)
    src = source["detail"]
    assert all(t.backend == "hardware" for t in trials)
    assert [t.outcome.value for t in trials] == ["success"] * 5, [t.reason for t in trials]
    for t in trials:  # judged from the noisy ground truth: close to the simulator's own figures
        assert abs(t.metrics["takeoff_err_zd_mps"] - src.metrics["takeoff_err_zd_mps"]) < 0.01
        assert abs(t.metrics["apex_rise_frac_of_target"] - src.metrics["apex_rise_frac_of_target"]) < 0.02
    assert [(tr.src, tr.dst, tr.guard, tr.t_s) for tr in d.transitions] == [
        (tr.src, tr.dst, tr.guard, tr.t_s) for tr in src.transitions]
    assert d.params["import"]["trial"] == "0" and d.params["engine"]["imported"]
    assert any(p.name == "R_DSG_DSS@liftoff" and p.actual is not None for p in d.predictions)

    rep = _run("report", "--db", db, "--format", "csv", "--min-success", "0.5")
    assert rep.exit_code == 0, rep.output
    (row,) = list(csv.DictReader(io.StringIO(rep.stdout)))
    assert (row["case"], row["segment"], row["backend"], row["n"], row["successes"]) == (
        "hop-level", "hop", "hardware", "5", "5")

    cmp = _run("compare", "--db-a", source["db"], "--a", "backend=pybullet", "--db-b", db,
               "--b", "backend=hardware", "--json")
    assert cmp.exit_code == 0, cmp.output
    res = json.loads(cmp.stdout)
    assert len(res["timing"]) == 4 and all(r["diff_median_s"] == 0.0 for r in res["timing"])
    x = next(r for r in res["channels"] if r["channel"] == "x" and r["mode"] == "all")
    assert x["rms_diff"] < 2e-4 and x["spread_b"] > 1e-4  # the noise, averaged over 5 trials


def test_missing_channels_are_named_and_the_trial_is_not_judged(source, tmp_path):
    f = _logged_csv(source, tmp_path / "few.csv", n_trials=1, columns=MOCAP)
    db = str(tmp_path / "t.db")
    res = _run("import", f, "--case", "hop-level", "--db", db, "--json")
    assert res.exit_code == 0, res.output
    (t,) = json.loads(res.stdout)["trials"]
    assert t["outcome"] == "error" and t["reason"].startswith("not judged: missing ")
    assert "toe_ground.FL (takeoff_in_basin)" in t["reason"]
    assert "ground_contact_links (only_toe_tips_touch)" in t["reason"]


def test_an_exported_trial_imports_again(source, tmp_path):
    exported = tmp_path / "e.csv"
    assert _run("export", "1", "--db", source["db"], "-o", str(exported)).exit_code == 0
    db = str(tmp_path / "t.db")
    res = _run("import", str(exported), "--case", "hop-level", "--db", db, "--json")
    assert res.exit_code == 0, res.output
    (t,) = json.loads(res.stdout)["trials"]
    # DSG -> A has three guards and the export names none: the take-off is not judged.
    assert t["outcome"] == "error" and "guard column (DSG" in t["reason"]
    with Store.open(db, create=False) as store:
        assert np.array_equal(store.get_trajectory(1).get("com_zd"), source["traj"].get("com_zd"))


GOOD = ["t [s]", "x [m]", "z [m]", "toe_ground.FL", "mode", "guard"]


def _rows():
    return [["0.000", "0.0", "0.12", "1", "CROUCH", ""], ["0.001", "0.0", "0.12", "1", "CROUCH", ""],
            ["0.002", "0.0", "0.12", "1", "DSG", "settled"], ["0.003", "0.0", "0.12", "1", "DSG", ""]]


def _bad(kind: str, path) -> tuple[str, str]:
    """A malformed file of one kind, and the text its error must hold (line and column)."""
    h, r = list(GOOD), _rows()
    if kind == "empty":
        path.write_text("")
        return str(path), "line 1, column 1: the file is empty"
    if kind == "unknown column":
        h[2] = "height [m]"
        want = "line 1, column 3: unknown channel 'height'"
    elif kind == "wrong unit":
        h[1] = "x [mm]"
        want = "line 1, column 2: x is in [m], not [mm]"
    elif kind == "duplicate column":
        h[2] = "x"
        want = "line 1, column 3: column 'x' repeats column 2"
    elif kind == "no mode column":
        h, r = h[:4], [row[:4] for row in r]
        want = "line 1, column 5: no 'mode' column"
    elif kind == "not a number":
        r[1][2] = "0.12m"
        want = "line 3, column 3: z: '0.12m' is not a number"
    elif kind == "short row":
        r[2] = r[2][:4]
        want = "line 4, column 5: 4 fields, the header has 6"
    elif kind == "time not increasing":
        r[3][0] = "0.002"
        want = "line 5, column 1: t = 0.002 s does not increase"
    elif kind == "unknown mode":
        r[3][4] = "JUMP"
        want = "line 5, column 5: mode 'JUMP' is not a mode of the case"
    elif kind == "bad flag":
        r[0][3] = "2"
        want = "line 2, column 4: toe_ground.FL: '2' is not 0 or 1"
    elif kind == "bad guard":
        r[2][5] = "stroke_end"
        want = "line 4, column 6: guard 'stroke_end' is not on CROUCH -> DSG"
    elif kind == "no such edge":
        r[2][4], r[3][4] = "LAND", "LAND"
        want = "line 4, column 5: no edge CROUCH -> LAND"
    elif kind == "bad trial":
        h, r = ["trial"] + h, [["a"] + row for row in r]
        want = "line 2, column 1: trial 'a' is not an integer"
    elif kind == "infinite value":
        r[2][1] = "inf"
        want = "line 4, column 2: x: 'inf' is not finite"
    elif kind in ("negative bitmask", "huge bitmask", "bitmask past int64"):
        value = {"negative bitmask": "-1", "huge bitmask": "1e23",
                 "bitmask past int64": str(2**63)}[kind]
        h, r = h + ["ground_contact_links"], [row + ["0"] for row in r]
        r[1][6] = value
        want = f"line 3, column 7: ground_contact_links: {value!r} is "
    else:
        raise AssertionError(kind)
    return _write(path, h, r), want


KINDS = ["empty", "unknown column", "wrong unit", "duplicate column", "no mode column",
         "not a number", "short row", "time not increasing", "unknown mode", "bad flag",
         "bad guard", "no such edge", "bad trial", "infinite value", "negative bitmask",
         "huge bitmask", "bitmask past int64"]


def test_malformed_files_name_line_and_column_and_import_nothing(source, tmp_path):
    db = str(tmp_path / "t.db")
    assert _run("import", _logged_csv(source, tmp_path / "ok.csv", n_trials=1), "--case", "hop-level",
                "--db", db).exit_code == 0
    before = _counts(db)
    for kind in KINDS:
        f, want = _bad(kind, tmp_path / f"{kind.replace(' ', '_')}.csv")
        res = _run("import", f, "--case", "hop-level", "--db", db)
        assert res.exit_code == 2, (kind, res.output)
        assert want in res.stderr, (kind, res.stderr)
        assert len(res.stderr.strip().splitlines()) == 1
        assert _counts(db) == before, kind


def test_a_good_file_imports_and_a_bad_second_trial_imports_nothing(tmp_path):
    db = str(tmp_path / "t.db")
    h = ["trial"] + GOOD
    good = [["0"] + r for r in _rows()]
    ok = _write(tmp_path / "ok.csv", h, good)
    assert _run("import", ok, "--case", "hop-level", "--db", db).exit_code == 0
    before = _counts(db)
    bad = good + [["1"] + r for r in _rows()]
    bad[-1][1] = "nan"
    res = _run("import", _write(tmp_path / "bad.csv", h, bad), "--case", "hop-level", "--db", db)
    assert res.exit_code == 2 and "line 9, column 2: t is 'nan'" in res.stderr
    assert _counts(db) == before == (1, 1)
    assert _run("import", ok, "--case", "no-such-case", "--db", db).exit_code == 2


def test_a_byte_order_mark_is_accepted_and_nan_and_big_bitmasks_kept(tmp_path):
    db = str(tmp_path / "t.db")
    rows = [row + ["nan" if i == 1 else "0", str(2**62 + 1)] for i, row in enumerate(_rows())]
    path = tmp_path / "bom.csv"
    _write(path, GOOD + ["com_x", "ground_contact_links"], rows)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())  # a spreadsheet's UTF-8 BOM
    res = _run("import", str(path), "--case", "hop-level", "--db", db)
    assert res.exit_code == 0, res.output
    with Store.open(db, create=False) as store:
        traj = store.get_trajectory(1)
    assert traj.get("t")[0] == 0.0 and np.isnan(traj.get("com_x")[1])
    assert traj.get("ground_contact_links").tolist() == [2**62 + 1] * 4  # exact, not via float64


@pytest.mark.parametrize("label", ["pybullet", "", " hardware"])
def test_import_refuses_a_simulator_or_empty_backend_label(tmp_path, label):
    db = tmp_path / "t.db"
    ok = _write(tmp_path / "ok.csv", GOOD, _rows())
    res = _run("import", ok, "--case", "hop-level", "--backend", label, "--db", str(db))
    assert res.exit_code == 2 and "--backend" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert not db.exists()
