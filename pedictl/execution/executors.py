"""Where trials run: a local process pool (``--jobs N``) or a Dask cluster (``--executor
dask``). Either way a worker gets a :class:`pedictl.execution.campaign.TrialTask`, runs the trial and
returns its finished :class:`TrialRecord`; the coordinator hands each one to ``commit``
(which saves it) in the order they finish. Workers never touch the database.

Ctrl-C (or SIGTERM/SIGHUP, which the campaign turns into KeyboardInterrupt) stops the pool:
results that already came back are committed, pending trials are cancelled and the workers
are terminated; the trials they had in flight are lost (``--resume`` runs them again).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from pedictl.execution.worker_setup import run_worker_setup
from pedictl.records import TrialRecord

Commit = Callable[[Any, TrialRecord], None]
#: Runs one task to its record: a module-level function (pickled by name for the workers),
#: :func:`pedictl.execution.campaign.execute_task`.
Run = Callable[[Any], TrialRecord]
MAX_POOL_RESTARTS = 3  # a worker that dies (OOM killer, segfault) costs a new pool, this often


class ExecutorError(RuntimeError):
    """The executor itself failed (workers keep dying, the scheduler is unreachable)."""


# "module:function" names called in every worker before its first trial, e.g. to register
# cases or backends that are not in the catalog (tests do; spawned workers start clean).
WORKER_SETUP: list[str] = []


PARENT_POLL_S = 0.5  # how often a worker checks that its coordinator is still alive [s]


def _exit_with_parent(parent_pid: int, every_s: float = PARENT_POLL_S) -> None:
    """Leave the process (at once, no clean-up) once ``parent_pid`` is no longer its parent:
    the coordinator died without stopping the pool (kill -9, OOM killer), so nothing will
    read this worker's results. Without this, the workers (and through their inherited pipe
    the multiprocessing resource tracker) stayed alive, ~100 MB each, until their trial ended."""
    import threading
    import time

    def watch() -> None:
        while True:
            time.sleep(every_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="pedictl-parent-watch", daemon=True).start()


def _worker_init(setup: list[str], path: list[str]) -> None:
    # The terminal's Ctrl-C (and a closed terminal's SIGHUP) reaches the whole process group:
    # workers leave it to the coordinator, which cancels and terminates them, instead of dying
    # mid-trial with a traceback each.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
    _exit_with_parent(os.getppid())
    run_worker_setup(setup, path)


def _run_one(run: Run, task: Any) -> tuple[Any, TrialRecord]:
    return task, run(task)


def _mp_context() -> Any:
    # spawn, not fork: a forked child of a process whose BLAS/OpenMP or other threads held a
    # lock at fork time can hang forever in its first numpy call (seen in the test suite).
    # A spawned worker pays ~1 s of imports once, then runs many trials.
    return mp.get_context("spawn")


def worker_pool(jobs: int) -> cf.ProcessPoolExecutor:
    """A pool of ``jobs`` spawned worker processes that run the registered worker setup and
    leave Ctrl-C to the coordinator (the trial runners' pool: campaigns and tune)."""
    return cf.ProcessPoolExecutor(max_workers=jobs, mp_context=_mp_context(), initializer=_worker_init,
                                  initargs=(list(WORKER_SETUP), list(sys.path)))


def _terminate(pool: cf.ProcessPoolExecutor) -> None:
    """Stop the pool: cancel what is queued and let each worker finish the trial it is running
    (at most one each), so no worker dies half-way through sending a result. A worker killed
    mid-send left the pool's manager thread blocked on the pipe, and the interpreter waited for
    that thread forever at exit. A second interrupt while waiting kills the workers."""
    procs = list(getattr(pool, "_processes", {}).values())
    try:
        pool.shutdown(wait=True, cancel_futures=True)
    except BaseException:
        for p in procs:
            with contextlib.suppress(Exception):
                p.terminate()
        raise


def run_pool(tasks: Sequence[Any], run: Run, commit: Commit, jobs: int) -> None:
    """Run ``run(task)`` for ``tasks`` on ``jobs`` local worker processes; commit each result as it arrives.

    A worker killed from outside breaks the pool: the finished results are kept, and the
    tasks that had not come back run again in a new pool (up to MAX_POOL_RESTARTS times).
    """
    from concurrent.futures.process import BrokenProcessPool

    pending = list(tasks)
    restarts = 0
    while pending:
        pool = worker_pool(min(jobs, len(pending)))
        futures = {pool.submit(_run_one, run, t): t for t in pending}
        finished: set[int] = set()

        def keep_finished() -> None:
            # Results that came back but were not committed yet (the loop was cut short).
            for fut, task in futures.items():
                if id(task) in finished or not fut.done() or fut.cancelled():
                    continue
                if fut.exception() is None:
                    t, rec = fut.result()
                    commit(t, rec)
                    finished.add(id(task))

        try:
            for fut in cf.as_completed(futures):
                try:
                    task, rec = fut.result()
                except BrokenProcessPool:
                    break  # a worker died: keep what finished, run the rest in a new pool
                commit(task, rec)
                finished.add(id(futures[fut]))
            keep_finished()
        except BaseException:
            # Ctrl-C, or a trial or commit that failed: keep what came back, stop the rest.
            with contextlib.suppress(Exception):
                keep_finished()
            _terminate(pool)
            raise
        pending = [t for t in pending if id(t) not in finished]
        _terminate(pool)
        if pending:
            restarts += 1
            if restarts > MAX_POOL_RESTARTS:
                raise ExecutorError(f"worker processes died {restarts} times; "
                                    f"{len(pending)} trial(s) not run (resume the run to retry)")


def open_dask(scheduler: str | None) -> Any:
    """A ``distributed.Client`` of the scheduler at ``scheduler`` (``tcp://HOST:PORT``), with
    the worker setup registered; :class:`ExecutorError` (one line) if it cannot be had."""
    if not scheduler:
        raise ExecutorError("--executor dask needs --scheduler tcp://HOST:PORT")
    try:
        from distributed import Client
    except ImportError:
        raise ExecutorError("--executor dask needs the 'distributed' package "
                            "(pip install distributed)") from None
    # How long to wait for the scheduler [s]: 10 by default (a cluster coming up), settable
    # with PEDICTL_DASK_CONNECT_TIMEOUT_S (the tests of an unreachable one wait 1 s).
    wait_s = float(os.environ.get("PEDICTL_DASK_CONNECT_TIMEOUT_S", "10"))
    try:
        client = Client(scheduler, timeout=f"{wait_s}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ExecutorError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    if WORKER_SETUP:
        # A plugin, not client.run(): a worker that joins later (restarted after a crash)
        # gets the same registrations.
        from pedictl.execution._dask_plugin import SetupPlugin

        client.register_plugin(SetupPlugin(list(WORKER_SETUP), list(sys.path)),
                               name="pedictl-worker-setup")
    return client


def run_dask(tasks: Sequence[Any], run: Run, commit: Commit, client: Any) -> None:
    """Run ``run(task)`` for ``tasks`` on the Dask cluster of ``client`` (:func:`open_dask`) through
    ``distributed.Client.get_executor()``; commit each result as it arrives; close the client.

    A worker lost mid-trial costs only that trial's compute: the scheduler runs it again on
    another worker (trials are pure functions of their task, so the rerun is the same trial).
    """
    try:
        ex = client.get_executor(pure=False, retries=2)
        futures = [ex.submit(_run_one, run, t) for t in tasks]
        try:
            for fut in cf.as_completed(futures):
                task, rec = fut.result()
                commit(task, rec)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
    finally:
        client.close()
