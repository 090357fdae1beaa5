"""An output into a directory that does not exist is an output that cannot be written: exit 3
and "cannot write ...", the same for CSV, MCAP, plot, render, report -o and compare --plot
(plot, render and MCAP exited 2 where CSV exited 3)."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from factories import fill_store
from pedictl.cli.main import cli
from pedictl.store.writer import Store


@pytest.fixture
def db(tmp_path: Path) -> str:
    path = tmp_path / "r.db"
    with Store.open(path) as s:
        fill_store(s, n_ticks=50)
    return str(path)


@pytest.mark.parametrize("args", [
    ["export", "1", "-o", "{d}/t.csv"],
    ["export", "1", "--format", "mcap", "-o", "{d}/t.mcap"],
    ["export", "1", "2", "--format", "mcap", "-o", "{d}/per-trial"],
    ["plot", "hop-level", "-o", "{d}/fig.png"],
    ["render", "1", "-o", "{d}/strip.png"],
    ["report", "--format", "md", "-o", "{d}/report.md"],
    ["compare", "--case", "hop-level", "--a", "backend=pybullet", "--b", "backend=hardware",
     "--plot", "{d}/overlay.png"],
])
def test_an_output_into_a_missing_directory_exits_3(tmp_path: Path, db: str, args: list[str]) -> None:
    missing = tmp_path / "no" / "such"
    res = CliRunner().invoke(cli, [a.format(d=missing) for a in args] + ["--db", db])
    assert res.exit_code == 3, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in res.output, res.stderr
    assert lines[0].startswith("Error: cannot write") and str(missing) in lines[0], lines[0]
    assert not (tmp_path / "no").exists()
