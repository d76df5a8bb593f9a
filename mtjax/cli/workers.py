"""Figures drawn in worker processes while the rest of a study's outputs are written.

matplotlib holds the GIL while it draws, so threads draw one figure at a time; processes draw
several at once. The command line forks its workers when it starts (:func:`figure_workers`),
before JAX has started a thread (a fork while other threads hold locks can deadlock the child),
so they begin with every module the command has imported and take milliseconds to start. They
never touch JAX. They ignore SIGINT and SIGTERM: the command decides how to stop, and the
workers leave when it does, however it ends. A figure drawn by a worker is the same file, byte
for byte, as one drawn in the command's own process, since the same code draws it; a worker
that dies (killed, out of memory) leaves its figures to be drawn in the command's process.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from mtjax.engine.io import write_with

MAX_WORKERS = 4  # a study has a handful of figures: more workers would mostly idle
PARENT_POLL_S = 0.5  # how often a worker checks that the command is still there

_workers: Executor | None | bool = False  # False: not asked for yet in this process


def figure_workers(n: int | None = None) -> Executor | None:
    """This process's figure workers, forked at the first call and kept for its life.

    Args:
      n: how many (default: the CPUs this process may use, at most :data:`MAX_WORKERS`).

    Returns:
      The workers; None where they would not help or could not be forked safely: fewer than
      two of them, no ``fork`` on this platform, a daemonic process, threads already running
      (JAX's start with its backends, at the first computation), or no process to be had.
    """
    global _workers
    if _workers is False:
        _workers = _fork(_cpus() if n is None else n)
    return _workers


def _cpus() -> int:
    available = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    return min(MAX_WORKERS, len(available) if available else os.cpu_count() or 1)


def _fork(n: int) -> Executor | None:
    if n < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return None
    if multiprocessing.current_process().daemon:  # a daemonic process may not have children
        return None
    if threading.active_count() > 1 or _jax_started():
        return None
    context = multiprocessing.get_context("fork")
    workers = ProcessPoolExecutor(n, mp_context=context, initializer=_start_worker)
    try:
        workers.submit(int).result()  # forks every worker now, before the executor's thread
    except (OSError, BrokenProcessPool):  # no processes to be had (a limit): draw here
        workers.shutdown(wait=False)
        return None
    return workers


def _jax_started() -> bool:
    """Whether JAX has started its backends (and with them its threads, which Python's
    ``threading`` does not see)."""
    try:
        from jax._src import xla_bridge

        return xla_bridge.backends_are_initialized()
    except (ImportError, AttributeError):  # a JAX without it: take it as started
        return True


def _start_worker() -> None:
    """A worker ignores SIGINT and SIGTERM and leaves within a second of the command, however
    the command ended (even SIGKILL, which closes no pipe a worker would notice)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(0)

    threading.Thread(target=watch, name="mtjax-parent-watch", daemon=True).start()


Draw = Callable[..., object]  # draw(path, *data): writes one figure to path


def _write(path: Path, draw: Draw, data: tuple) -> Path:
    return write_with(path, lambda tmp: draw(tmp, *data))


class Drawing:
    """Figures being drawn: :meth:`draw` each of ``paths``, then :meth:`wait` for the files.

    Args:
      paths: every figure to be drawn, in the order :meth:`wait` returns them.
      workers: draw in them, each figure from when :meth:`draw` is called; None: draw in this
        process, at :meth:`wait`.
    """

    def __init__(self, paths: list[Path], workers: Executor | None = None):
        self.paths = list(paths)
        self._workers = workers
        self._jobs: list[tuple[Path, Draw, tuple, Future | None]] = []

    def draw(self, path: Path, draw: Draw, data: tuple) -> None:
        """Writes ``path`` with ``draw(path, *data)`` (atomically, through
        :func:`mtjax.engine.io.write_with`); with workers, ``draw`` and ``data`` must pickle."""
        future = None
        with contextlib.suppress(BrokenProcessPool):  # a worker died earlier: drawn here
            if self._workers is not None:
                future = self._workers.submit(_write, path, draw, data)
        self._jobs.append((path, draw, data, future))

    def wait(self) -> list[Path]:
        """:attr:`paths`, once every figure is written; raises what drawing one raised."""
        for job in self._jobs:
            self._finish(*job)
        return list(self.paths)

    @staticmethod
    def _finish(path: Path, draw: Draw, data: tuple, future: Future | None) -> None:
        if future is not None:
            try:
                future.result()
                return
            except BrokenProcessPool:  # the worker died: draw it here
                pass
        _write(path, draw, data)
