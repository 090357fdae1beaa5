"""The console entry point (``pedictl``, ``python -m pedictl``): interrupting signals are
caught before anything heavy is imported.

Importing the CLI (click, rich, the commands) takes 0.1 to 0.3 s. A SIGINT, SIGTERM or SIGHUP
in that time used to find Python's defaults: a KeyboardInterrupt traceback, or death by the
signal (exit 143, 129). :func:`main` installs a minimal handler first, with the standard
library's ``signal`` only, so such a signal exits 130 with one line like any later one;
:func:`pedictl.cli.main.main` then installs the full handlers
(:mod:`pedictl.execution.signals`). Importing this module installs nothing: only calling
:func:`main` does, so ``import pedictl`` from Python leaves the caller's handlers alone.

What no Python program can cover is the interpreter's own start (tens of ms before the first
line of this module runs): a signal then gets the operating system's default.
"""

from __future__ import annotations

import signal
import sys

EXIT_INTERRUPTED = 130

_caught: list[int] = []  # the first early signal; later ones are ignored


def _signals() -> list[int]:
    return [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])


def _early(signum: int, _frame: object) -> None:
    """Raise KeyboardInterrupt for the first signal while the CLI is imported; ignore the rest
    (a burst must not cut the line that reports the first)."""
    if _caught:
        return
    _caught.append(signum)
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
    for s in _signals():
        signal.signal(s, _early)
    try:
        from pedictl.cli.main import main as cli_main

        cli_main()  # replaces _early with pedictl.execution.signals' handlers first thing
    except KeyboardInterrupt:  # a signal before the CLI's own handlers were in place
        _interrupted()
