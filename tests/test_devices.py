"""``whole_loops``: the XLA flag it adds, and that it leaves a user's own backend options alone."""

from __future__ import annotations

import os

import pytest

from mtjax.engine.devices import EXTRA, WHOLE_LOOPS, whole_loops


@pytest.mark.parametrize("before", [None, "", "--xla_force_host_platform_device_count=2"])
def test_it_adds_its_flag_to_what_xla_flags_holds(monkeypatch, before):
    if before is None:
        monkeypatch.delenv("XLA_FLAGS", raising=False)
    else:
        monkeypatch.setenv("XLA_FLAGS", before)
    assert whole_loops()
    flags = os.environ["XLA_FLAGS"].split()
    assert WHOLE_LOOPS in flags and flags.count(WHOLE_LOOPS) == 1
    assert all(f in flags for f in (before or "").split())
    assert whole_loops() and os.environ["XLA_FLAGS"].split() == flags  # twice: added once


def test_a_users_backend_options_are_kept_and_reported(monkeypatch):
    mine = f"--{EXTRA}=xla_llvm_dot_tiling_factor=4"
    monkeypatch.setenv("XLA_FLAGS", mine)
    assert not whole_loops()
    assert os.environ["XLA_FLAGS"] == mine
