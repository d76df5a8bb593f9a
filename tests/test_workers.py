"""Figures drawn in worker processes (mtjax.cli.drawing): the same files as drawn in-process, a
dead worker's figures drawn anyway, errors raised, no fork once JAX has started, and no worker
left behind by a killed command.

Each case runs in a fresh interpreter: the workers are forked only before JAX starts its threads,
which in the test process it did long ago.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from mtjax.cli.drawing import PARENT_POLL_S

pytestmark = pytest.mark.slow  # each case starts an interpreter that imports the command line

PRELUDE = """
import os, pickle, signal, sys
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from mtjax.analysis import figures as fig
from mtjax.cli.drawing import Drawing, figure_workers

out = Path(sys.argv[1])
summary = pd.DataFrame(
    [{"experiment": "x", "rho": r, "omega": w, "mean_return": r * w, "success_rate": r}
     for r in (0.2, 0.6, 1.0) for w in (0.4, 0.8)]
)

def heatmap(path, summary, name):
    return fig.heatmap(summary, path, name)

def dies_in_a_worker(path, summary, parent):
    if os.getpid() != parent:
        os.kill(os.getpid(), signal.SIGKILL)
    return fig.heatmap(summary, path, "x")

def fails(path, summary):
    raise ValueError("no such column")
"""


def run_script(body: str, tmp_path) -> subprocess.CompletedProcess:
    script = tmp_path / "script.py"
    script.write_text(PRELUDE + textwrap.dedent(body))
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def test_workers_draw_the_same_files_as_this_process(tmp_path):
    run_script(
        """
        workers = figure_workers(2)
        assert workers is not None
        paths = [out / "a" / f"heatmap_{i}.png" for i in range(3)]
        drawing = Drawing(paths, workers)
        for p in paths:
            drawing.draw(p, heatmap, (summary, "x"))
        assert drawing.wait() == paths
        pids = {workers.submit(os.getpid).result() for _ in range(8)}
        assert os.getpid() not in pids and 1 <= len(pids) <= 2
        here = Drawing([out / "b.png"])
        here.draw(out / "b.png", heatmap, (summary, "x"))
        here.wait()
        for p in paths:
            assert p.read_bytes() == (out / "b.png").read_bytes(), p
        assert figure_workers() is workers  # one set of workers per process
        """,
        tmp_path,
    )


def test_errors_are_raised_and_a_dead_workers_figures_are_drawn_here(tmp_path):
    run_script(
        """
        workers = figure_workers(2)
        failing = Drawing([out / "fails.png"], workers)
        failing.draw(out / "fails.png", fails, (summary,))
        try:
            failing.wait()
        except ValueError as err:
            assert "no such column" in str(err)
        else:
            raise AssertionError("the worker's error was not raised")
        assert not (out / "fails.png").exists()  # written atomically or not at all
        dead = Drawing([out / "dead.png"], workers)
        dead.draw(out / "dead.png", dies_in_a_worker, (summary, os.getpid()))
        assert dead.wait() == [out / "dead.png"]
        after = Drawing([out / "after.png"], workers)  # the workers are broken: drawn here too
        after.draw(out / "after.png", heatmap, (summary, "x"))
        assert after.wait() == [out / "after.png"]
        assert (out / "dead.png").read_bytes() == (out / "after.png").read_bytes()
        """,
        tmp_path,
    )


def test_no_workers_are_forked_once_jax_has_started(tmp_path):
    done = run_script(
        """
        import jax.numpy as jnp
        jnp.zeros(3).block_until_ready()  # JAX's backends start, and their threads
        print(figure_workers(2))
        """,
        tmp_path,
    )
    assert done.stdout.strip() == "None"


def test_workers_leave_when_the_command_is_killed(tmp_path):
    script = tmp_path / "script.py"
    script.write_text(
        PRELUDE
        + textwrap.dedent(
            """
            workers = figure_workers(2)
            print(*{workers.submit(os.getpid).result() for _ in range(8)}, flush=True)
            os.kill(os.getpid(), signal.SIGKILL)  # no exit handler runs, no pipe is closed
            """
        )
    )
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == -signal.SIGKILL, done.stderr[-3000:]
    pids = [int(p) for p in done.stdout.split()]
    assert pids
    deadline = time.monotonic() + 10 * PARENT_POLL_S + 5
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(alive(p) for p in pids)


def alive(pid: int) -> bool:
    """Running (a zombie left for a PID 1 that does not reap has exited)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = f"/proc/{pid}/status"
    if os.path.exists(status):
        with open(status) as f:
            return not any(line.startswith("State:") and "Z" in line for line in f)
    return True
