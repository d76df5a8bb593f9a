"""A grid killed with SIGKILL part-way resumes from its checkpoint, bit-identical."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import mtjax

GRID = dict(seeds=3, teacher_episodes=30, block=4)
AXES = {"rho": [0.4, 1.0], "omega": [0.8]}

SCRIPT = textwrap.dedent(
    """
    import sys, time
    import mtjax

    def slow(progress):
        print("chunk", progress.block, progress.next_episode, flush=True)
        time.sleep(0.3)

    mtjax.run_grid(
        mtjax.drift_run(n_episodes=40), {"rho": [0.4, 1.0], "omega": [0.8]},
        teachers=mtjax.drift_specialists(), seeds=3, teacher_episodes=30, block=4,
        chunk=5, checkpoint=sys.argv[1], on_chunk=slow,
    )
    print("finished", flush=True)
    """
)


def _kill_after(checkpoint, n_chunks: int) -> list[str]:
    proc = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(checkpoint)],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    seen = []
    for line in proc.stdout:
        seen.append(line.strip())
        if len(seen) == n_chunks:
            proc.send_signal(signal.SIGKILL)
            break
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    return seen


@pytest.mark.slow  # a fresh process compiles the grid before it is killed
def test_sigkilled_grid_resumes_bit_identical(tmp_path):
    seen = _kill_after(tmp_path / "ckpt", n_chunks=3)
    assert seen[-1].startswith("chunk 0")  # killed inside the first block, before the end
    assert list((tmp_path / "ckpt").glob("b00000_e*-*.sha256"))  # committed chunks

    resumed_chunks = []
    resumed = mtjax.run_grid(
        mtjax.drift_run(n_episodes=40),
        AXES,
        teachers=mtjax.drift_specialists(),
        chunk=5,
        checkpoint=tmp_path / "ckpt",
        on_chunk=lambda p: resumed_chunks.append(p),
        **GRID,
    )
    fresh = mtjax.run_grid(
        mtjax.drift_run(n_episodes=40), AXES, teachers=mtjax.drift_specialists(), chunk=8, **GRID
    )
    # Block 0 restarts after the last saved chunk, not from episode 0.
    first = [p.next_episode for p in resumed_chunks if p.block == 0]
    assert first and first[0] > 5
    for name, value in fresh.metrics.items():
        np.testing.assert_array_equal(resumed.metrics[name], value, err_msg=name)


def test_fresh_discards_the_checkpoint(tmp_path):
    kw = dict(teachers=mtjax.drift_specialists(), **GRID)
    base = mtjax.drift_run(n_episodes=10)
    mtjax.run_grid(base, AXES, chunk=5, checkpoint=tmp_path, **kw)
    calls = []
    mtjax.run_grid(
        base, AXES, chunk=5, checkpoint=tmp_path, fresh=True, on_chunk=calls.append, **kw
    )
    assert [p.next_episode for p in calls if p.block == 0] == [5, 10]
