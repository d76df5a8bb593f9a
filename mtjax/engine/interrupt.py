"""SIGTERM and Ctrl-C between chunks: stop with a consistent checkpoint instead of dying in one.

Slurm sends SIGTERM to a preempted job and SIGKILL some seconds later. Inside
:func:`stop_between_chunks` the first SIGTERM or SIGINT only marks the grid to stop: the chunk
in flight finishes (a compiled call cannot be left half-way anyway), it is saved, and
:func:`check`, called after every chunk, raises :class:`mtjax.core.errors.Interrupted`. A second
signal raises at once, dropping the chunk in flight; the checkpoint stays consistent because
every file of it is renamed into place whole, the commit record last. A signal after the last
chunk (the command line's analysis, say) stops nothing: the work inside finishes, and leaving
the context says so. Outside the context manager signals keep their usual effect.
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from mtjax.core.errors import Interrupted

log = logging.getLogger(__name__)

_pending: list[int] = []  # the signals received inside stop_between_chunks


@contextmanager
def stop_between_chunks(
    signums: Sequence[int] = (signal.SIGTERM, signal.SIGINT),
) -> Iterator[None]:
    """Turns the first of ``signums`` into a stop after the chunk in flight (see the module).

    Only the main thread can install signal handlers; elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handle(signum, _frame) -> None:
        if _pending:
            raise Interrupted(signum)
        _pending.append(signum)
        name = signal.Signals(signum).name
        log.warning("%s: stopping after the chunk in flight (send it again to stop now)", name)

    previous = {s: signal.signal(s, handle) for s in signums}
    try:
        yield
        if _pending:  # it came after the last chunk: the work ended without a stop
            name = signal.Signals(_pending[0]).name
            log.warning("%s came after the last chunk: nothing was stopped, the work is done", name)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _pending.clear()


def check() -> None:
    """Raises :class:`Interrupted` if a signal asked the grid to stop."""
    if _pending:
        raise Interrupted(_pending[0])
