"""MCAP export read back with the ``mcap`` reader: every channel, every tick, the transitions,
the predictions and the provenance metadata (fake records; one real mount trial)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from factories import make_run_info, make_trial_record
from pedictl.analysis import mcap_export as M
from pedictl.cli.main import cli
from pedictl.records import RunStatus
from pedictl.store.writer import Store
from recorded import copy_recorded


def _run(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


@pytest.fixture()
def db(tmp_path):
    path = tmp_path / "t.db"
    with Store.open(path) as store:
        rid = store.begin_run(make_run_info(n_trials=2))
        for i in range(2):
            store.save_trial(rid, make_trial_record(index=i, n_ticks=250))
        store.end_run(rid, RunStatus.COMPLETED, 2.0)
    return str(path)


def _value(msg: dict, name: str):
    head, _, tail = name.partition(".")
    return msg[head][tail] if tail else msg[name]


def _check_trial(topics: dict, meta: dict, store: Store, tid: int, prefix: str = "") -> None:
    traj, d = store.get_trajectory(tid), store.get_trial(tid)
    n = len(traj)
    for c in traj.channels:
        if c.name == "t":
            continue
        msgs = topics[f"{prefix}/{M.channel_group(c.name)}"]
        assert len(msgs) == n
        got = np.array([_value(m, c.name) for m in msgs])
        want = np.asarray(c.data)
        # JSON carries float32 widened to float64 exactly; round-trip to the stored dtype.
        assert np.array_equal(got.astype(want.dtype), want), c.name
    body = topics[f"{prefix}/body"]
    assert [m["tick"] for m in body] == list(range(n))
    assert np.array_equal([m["t"] for m in body], traj.get("t"))
    trs = topics[f"{prefix}/transitions"]
    assert [(m["src"], m["dst"], m["guard"], m["t"]) for m in trs] == [
        (t.src, t.dst, t.guard, t.t_s) for t in d.transitions]
    preds = topics[f"{prefix}/predictions"]
    assert len(preds) == len(d.predictions) and preds[1]["actual"] is None
    run, trial = meta[f"{prefix}/run" if prefix else "run"], meta[f"{prefix}/trial" if prefix else "trial"]
    assert trial["id"] == str(tid) and trial["outcome"] == d.outcome.value
    assert json.loads(trial["metrics"])["takeoff_err_xd_mps"] == d.metrics["takeoff_err_xd_mps"]
    assert json.loads(trial["params"]) == d.params
    assert run["git_commit"] == d.run.git_commit and run["config_hash"] == d.run.config_hash
    assert json.loads(run["versions"]) == d.run.versions


def test_one_trial_reads_back_every_channel_tick_and_the_metadata(db, tmp_path):
    out = tmp_path / "one.mcap"
    res = _run("export", "1", "--format", "mcap", "-o", str(out), "--db", db)
    assert res.exit_code == 0, res.output
    topics, meta = M.read_mcap(out)
    # the fake channels: body x z phi xd, joints tau_cmd, qp qp_iters, mode, other contact.FL
    assert set(topics) == {"/body", "/joints", "/qp", "/mode", "/other", "/transitions", "/predictions"}
    with Store.open(db, create=False) as store:
        _check_trial(topics, meta, store, 1)


def test_several_trials_in_one_file_get_a_topic_prefix_or_one_file_each(db, tmp_path):
    with Store.open(db, create=False) as store:
        M.export_mcap(store, [1, 2], tmp_path / "both.mcap")
        topics, meta = M.read_mcap(tmp_path / "both.mcap")
        for tid in (1, 2):
            _check_trial(topics, meta, store, tid, prefix=f"/trial_{tid}")
        paths = M.export_mcap_per_trial(store, [1, 2], tmp_path)
        assert [p.name for p in paths] == ["trial_1.mcap", "trial_2.mcap"]
        topics, meta = M.read_mcap(paths[1])
        _check_trial(topics, meta, store, 2)


def test_the_cli_exports_several_trials_one_file_each_or_one_prefixed_file(db, tmp_path):
    outdir = tmp_path / "mcaps"  # created by the export
    res = _run("export", "1", "2", "--format", "mcap", "-o", str(outdir), "--db", db)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in outdir.iterdir()) == ["trial_1.mcap", "trial_2.mcap"]
    with Store.open(db, create=False) as store:
        for tid in (1, 2):
            topics, meta = M.read_mcap(outdir / f"trial_{tid}.mcap")
            assert not any(t.startswith("/trial_") for t in topics)
            _check_trial(topics, meta, store, tid)
    # --run: every trial of the run, into an existing directory.
    again = tmp_path / "again"
    again.mkdir()
    res = _run("export", "--run", "1", "--format", "mcap", "-o", str(again), "--db", db)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in again.iterdir()) == ["trial_1.mcap", "trial_2.mcap"]
    # One trial into a directory named with a trailing slash: trial_<id>.mcap inside it.
    res = _run("export", "2", "--format", "mcap", "-o", f"{tmp_path / 'single'}/", "--db", db)
    assert res.exit_code == 0, res.output
    assert [p.name for p in (tmp_path / "single").iterdir()] == ["trial_2.mcap"]
    one = tmp_path / "both.mcap"
    res = _run("export", "1", "2", "--format", "mcap", "--single-file", "-o", str(one), "--db", db)
    assert res.exit_code == 0, res.output
    topics, meta = M.read_mcap(one)
    assert {t.split("/")[1] for t in topics} == {"trial_1", "trial_2"}
    with Store.open(db, create=False) as store:
        for tid in (1, 2):
            _check_trial(topics, meta, store, tid, prefix=f"/trial_{tid}")


def test_several_trials_refuse_what_cannot_hold_them(db, tmp_path):
    a_file = tmp_path / "f.mcap"
    a_file.write_bytes(b"keep")
    cases = [
        (["export", "1", "2", "--format", "mcap"], "give -o DIR"),  # stdout, one file per trial
        (["export", "1", "2", "--format", "mcap", "-o", str(a_file)], "is a file"),
        (["export", "1", "2", "--format", "csv", "-o", str(tmp_path / "x.csv")], "CSV exports one trial"),
        (["export", "1", "--single-file", "-o", str(tmp_path / "x.csv")], "go with --format mcap"),
        (["export", "--format", "mcap", "-o", str(tmp_path / "d")], "name a TRIAL"),
        (["export", "1", "99", "--format", "mcap", "-o", str(tmp_path / "d")], "no trial with id 99"),
        (["export", "--run", "42", "--format", "mcap", "-o", str(tmp_path / "d")], "no run with id 42"),
    ]
    for args, text in cases:
        res = _run(*args, "--db", db)
        assert res.exit_code == 2 and text in res.stderr, (args, res.output)
    # A directory that cannot be made is an output that cannot be written: exit 3, as for CSV.
    res = _run("export", "1", "2", "--format", "mcap", "-o", str(tmp_path / "no" / "d"), "--db", db)
    assert res.exit_code == 3 and "cannot write into" in res.stderr and "does not exist" in res.stderr
    assert a_file.read_bytes() == b"keep"
    assert not (tmp_path / "d").exists() and not (tmp_path / "x.csv").exists()


def test_schemas_are_json_schema_with_units(db, tmp_path):
    from mcap.reader import make_reader

    with Store.open(db, create=False) as store:
        M.export_mcap(store, [1], tmp_path / "o.mcap")
    with open(tmp_path / "o.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {s.name: json.loads(s.data) for s in summary.schemas.values()}
    assert all(s.encoding == "jsonschema" for s in summary.schemas.values())
    assert schemas["pedictl.body"]["properties"]["x"] == {"type": ["number", "null"], "description": "m"}
    assert schemas["pedictl.joints"]["properties"]["tau_cmd"]["properties"]["motor_front_leftL_joint"][
        "description"] == "N*m"
    assert {c.message_encoding for c in summary.channels.values()} == {"json"}


def test_a_bad_trial_leaves_no_file(db, tmp_path):
    out = tmp_path / "x.mcap"
    res = _run("export", "99", "--format", "mcap", "-o", str(out), "--db", db)
    assert res.exit_code == 2 and "no trial with id 99" in res.stderr
    assert not out.exists()


def test_a_real_mount_trial_exports_and_reads_back(tmp_path, tmp_path_factory):
    # ``pedictl run mount-stool-level --trials 1``'s database (the session's, copied).
    db = str(copy_recorded(tmp_path_factory, "mount-stool-level", tmp_path / "m.db"))
    out = tmp_path / "mount.mcap"
    assert _run("export", "1", "--format", "mcap", "-o", str(out), "--db", db).exit_code == 0
    topics, meta = M.read_mcap(out)
    assert {"/body", "/joints", "/toes", "/object", "/qp", "/mode"} <= set(topics)
    with Store.open(db, create=False) as store:
        traj = store.get_trajectory(1)
        _check_trial_real(topics, traj)
        assert [m["dst"] for m in topics["/transitions"]] == [t.dst for t in store.get_trial(1).transitions]
    assert meta["trial"]["case"] == "mount-stool-level"


def _check_trial_real(topics: dict, traj) -> None:
    for c in traj.channels:
        if c.name == "t":
            continue
        msgs = topics[f"/{M.channel_group(c.name)}"]
        got = np.array([_value(m, c.name) for m in msgs], dtype=float)
        want = np.asarray(c.data, dtype=float)
        assert len(got) == len(traj)
        assert np.array_equal(got, want, equal_nan=True), c.name
