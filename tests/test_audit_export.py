"""Exports that would overwrite a database: MCAP refuses them as CSV does (exit 2, no file
changed), whichever way the output is named (one file, --single-file, a directory)."""

from __future__ import annotations

import shutil
from pathlib import Path

from click.testing import CliRunner

from factories import fill_store
from pedictl.cli.main import cli
from pedictl.store.writer import Store


def _db(path: Path) -> Path:
    with Store.open(path) as s:
        fill_store(s, n_ticks=30)
    return path


def _export(*args: str):
    return CliRunner().invoke(cli, ["export", *args], catch_exceptions=False)


def test_mcap_single_file_refuses_another_pedictl_database(tmp_path: Path) -> None:
    db = _db(tmp_path / "r.db")
    lab = _db(tmp_path / "lab.db")
    before = lab.read_bytes()
    for extra in (["--single-file"], [], ["2", "--single-file"]):
        res = _export("1", *extra, "--format", "mcap", "-o", str(lab), "--db", str(db))
        assert res.exit_code == 2, res.output
        assert "SQLite database" in res.stderr and "refusing to overwrite" in res.stderr
        assert "wrote" not in res.stderr
    assert lab.read_bytes() == before
    with Store.open(lab, create=False) as s:
        assert len(s.list_trials()) == 10


def test_mcap_refuses_the_database_being_read(tmp_path: Path) -> None:
    db = _db(tmp_path / "r.db")
    before = db.read_bytes()
    res = _export("1", "--format", "mcap", "-o", str(db), "--db", str(db))
    assert res.exit_code == 2 and "database being read" in res.stderr
    assert db.read_bytes() == before


def test_mcap_into_a_directory_refuses_a_database_named_trial_n(tmp_path: Path) -> None:
    db = _db(tmp_path / "r.db")
    out = tmp_path / "out"
    out.mkdir()
    shutil.copy(db, out / "trial_1.mcap")
    before = (out / "trial_1.mcap").read_bytes()
    for args in (["1"], ["2", "1"]):
        res = _export(*args, "--format", "mcap", "-o", f"{out}/", "--db", str(db))
        assert res.exit_code == 2, res.output
        assert "trial_1.mcap" in res.stderr and "refusing to overwrite" in res.stderr
        assert sorted(p.name for p in out.iterdir()) == ["trial_1.mcap"]  # trial_2 not written either
    assert (out / "trial_1.mcap").read_bytes() == before


def test_mcap_still_overwrites_an_older_mcap(tmp_path: Path) -> None:
    db = _db(tmp_path / "r.db")
    out = tmp_path / "t.mcap"
    out.write_bytes(b"old")
    res = _export("1", "--format", "mcap", "-o", str(out), "--db", str(db))
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[:5] == b"\x89MCAP"
