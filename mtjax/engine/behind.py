"""Work done behind the caller: one background thread, in order, at most one item in flight."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor


class Behind:
    """Calls ``work`` on each submitted item in one background thread while the caller goes on.

    The engine releases Python's lock while it computes, so what ``work`` does (packing,
    hashing and syncing a chunk's checkpoint, writing a finished block's file) overlaps the
    next computation. Items stay in order and at most one is in flight: :meth:`submit` first
    waits for the previous one, and so does leaving the ``with`` block, whatever ends it (a
    SIGTERM stops after the chunk in flight, its work done). A failed item raises at the next
    :meth:`submit` or :meth:`wait`, one item later than a call in the foreground would.

    Args:
      work: called with each item, in the background thread.
      name: the thread's name prefix.
    """

    def __init__(self, work: Callable[[object], object], name: str):
        self.work = work
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=name)
        self._pending: Future | None = None

    def submit(self, item) -> None:
        self.wait()
        self._pending = self._pool.submit(self.work, item)

    def wait(self) -> None:
        """Returns once the item in flight, if any, is done (re-raising its error)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def __enter__(self) -> Behind:
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.wait()
        finally:
            self._pool.shutdown()
