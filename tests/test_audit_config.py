"""The configuration hash holds what determines a trial, not where it came from: a robot's
session id, the object file's path, the imported file are recorded but not hashed."""

from __future__ import annotations

import itertools
import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

import campaign_fakes
from pedictl.execution import backends, catalog
from pedictl.execution import campaign as camp
from pedictl.cli.main import cli
from pedictl.records import RunStatus
from pedictl.store.writer import Store

REPO = Path(__file__).resolve().parents[1]
WIDE_STOOL = REPO / "examples" / "objects" / "wide_stool.toml"
_sessions = itertools.count(0x1000)


class SessionBackend(campaign_fakes.InfoBackend):
    """A fake robot: every connection has its own session id, address and link figures."""

    def __init__(self) -> None:
        super().__init__()
        self.session = next(_sessions)

    def engine_info(self) -> dict:
        return {"backend": "fake", "session": f"{self.session:08x}", "robot": f"udp://127.0.0.1:{self.session}",
                "lifecycle": "armed", "link": {"loss": 0.001 * (self.session % 7)}, "control_hz": 1000}


@pytest.fixture
def fake_world(monkeypatch):
    for name, case in campaign_fakes.CASES.items():
        monkeypatch.setitem(catalog.CASES, name, case)
    monkeypatch.setitem(backends.BACKENDS, "fake", lambda **kw: SessionBackend())
    camp.close_worker_backends()  # a new world per run, as a new robot connection would be
    yield
    camp.close_worker_backends()


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def groups(db: Path) -> list[dict]:
    return json.loads(invoke("report", "--json", "--db", str(db)).stdout)["groups"]


def run(db: Path, *args: str) -> None:
    camp.close_worker_backends()
    res = invoke("run", "--backend", "fake", "--db", str(db), *args)
    assert res.exit_code == 0, res.output


def test_two_sessions_of_one_robot_are_one_configuration(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    run(db, "push", "--trials", "2", "--seed", "1")
    run(db, "push", "--trials", "2", "--seed", "2")
    (g,) = groups(db)
    assert g["n"] == 4
    with Store.open(db, create=False) as s:
        runs = s.list_runs()
        sessions = {r.config["backend"]["session"] for r in runs}
        details = [s.get_trial(t.id) for t in s.list_trials()]
    assert len(sessions) == 2  # still recorded
    assert len({d.params["engine"]["session"] for d in details}) == 2


def test_a_run_on_a_new_session_resumes(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    run(db, "push", "--trials", "2", "--seed", "1")
    with Store.open(db) as s:
        s.end_run(1, RunStatus.INTERRUPTED, 1.0)
    camp.close_worker_backends()
    res = invoke("run", "--resume", "1", "--db", str(db))
    assert res.exit_code == 0, res.output
    assert "no longer hashes the same" not in res.stderr and "nothing to resume" in res.stderr


def test_one_object_file_at_two_paths_is_one_configuration(tmp_path: Path, fake_world) -> None:
    db = tmp_path / "t.db"
    a, b = tmp_path / "a" / "stool.toml", tmp_path / "b" / "my_stool.toml"
    for p in (a, b):
        p.parent.mkdir()
        shutil.copy(WIDE_STOOL, p)
    run(db, "push-object", "--trials", "1", "--seed", "1", "--set", f"object={a}")
    run(db, "push-object", "--trials", "1", "--seed", "2", "--set", f"object={b}")
    (g,) = groups(db)
    assert g["n"] == 2
    with Store.open(db, create=False) as s:
        assert {r.config["cells"][0]["object"]["source"] for r in s.list_runs()} == {str(a), str(b)}
    b.write_text(b.read_text().replace("radius_m = 0.22", "radius_m = 0.25"))  # another object
    run(db, "push-object", "--trials", "1", "--seed", "3", "--set", f"object={b}")
    assert sorted(g["n"] for g in groups(db)) == [1, 2]


def _lab_csv(path: Path, z: str) -> str:
    rows = [["0.000", "0.0", z, "1", "CROUCH", ""], ["0.001", "0.0", z, "1", "CROUCH", ""],
            ["0.002", "0.0", z, "1", "DSG", "settled"], ["0.003", "0.0", z, "1", "DSG", ""]]
    path.write_text("t [s],x [m],z [m],toe_ground.FL,mode,guard\n" + "\n".join(",".join(r) for r in rows) + "\n")
    return str(path)


def test_two_lab_files_of_one_case_are_one_row_and_a_reimport_a_duplicate(tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    one, two = _lab_csv(tmp_path / "monday.csv", "0.12"), _lab_csv(tmp_path / "tuesday.csv", "0.13")
    for f in (one, two, one):
        res = invoke("import", f, "--case", "hop-level", "--db", str(db))
        assert res.exit_code == 0, res.output
    rep = json.loads(invoke("report", "--json", "--db", str(db)).stdout)
    (g,) = rep["groups"]
    assert g["n"] + g["errors"] == 2 and g["duplicates"] == 1  # monday imported twice
    with Store.open(db, create=False) as s:
        assert [r.config["imported_from"] for r in s.list_runs()] == ["monday.csv", "tuesday.csv", "monday.csv"]
