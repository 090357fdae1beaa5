"""kill -9 of the coordinator of a ``--jobs 2`` run: its pool workers notice that their parent
is gone and exit (and with them the multiprocessing resource tracker, whose pipe they held),
instead of running on, ~100 MB each, until their trial ends."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent

pytestmark = pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc to find the workers")

_FAKES = textwrap.dedent("""
    import os, sys, time
    from pathlib import Path
    sys.path.insert(0, {tests!r})
    from fakes import FakeBackend, PushBehavior
    from pedictl.execution import backends, catalog

    class Endless(FakeBackend):
        # A trial that outlives the test: only the worker's exit ends it.
        def reset(self, scene):
            Path({marks!r}, str(os.getpid())).write_text("trial")
            return super().reset(scene)
        def step(self):
            time.sleep(0.05)
            super().step()
        def engine_info(self):
            return {{"backend": "fake"}}

    def register():
        backends.BACKENDS["fake"] = lambda **kw: Endless()
        catalog.CASES["push"] = catalog.Case(
            "push", "fake push", lambda overrides=None: PushBehavior(**(overrides or {{}})),
            {{"goal_m": 1e9, "force": 0.0}})
""")

_MAIN = textwrap.dedent("""
    import sys
    sys.path.insert(0, {here!r})
    if __name__ == "__main__":
        import orphan_fakes
        from pedictl.execution import executors
        orphan_fakes.register()
        executors.WORKER_SETUP.append("orphan_fakes:register")
        import pedictl.cli.main as cli_mod
        sys.argv = ["pedictl", "run", "push", "--backend", "fake", "--trials", "4", "--jobs", "2",
                    "--max-time", "300", "--seed", "1", "--db", sys.argv[1]]
        cli_mod.main()
""")


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_workers_and_resource_tracker_exit_when_the_coordinator_is_killed(tmp_path: Path) -> None:
    marks = tmp_path / "marks"
    marks.mkdir()
    (tmp_path / "orphan_fakes.py").write_text(_FAKES.format(tests=str(TESTS), marks=str(marks)))
    script = tmp_path / "coordinator.py"
    script.write_text(_MAIN.format(here=str(tmp_path)))
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path / "t.db")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    children: list[int] = []
    try:
        deadline = time.monotonic() + 90
        while len(list(marks.iterdir())) < 2:  # both workers are in a trial
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.05)
        children = _children(proc.pid)
        workers = {int(p.name) for p in marks.iterdir()}
        assert workers <= set(children) and len(children) >= 3  # two workers, the resource tracker
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 30
        while any(_alive(c) for c in children) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert [c for c in children if _alive(c)] == []
    finally:
        for c in children:
            if _alive(c):
                os.kill(c, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
