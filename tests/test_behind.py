"""``Behind``: chunk saves (or any work) in a background thread, in order, one in flight, none
lost."""

from __future__ import annotations

import threading

import pytest

from mtjax.engine.behind import Behind


class SlowStore:
    """Records what it saved; each save blocks until the test releases it."""

    def __init__(self, fail_on=None):
        self.saved, self.fail_on = [], fail_on
        self.gate, self.running = threading.Event(), threading.Semaphore(0)
        self.in_flight = self.most_in_flight = 0
        self.lock = threading.Lock()

    def save(self, progress):
        with self.lock:
            self.in_flight += 1
            self.most_in_flight = max(self.most_in_flight, self.in_flight)
        self.running.release()
        self.gate.wait(timeout=10)
        with self.lock:
            self.in_flight -= 1
        if progress == self.fail_on:
            raise OSError(28, "No space left on device")
        self.saved.append(progress)


def test_saves_run_behind_the_caller_in_order_one_at_a_time():
    store = SlowStore()
    with Behind(store.save, "test") as saves:
        saves.submit(1)
        assert store.running.acquire(timeout=10)  # the save runs while the caller goes on
        assert store.saved == []
        store.gate.set()
        for chunk in (2, 3, 4):
            saves.submit(chunk)
    assert store.saved == [1, 2, 3, 4] and store.most_in_flight == 1


def test_leaving_waits_for_the_save_in_flight_even_on_an_error():
    store = SlowStore()
    with pytest.raises(KeyboardInterrupt), Behind(store.save, "test") as saves:
        saves.submit(1)
        assert store.running.acquire(timeout=10)
        threading.Timer(0.2, store.gate.set).start()
        raise KeyboardInterrupt  # what a Ctrl-C after the chunk does
    assert store.saved == [1]


def test_a_failed_save_raises_at_the_next_save():
    store = SlowStore(fail_on=1)
    store.gate.set()
    saves = Behind(store.save, "test")
    saves.submit(1)
    with pytest.raises(OSError, match="No space left"):
        saves.submit(2)
    saves.submit(3)
    saves.wait()
    assert store.saved == [3]
    saves.__exit__(None, None, None)
