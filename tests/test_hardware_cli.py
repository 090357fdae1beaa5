"""Layer 4: ``pedictl run --backend hardware`` against an emulator subprocess, checked through
the store; ``pedictl emulate-robot`` and ``run``'s hardware options on bad input."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from pedictl.cli.main import cli
from pedictl.execution import backends
from pedictl.records import RunStatus
from pedictl.store.writer import Store

from hw_helpers import EmulatorProcess


def _run(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_a_hop_runs_on_the_emulated_robot_and_records_the_link(tmp_path, clock):
    """In lockstep the run is judged on every tick; in real time (CI's path) only what holds on
    a busy machine is asserted: the run completes and records the link, whatever the outcome."""
    emu = EmulatorProcess(*(["--lockstep"] if clock == "lockstep" else []))
    try:
        db = tmp_path / "t.db"
        # In real time the trial's ticks take wall-clock time: 0.5 s of the hop records the link
        # as well as the whole hop would (its outcome is not asserted there).
        short = ["--max-time", "0.5"] if clock == "realtime" else []
        res = _run("run", "hop-level", "--trials", "1", "--backend", "hardware", "--robot", emu.url, "--yes",
                   "--db", str(db), "--json", *short)
        assert res.exit_code == 0, res.output
        with Store.open(db, create=False) as store:
            run = store.list_runs()[0]
            assert run.backend == "hardware" and f"--robot {emu.url} --yes" in run.command
            t = store.list_trials(run_id=run.id)[0]
            eng = store.get_trial(t.id).params["engine"]
            assert eng["backend"] == "hardware" and eng["emulator"] and eng["truth_missing"] == []
            assert eng["lockstep"] is (clock == "lockstep") and eng["robot_meta"]["realtime"] is (clock == "realtime")
            assert eng["link"]["link_state_rx"] > 0 and eng["link"]["link_bad_crc"] == 0
            assert "contact_link_bits" in eng and eng["robot_meta"]["faults"]["loss"] == 0.0
            if clock == "realtime":
                return
            assert json.loads(res.stdout)["counts"]["error"] == 0
            assert t.outcome in ("success", "failure")  # judged, not an error
            # A STATE for every tick (and the arming handshake's), none lost or held: each of the
            # trial's ticks ran on fresh data.
            assert eng["link"]["link_state_rx"] == eng["link"]["link_ticks"] + 1 > 1000
            assert eng["link"]["link_held_ticks"] == eng["link"]["link_state_lost"] == 0
            traj = store.get_trajectory(t.id)
            assert traj.get("toe_ground.FL").any()  # contact truth came over the mocap stream
    finally:
        emu.close()


def test_a_lockstep_hop_is_repeatable_tick_for_tick(tmp_path):
    """In lockstep the robot's time follows the host's commands: the same seed gives the same
    trial, down to the link counts and the last sample of the trajectory."""
    emu = EmulatorProcess("--lockstep", "--loss", "0.01")
    try:
        out = []
        for k in range(2):
            db = tmp_path / f"t{k}.db"
            res = _run("run", "hop-level", "--trials", "1", "--seed", "7", "--backend", "hardware", "--robot", emu.url,
                       "--yes", "--db", str(db), "--json")
            assert res.exit_code == 0, res.output
            with Store.open(db, create=False) as store:
                t = store.list_trials(run_id=store.list_runs()[0].id)[0]
                eng = store.get_trial(t.id).params["engine"]
                assert eng["lockstep"] and eng["robot_meta"]["lockstep"]
                link = {k: v for k, v in eng["link"].items() if k.startswith(("link_state", "link_held", "link_ticks",
                                                                              "robot_cmd", "link_echo"))}
                traj = store.get_trajectory(t.id)
                out.append((t.outcome, t.reason, link, float(traj.get("q.front_leftL")[-1]), float(traj.get("x")[-1])))
        assert out[0][2]["link_state_lost"] > 0  # the loss was real
        assert out[0] == out[1]
    finally:
        emu.close()


def test_a_link_cut_ends_each_trial_as_error_and_the_run_goes_on(tmp_path):
    # An outage 0.3 s (300 ticks) after every ARM, longer than the host's 50-tick timeout.
    emu = EmulatorProcess("--lockstep", "--burst", "0.3:400")
    try:
        db = tmp_path / "t.db"
        res = _run("run", "hop-level", "--trials", "2", "--backend", "hardware", "--robot", emu.url, "--yes",
                   "--db", str(db), "--json")
        assert res.exit_code == 0, res.output
        assert json.loads(res.stdout)["counts"]["error"] == 2
        with Store.open(db, create=False) as store:
            run = store.list_runs()[0]
            assert run.status == RunStatus.COMPLETED.value
            trials = store.list_trials(run_id=run.id)
            assert [t.outcome for t in trials] == ["error", "error"]
            assert all("link timeout: no valid state packet for 51 robot ticks" in t.reason for t in trials)
            assert store.get_trajectory(trials[0].id) is not None  # the ticks before the cut are kept
        st = emu.monitor()
        assert any(e[1] == "damp" and "watchdog" in e[2] for e in st["events"])
    finally:
        emu.close()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--robot", "udp://127.0.0.1:1", "--yes"], "only with --backend hardware"),
        (["--backend", "hardware", "--yes"], "--robot"),
        (["--backend", "hardware", "--robot", "tcp://robot:1", "--yes"], "udp://HOST:PORT"),
        (["--backend", "hardware", "--robot", "udp://127.0.0.1:1"], "--yes"),  # no terminal to confirm on
        (["--backend", "hardware", "--robot", "udp://127.0.0.1:1", "--yes", "--gui"], "--gui"),
    ],
)
def test_hardware_options_bad_usage_exits_2(tmp_path, args, needle):
    res = _run("run", "hop-level", *args, "--db", str(tmp_path / "t.db"))
    assert res.exit_code == 2 and needle in res.output, res.output


def test_no_robot_answering_is_a_backend_error_exit_3(tmp_path, monkeypatch):
    # The real backend, waiting 0.3 s for an answer instead of 2 s (what a test waits is idle time).
    real = backends.BACKENDS["hardware"]
    monkeypatch.setitem(backends.BACKENDS, "hardware", lambda **kw: real(**{"connect_timeout_s": 0.3, **kw}))
    res = _run("run", "hop-level", "--backend", "hardware", "--robot", "udp://127.0.0.1:9", "--yes",
               "--db", str(tmp_path / "t.db"))
    assert res.exit_code == 3 and "no answer from udp://127.0.0.1:9" in res.output


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--loss", "1.5"], "--loss"),
        (["--burst", "soon"], "START_S:DURATION_MS"),
        (["--burst", "1:0"], "DURATION_MS > 0"),
        (["--motor-strength", "0"], "--motor-strength"),
        (["--watchdog-ms", "300"], "--off-after-ms"),
    ],
)
def test_emulate_robot_bad_options_exit_2(args, needle):
    res = _run("emulate-robot", "--port", "0", *args)
    assert res.exit_code == 2 and needle in res.output, res.output
