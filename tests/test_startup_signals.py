"""Signals while ``pedictl`` starts: a SIGINT, SIGTERM or SIGHUP while the CLI is still being
imported (click, rich, the commands: 0.1 to 0.3 s) exits 130 with the one line "interrupted",
never 143/129 nor a KeyboardInterrupt traceback, and creates nothing. The entry point
(pedictl.cli.entry) installs its handler before those imports; importing pedictl from Python
installs none.

The moment is found from the child itself, not from a wall-clock delay: with
PYTHONPROFILEIMPORTTIME its imports are reported on stderr as they finish, so the signal is
sent when the first heavy module (click) has been imported; and /proc/PID/status shows when
a handler for SIGTERM is in place (Linux only).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SIGNALS = [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])


def _entry_points() -> list[list[str]]:
    """``python -m pedictl`` and, where installed beside this interpreter, the console script."""
    out = [[sys.executable, "-m", "pedictl"]]
    script = Path(sys.executable).parent / "pedictl"
    if script.exists():
        out.append([sys.executable, str(script)])
    return out


ENTRY_IDS = ["python -m pedictl", "console script"][: len(_entry_points())]


def _args(db: Path) -> list[str]:
    return ["run", "hop-level", "--trials", "1", "--seed", "1", "--db", str(db)]


def _finish(proc: subprocess.Popen, db: Path) -> None:
    _, err = proc.communicate(timeout=120)
    # pybullet's own banner (printed by its C module when imported, in every run) is not ours:
    # a signal during that import is now delivered once the import is done, after the banner.
    lines = [ln for ln in err.splitlines()
             if ln.strip() and not ln.startswith(("import time:", "pybullet build time:"))]
    assert proc.returncode == 130, (proc.returncode, err[-2000:])
    assert "Traceback" not in err, err[-2000:]
    assert lines == ["interrupted"], lines
    assert not db.exists() and list(db.parent.iterdir()) == [], list(db.parent.iterdir())


@pytest.mark.parametrize("entry", _entry_points(), ids=ENTRY_IDS)
@pytest.mark.parametrize("sig", SIGNALS, ids=[s.name for s in SIGNALS])
def test_a_signal_while_the_cli_is_imported_exits_130(tmp_path: Path, sig: int, entry: list[str]) -> None:
    out = tmp_path / "out"
    out.mkdir()
    db = out / "t.db"
    env = {**os.environ, "PYTHONPROFILEIMPORTTIME": "1"}
    proc = subprocess.Popen(entry + _args(db), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    assert proc.stderr is not None
    seen = []
    for line in proc.stderr:  # "import time: self | cumulative | <indent>module"
        name = line.rsplit("|", 1)[-1].strip()
        seen.append(name)
        if name.split(".")[0] == "click":  # the heavy imports have begun, the CLI's handlers are not in place
            break
    else:
        pytest.fail(f"click was never imported: {seen[-5:]}")
    assert "pedictl.cli.main" not in seen  # still importing it
    proc.send_signal(sig)
    _finish(proc, db)


def _catches(pid: int, sig: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next((ln.split()[1] for ln in status.splitlines() if ln.startswith("SigCgt:")), "0")
    return bool(int(caught, 16) >> (sig - 1) & 1)


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("delay_s", [0.0, 0.01, 0.03, 0.08, 0.15, 0.25])
@pytest.mark.parametrize("sig", SIGNALS, ids=[s.name for s in SIGNALS])
def test_a_signal_right_after_the_handler_is_in_place_exits_130(tmp_path: Path, sig: int, delay_s: float) -> None:
    """From the entry point's first line on, at a few small delays (the early handler, its
    hand-over to the CLI's handlers, the CLI's own), the answer is the same. (A
    KeyboardInterrupt raised inside a third-party import was once swallowed there: the signal
    was lost and the run went on to record its trial, exit 0.)"""
    out = tmp_path / "out"
    out.mkdir()
    db = out / "t.db"
    proc = subprocess.Popen(_entry_points()[0] + _args(db), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 60
    while not _catches(proc.pid, signal.SIGTERM):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the handler never appeared"
        time.sleep(0.001)
    time.sleep(delay_s)
    proc.send_signal(sig)
    _finish(proc, db)


def test_importing_pedictl_installs_no_handler() -> None:
    """The handlers before and after the imports are the same (whatever they are: one the
    test process ignores is ignored in its child too)."""
    code = ("import signal\n"
            "sigs = [s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, 'SIGHUP', None)) if s]\n"
            "before = [signal.getsignal(s) for s in sigs]\n"
            "import pedictl, pedictl.cli.entry, pedictl.cli.main, pedictl.execution.signals\n"
            "print([signal.getsignal(s) is h for s, h in zip(sigs, before)])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert "False" not in out.stdout and "True" in out.stdout, out.stdout


def test_a_signal_inside_an_import_is_delivered_once_the_import_is_done(tmp_path: Path) -> None:
    """A KeyboardInterrupt raised inside a module's import can leave a C extension half
    initialised or be swallowed there: the handler waits for the import to end, then raises."""
    mod = tmp_path / "slow_import_mod.py"
    mod.write_text("import os, signal, time\n"
                   "os.kill(os.getpid(), signal.SIGTERM)\n"
                   "t0 = time.monotonic()\n"
                   "while time.monotonic() - t0 < 0.05:\n"
                   "    pass\n"
                   "DONE = True\n")
    code = ("import sys\n"
            f"sys.path.insert(0, {str(tmp_path)!r})\n"
            "from pedictl.execution import signals\n"
            "signals.install()\n"
            "try:\n"
            "    import slow_import_mod\n"
            "    while True:\n"
            "        pass\n"
            "except KeyboardInterrupt as exc:\n"
            "    print('interrupted after the import:', slow_import_mod.DONE, exc)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "interrupted after the import: True SIGTERM"
