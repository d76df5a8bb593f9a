"""The analysis in worker processes (mtjax.cli.workers): the same files and values as computed
in-process, a dead worker's task done anyway, errors raised, workers to be had whatever threads
the caller runs, JAX never started in them, their modules never loaded by the command line's
own process, and no worker left behind by a killed command.

Each case runs in a fresh interpreter, as the command line does: its workers are forked from a
server process that the interpreter starts.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from mtjax.cli.workers import COMMAND_POLL_S, WORKERS_ENV, ConfigError, Task, worker_count

slow = pytest.mark.slow  # the case starts an interpreter that imports the command line

PRELUDE = """
import os, signal, sys
from pathlib import Path

import pandas as pd

from mtjax.analysis import figures as fig
from mtjax.cli.report import Drawing
from mtjax.cli.workers import Task, analysis_workers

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

def where():
    from jax._src import xla_bridge
    return os.getpid(), "scipy.stats" in sys.modules, xla_bridge.backends_are_initialized()
"""


def script_text(body: str) -> str:
    """The prelude, then ``body`` as the script's main: a worker imports the script for the
    functions it is handed, and must not run its main."""
    main = textwrap.indent(textwrap.dedent(body), "    ")
    return f"{PRELUDE}\nif __name__ == '__main__':\n    out = Path(sys.argv[1])\n{main}"


def run_script(body: str, tmp_path) -> subprocess.CompletedProcess:
    script = tmp_path / "script.py"
    script.write_text(script_text(body))
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done


@slow
def test_workers_draw_the_same_files_as_this_process(tmp_path):
    run_script(
        """
        workers = analysis_workers(2)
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
        """,
        tmp_path,
    )


@slow
def test_errors_are_raised_and_a_dead_workers_figures_are_drawn_here(tmp_path):
    run_script(
        """
        workers = analysis_workers(2)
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


@slow
def test_workers_are_had_once_jax_runs_have_their_modules_and_never_start_jax(tmp_path):
    run_script(
        """
        import jax.numpy as jnp
        jnp.zeros(3).block_until_ready()  # JAX's backends start, and their threads
        for _ in range(2):  # a pool per job (a multirun), each forked from the one server
            workers = analysis_workers(2)
            pid, stats_loaded, jax_started = Task(workers, where).result()
            assert pid != os.getpid() and stats_loaded and not jax_started
            workers.shutdown()
        assert "scipy.stats" not in sys.modules  # the statistics' modules: the workers' only
        here = Task(None, "mtjax.analysis.stats:study_stats")  # imported here, at result()
        try:
            here.result()
        except TypeError:  # called, without its arguments
            assert "scipy.stats" in sys.modules
        else:
            raise AssertionError("study_stats ran without its arguments")
        """,
        tmp_path,
    )


@slow
def test_the_command_lines_own_process_loads_none_of_the_workers_modules():
    # mtjax.cli.callbacks: Hydra imports it as the command starts (conf/config.yaml)
    script = (
        "import sys; import mtjax.cli.sweep, mtjax.cli.callbacks\n"
        "heavy = sorted({'matplotlib', 'scipy.stats', 'statsmodels'} & set(sys.modules))\n"
        "assert not heavy, heavy"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_a_task_without_workers_runs_at_its_result_by_function_or_import_path():
    calls = []
    task = Task(None, calls.append, 1)
    assert calls == []
    assert task.result() is None and calls == [1]
    assert Task(None, "os.path:join", "a", "b").result() == os.path.join("a", "b")


@slow
def test_the_worker_count_comes_from_the_environment_and_a_bad_one_is_named(monkeypatch):
    monkeypatch.setenv(WORKERS_ENV, "3")
    assert worker_count() == 3
    monkeypatch.setenv(WORKERS_ENV, "")
    assert 1 <= worker_count() <= 4  # the CPUs this process may use, at most MAX_WORKERS
    for bad in ("two", "-1", "1.5"):
        monkeypatch.setenv(WORKERS_ENV, bad)
        with pytest.raises(ConfigError, match=WORKERS_ENV):
            worker_count()


@slow
def test_workers_leave_when_the_command_is_killed(tmp_path):
    script = tmp_path / "script.py"
    script.write_text(
        script_text(
            """
            workers = analysis_workers(2)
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
    deadline = time.monotonic() + 10 * COMMAND_POLL_S + 5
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
