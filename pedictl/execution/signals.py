"""Interrupting signals: SIGINT (Ctrl-C), SIGTERM (``kill``, a cluster's job stop) and SIGHUP
(a closed terminal) all end a command like Ctrl-C, as one KeyboardInterrupt in the main thread.

One interruption is enough: once the first signal has raised KeyboardInterrupt, later ones are
ignored, so a second Ctrl-C 10 ms after the first cannot cut the clean-up that records what
the first one kept (the run marked interrupted, the pool stopped) nor print a second traceback
from wherever it lands. A block that must not be cut at all (a trial's commit) is
:func:`shielded`: a signal arriving inside it is deferred to its end.

Standard library only: the CLI's entry point installs the handler before importing anything
heavy, so a signal while opening the database or building the world exits 130 too.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

_deferred: list[int] = []  # signals received while a block was shielded
_shield_depth = 0
_interrupted = False  # a KeyboardInterrupt was raised for a signal: later signals are ignored


def interrupting_signals() -> list[signal.Signals]:
    """The signals that interrupt a command on this platform."""
    return [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])


def _interrupt(signum: int) -> None:
    global _interrupted
    _interrupted = True
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _importing(frame: Any) -> bool:
    """Whether ``frame`` runs inside an import (a module's body under importlib): a
    KeyboardInterrupt raised there can leave a C extension half initialised ("ImportError:
    initialization failed") or be swallowed by the module's own ``except`` clauses."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


#: How often a signal that arrived inside an import is tried again [s].
RETRY_S = 0.005
_pending: list[int] = []  # a signal that arrived inside an import, waiting for it to end
_alarm_before: list[Any] = []


def _retry(_signum: int, frame: Any) -> None:
    """SIGALRM while a signal waits for an import to end: deliver it once the import is done."""
    if _importing(frame):
        signal.setitimer(signal.ITIMER_REAL, RETRY_S)
        return
    signal.signal(signal.SIGALRM, _alarm_before.pop() if _alarm_before else signal.SIG_DFL)
    signum = _pending.pop()
    on_signal(signum, frame)


def on_signal(signum: int, frame: Any) -> None:
    """The handler: raise KeyboardInterrupt once; defer inside :func:`shielded` and inside an
    import (tried again every 5 ms until it is done); then ignore."""
    if _interrupted or _pending:
        return  # the first interruption is being handled: let its clean-up finish
    if _shield_depth > 0:
        _deferred.append(signum)
        return
    if frame is not None and hasattr(signal, "setitimer") and _importing(frame):
        _pending.append(signum)
        _alarm_before.append(signal.signal(signal.SIGALRM, _retry))
        signal.setitimer(signal.ITIMER_REAL, RETRY_S)
        return
    _interrupt(signum)


def rearm() -> None:
    """Forget an earlier interruption (a library caller that goes on after one, or a new run
    in the same process): the next signal interrupts again."""
    global _interrupted
    _interrupted = False
    _deferred.clear()
    _pending.clear()


def install() -> None:
    """Make every interrupting signal raise KeyboardInterrupt for the rest of the process
    (the CLI's entry point). No-op outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        return
    rearm()
    for s in interrupting_signals():
        signal.signal(s, on_signal)


def ignore_all() -> None:
    """Ignore every interrupting signal from now on (a process on its way out after one)."""
    if threading.current_thread() is not threading.main_thread():
        return
    for s in interrupting_signals():
        with contextlib.suppress(OSError, ValueError):
            signal.signal(s, signal.SIG_IGN)


@contextlib.contextmanager
def interrupt_signals() -> Iterator[None]:
    """Inside the block, SIGINT, SIGTERM and SIGHUP all end the work like Ctrl-C, so ``kill``,
    a closed terminal or a cluster's job stop mark a run ``interrupted`` instead of leaving it
    ``running``; the previous handlers come back after it. No-op outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, on_signal) for s in interrupting_signals()}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextlib.contextmanager
def shielded() -> Iterator[None]:
    """Defer interrupting signals until the block ends (a commit, the run's end): a second
    Ctrl-C must not cut the transaction that records what the first one kept."""
    global _shield_depth
    _shield_depth += 1
    try:
        yield
    finally:
        _shield_depth -= 1
        if _shield_depth == 0 and _deferred and not _interrupted:
            signum = _deferred[0]
            _deferred.clear()
            _interrupt(signum)
