"""The command line's analysis in worker processes: statistics, the audit and figures, computed
while the rest of a study's outputs are written.

Statistics and figures are mostly Python, which holds the GIL, so threads would take turns;
processes work side by side. The workers are forked from a server process (``multiprocessing``'s
``forkserver``) that imports their modules (:data:`WORK_MODULES`: SciPy's statistics,
statsmodels, matplotlib, the audit) once. ``python -m mtjax.sweep`` starts it before it imports
anything else (:func:`start_server`), so those imports run on another core beside the command's
own start, and the command's process never loads them: about a second of its start, on one
core, and each worker then starts in milliseconds. The server is a fresh interpreter, not a fork
of the command, so workers can be had whatever threads the command runs (JAX's included). They
never touch JAX. They ignore SIGINT and SIGTERM: the command decides how to stop, and the
workers leave when it does, however it ends. They run at a lower priority than the command,
whose engine and host thread go first.

Work handed to them is a :class:`Task`: its result is the same, byte for byte, as computed in
the command's own process, since the same code computes it, and a worker that dies (killed, out
of memory) leaves its task to be done in the command's process.

A worker imports the caller's main module, as any ``forkserver`` or ``spawn`` child does: a
script that hands work to them keeps its own work under ``if __name__ == "__main__":``
(``python -m mtjax.sweep`` and notebooks need nothing).

How many workers: ``$MTJAX_ANALYSIS_WORKERS`` (:func:`worker_count`); 0 or 1 keeps the analysis
in the command's own process and starts no server, which suits a machine where every core is
taken already (the test suite, a login node).

This module imports nothing outside the standard library (``mtjax.core.errors`` is plain
Python), so that the command line can start the server before anything else.
"""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing
import multiprocessing.forkserver
import os
import select
import signal
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from functools import partial
from typing import Generic, TypeVar

from mtjax.core.errors import ConfigError

MAX_WORKERS = 4  # a study has a handful of figures and two statistics tasks
COMMAND_POLL_S = 0.5  # without pidfds: how often a worker asks if the command is there
WORK_MODULES = ("mtjax.cli.report", "mtjax.analysis.stats", "mtjax.audit.report")
NICENESS = 10  # the workers' priority below the command's
WORKERS_ENV = "MTJAX_ANALYSIS_WORKERS"

T = TypeVar("T")


def worker_count() -> int:
    """How many analysis workers the command line uses: ``$MTJAX_ANALYSIS_WORKERS``, else the
    CPUs this process may use, at most :data:`MAX_WORKERS`.

    Raises:
      ConfigError: naming the variable, for anything but a whole number, 0 or more.
    """
    value = os.environ.get(WORKERS_ENV, "").strip()
    if not value:
        return _cpus()
    if not value.isdigit():
        raise ConfigError(
            WORKERS_ENV,
            value,
            "a whole number of analysis workers, 0 or more (0 or 1: none, the analysis runs in "
            "the command's own process)",
        )
    return int(value)


def start_server(modules: Sequence[str] = WORK_MODULES) -> bool:
    """Starts the process the workers are forked from, once per process, without waiting for
    it: it imports ``modules`` meanwhile (``modules`` is ignored once the server runs).

    Returns:
      Whether there is a server: False without ``forkserver`` (Windows), or in a daemonic
      process, which may not have children.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return False
    if multiprocessing.current_process().daemon:
        return False
    multiprocessing.forkserver.set_forkserver_preload(list(modules))
    try:
        multiprocessing.forkserver.ensure_running()
    except OSError:  # no process to be had (a limit): work here
        return False
    return True


def analysis_workers(n: int | None = None) -> Executor | None:
    """A pool of ``n`` workers forked from the server (:func:`start_server`, started here if it
    is not yet), each when the pool first has work for it. Shut it down when done.

    Args:
      n: how many (default: :func:`worker_count`).

    Returns:
      The pool; None where workers would not help or cannot be had: fewer than two, no
      ``forkserver``, a daemonic process, or no process to be had (a limit).
    """
    n = worker_count() if n is None else n
    if n < 2 or not start_server():
        return None
    context = multiprocessing.get_context("forkserver")
    try:
        start = partial(_start_worker, os.getpid())
        return ProcessPoolExecutor(n, mp_context=context, initializer=start)
    except OSError:  # no processes to be had: work here
        return None


def _cpus() -> int:
    available = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    return min(MAX_WORKERS, len(available) if available else os.cpu_count() or 1)


def _start_worker(command: int) -> None:
    """A worker ignores SIGINT and SIGTERM, runs below the command's priority, and leaves once
    the command (process ``command``) has ended, however it ended (even SIGKILL, which closes
    no pipe a worker would notice)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    with contextlib.suppress(OSError):  # not allowed here: the same work, at its priority
        os.nice(NICENESS)
    threading.Thread(target=_leave_with, args=(command,), name="mtjax-watch", daemon=True).start()


def _leave_with(pid: int) -> None:
    """Ends this process once process ``pid`` has ended. Not its parent's end: the server
    lives as long as any of its workers (each holds its liveness pipe)."""
    try:
        handle = os.pidfd_open(pid)  # readable once the process has ended
    except (AttributeError, OSError):  # no pidfds (not Linux), or it has ended: ask
        while _alive(pid):
            time.sleep(COMMAND_POLL_S)
    else:
        select.select([handle], [], [])
    os._exit(0)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it is there, another user's
        pass
    return True


def _call(target: str, *args):
    module, name = target.split(":")
    return getattr(importlib.import_module(module), name)(*args)


class Task(Generic[T]):
    """``fn(*args)``, in a worker from now on, while the caller goes on.

    Args:
      workers: the workers (:func:`analysis_workers`); None: ``fn`` runs in this process, at
        :meth:`result`. With workers, ``fn`` and ``args`` must pickle.
      fn: a function, or its import path (``"module:function"``), imported where it runs: a
        worker has its module already (:data:`WORK_MODULES`), and this process need not
        import it.
    """

    def __init__(self, workers: Executor | None, fn: Callable[..., T] | str, *args):
        self._call = (_call, (fn, *args)) if isinstance(fn, str) else (fn, args)
        self._future: Future | None = None
        with contextlib.suppress(BrokenProcessPool):  # a worker died earlier: done here
            if workers is not None:
                self._future = workers.submit(self._call[0], *self._call[1])

    def result(self) -> T:
        """What ``fn`` returned; raises what it raised. Where the worker died, ``fn`` runs
        here."""
        if self._future is not None:
            try:
                return self._future.result()
            except BrokenProcessPool:
                pass
        fn, args = self._call
        return fn(*args)
