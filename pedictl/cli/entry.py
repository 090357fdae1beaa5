"""The console entry point (``pedictl``, ``python -m pedictl``): interrupting signals are
caught before anything heavy is imported.

Importing the CLI (click, rich, the commands) takes 0.1 to 0.3 s. A SIGINT, SIGTERM or SIGHUP
in that time used to find Python's defaults: a KeyboardInterrupt traceback, or death by the
signal (exit 143, 129). :func:`main` installs a minimal handler first, with the standard
library's ``signal`` only, so such a signal exits 130 with one line like any later one;
:func:`pedictl.cli.main.main` then installs the full handlers
(:mod:`pedictl.execution.signals`). Importing this module installs nothing: only calling
:func:`main` does, so ``import pedictl`` from Python leaves the caller's handlers alone.

While the CLI is imported a signal is only recorded, and acted on once the imports are done:
a KeyboardInterrupt raised inside a third-party module's import can be swallowed by its
``except`` clauses (the signal then lost: the command ran to the end) or leave it half
imported.

What no Python program can cover is the interpreter's own start (tens of ms before the first
line of this module runs): a signal then gets the operating system's default.
"""

from __future__ import annotations

import signal
import sys

EXIT_INTERRUPTED = 130

_caught: list[int] = []  # the first early signal; later ones are ignored
_importing: list[bool] = [False]  # the CLI is being imported: record, do not raise


def _signals() -> list[int]:
    return [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])


def _early(signum: int, _frame: object) -> None:
    """The first signal: recorded while the CLI is imported, else KeyboardInterrupt; the rest
    are ignored (a burst must not cut the line that reports the first)."""
    if _caught:
        return
    _caught.append(signum)
    if not _importing[0]:
        raise KeyboardInterrupt(signal.Signals(signum).name)


def _interrupted() -> None:
    for s in _signals():
        try:
            signal.signal(s, signal.SIG_IGN)
        except (OSError, ValueError):
            pass
    try:
        sys.stderr.write("interrupted\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    sys.exit(EXIT_INTERRUPTED)


def main() -> None:
    """``pedictl``: the signal handlers, then the CLI (:func:`pedictl.cli.main.main`)."""
    _importing[0] = True
    for s in _signals():
        signal.signal(s, _early)
    try:
        try:
            from pedictl.cli.main import main as cli_main
        finally:
            _importing[0] = False  # from here the next signal raises at once
        if _caught:
            raise KeyboardInterrupt(signal.Signals(_caught[0]).name)  # one came while importing
        cli_main()  # replaces _early with pedictl.execution.signals' handlers first thing
    except KeyboardInterrupt:  # a signal before the CLI's own handlers were in place
        _interrupted()
