"""A campaign file on the hardware backend: its options come from --robot/--yes. It runs
against the emulator; without --robot, or mixed with another backend, it is refused in one
line (exit 2) instead of ending in ``TypeError: ... unexpected keyword argument 'gui'``."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from hw_helpers import EmulatorProcess
from pedictl.cli.main import cli
from pedictl.store.writer import Store


def _run(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def _campaign(tmp_path: Path, backends: str, head: str = "") -> Path:
    f = tmp_path / "hw.toml"
    f.write_text(f'name = "hw"\nseed = 3\ntrials = 1\n{head}[[cells]]\ncase = "hop-level"\nbackends = {backends}\n')
    return f


def test_a_hardware_campaign_runs_with_robot_and_yes(tmp_path: Path) -> None:
    # 0.3 s of the hop (its crouch on the link) shows the options reached the backend; the
    # outcome is not what is tested here.
    f = _campaign(tmp_path, '["hardware"]', "max_time_s = 0.3\n")
    emu = EmulatorProcess("--lockstep")
    try:
        db = tmp_path / "t.db"
        res = _run("run", "--campaign", str(f), "--robot", emu.url, "--yes", "--db", str(db))
        assert res.exit_code == 0, res.output
        with Store.open(db, create=False) as s:
            run = s.list_runs()[0]
            assert run.backend == "hardware" and f"--robot {emu.url} --yes" in run.command
            (t,) = s.list_trials(run_id=run.id)
            assert s.get_trial(t.id).params["engine"]["backend"] == "hardware"
    finally:
        emu.close()


@pytest.mark.parametrize("backends, args, needle", [
    ('["hardware"]', ["--yes"], "runs on the hardware backend: give --robot udp://HOST:PORT"),
    ('["hardware", "pybullet"]', ["--robot", "udp://127.0.0.1:9", "--yes"],
     "the hardware backend cannot share a campaign with pybullet"),
    ('["pybullet"]', ["--robot", "udp://127.0.0.1:9", "--yes"], "only with --backend hardware"),
])
def test_a_hardware_campaign_without_its_options_exits_2(tmp_path: Path, backends, args, needle) -> None:
    f = _campaign(tmp_path, backends)
    res = _run("run", "--campaign", str(f), *args, "--db", str(tmp_path / "t.db"))
    assert res.exit_code == 2, res.output
    assert needle in res.output and "Traceback" not in res.output
    assert not (tmp_path / "t.db").exists()
