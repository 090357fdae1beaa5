"""``pedictl bench --campaign`` with a bad file: one line, exit 2, no scratch files left behind
(not a CalledProcessError traceback with the scratch directory left in the temp dir)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest
from click.testing import CliRunner

from pedictl.cli.main import cli


@pytest.mark.parametrize("text, needle", [
    ("name = \n", "bad.toml"),  # not TOML: refused before any child runs
    ('trials = 1\n[[cells]]\ncase = "no-such-case"\n', "no-such-case"),  # refused by the child run
])
def test_a_bad_campaign_file_is_one_line_exit_2_and_leaves_nothing(tmp_path: Path, monkeypatch,
                                                                   text, needle) -> None:
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    res = CliRunner().invoke(cli, ["bench", "--campaign", str(bad), "--cell-trials", "1"])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], res.output
    assert "Traceback" not in res.output and isinstance(res.exception, SystemExit)
    assert list(scratch.iterdir()) == []
    assert tempfile.tempdir == str(scratch)  # restored
