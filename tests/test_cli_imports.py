"""What the CLI imports before a command runs: ``--help`` and the read commands must not pay
for matplotlib, SQLAlchemy, numpy or the controllers (issue 11: 1.8 s for --help). Module
sets, not wall times, are asserted; timings are in benchmarks/bench_report.py."""

from __future__ import annotations

import json
import subprocess
import sys

from pedictl.cli import plot as cli_plot
from pedictl.cli import read as cli_read
from pedictl.analysis import plot
from pedictl import records

HEAVY = ("matplotlib", "sqlalchemy", "alembic", "numpy", "pybullet", "controllers", "piqp")


def _modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys, json\n"
                          "print(json.dumps(sorted(sys.modules)))"],
                         capture_output=True, text=True, timeout=120, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_help_imports_nothing_heavy() -> None:
    mods = _modules_after(
        "import sys\nfrom pedictl.cli.main import cli\n"
        "try:\n    cli.main(['--help'], standalone_mode=False)\nexcept SystemExit:\n    pass\n"
        "for name in ('run', 'report', 'plot', 'export', 'render'):\n"
        "    try:\n        cli.main([name, '--help'], standalone_mode=False)\n"
        "    except SystemExit:\n        pass\n")
    loaded = sorted(m for m in mods if m.split(".")[0] in HEAVY)
    assert loaded == [], loaded


def test_read_commands_on_a_file_import_no_sqlalchemy_matplotlib_or_alembic(tmp_path) -> None:
    from factories import fill_store
    from pedictl.store.writer import Store

    db = tmp_path / "t.db"
    with Store.open(db) as s:
        ids = fill_store(s, n_ticks=20)
    tid = next(iter(ids["trial_ids"].values()))[0]
    commands = [["report"], ["report", "--json"], ["runs"], ["trials", "--limit", "5"], ["show", str(tid)],
                ["export", str(tid), "-o", str(tmp_path / "t.csv")]]
    mods = _modules_after(
        "from pedictl.cli.main import cli\n"
        f"for args in {[c + ['--db', str(db)] for c in commands]!r}:\n"
        "    try:\n        cli.main(args, standalone_mode=False)\n    except SystemExit:\n        pass\n")
    assert (tmp_path / "t.csv").stat().st_size > 0  # the commands did run
    # The stdlib's sqlite3 reads a file (pedictl.store.reader); SQLAlchemy's import alone is ~0.2 s.
    loaded = sorted(m for m in mods if m.split(".")[0] in ("sqlalchemy", "matplotlib", "alembic", "pybullet", "piqp"))
    assert loaded == [], loaded


def test_constants_spelled_twice_agree() -> None:
    assert cli_read.OUTCOMES == tuple(o.value for o in records.Outcome)
    assert cli_plot.plot_lib.FORMATS == plot.FORMATS
    assert cli_plot.plot_lib.DEFAULT_WINDOW_S == plot.DEFAULT_WINDOW_S
    assert cli_plot.plot_lib.FIGURES == plot.FIGURES
