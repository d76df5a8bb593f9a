"""Faults through the command line: one ``mtjax: error:`` line or a resume hint, the exit code,
and final results equal to an uninterrupted run's (issue 14; the API's side: test_faults.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pandas as pd
import pytest
from test_cli_reliability import cli, composed
from test_faults import flip, hold_lock, truncate

from mtjax.cli import sweep

SMALL = [
    "+exp=drift",
    "runs.seeds=2",
    "runs.episodes=200",
    "runs.chunk=10",
    "teachers.episodes=20",
    "advice.rho=[0.5,1.0]",
    "advice.omega=[1.0]",
    "report.figures=false",
]
ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The uninterrupted study's run directory."""
    outdir = tmp_path_factory.mktemp("clean")
    sweep.run(composed(*SMALL), outdir, SMALL)
    return outdir


def assert_same_results(got, want) -> None:
    for name in ("episodes.parquet", "runs.csv"):
        read = pd.read_parquet if name.endswith(".parquet") else pd.read_csv
        pd.testing.assert_frame_equal(read(got / name), read(want / name), obj=name)


def error_lines(stderr: str) -> list[str]:
    assert "Traceback" not in stderr
    return [line for line in stderr.splitlines() if line.startswith("mtjax: error:")]


@pytest.mark.e2e
def test_a_study_too_large_is_refused_in_one_line(tmp_path):
    done = cli("+exp=drift", "runs.seeds=10000000000", f"hydra.run.dir={tmp_path}")
    assert done.returncode == 2
    (line,) = error_lines(done.stderr)
    assert "drift: 25 configurations × 10000000000 seeds × 1000 episodes" in line
    assert "of memory" in line and "this machine has" in line
    assert all(way in line for way in ("runs.block", "stream_grid", "runs.shards"))
    assert not (tmp_path / "checkpoint").exists()


@pytest.mark.e2e
def test_a_run_directory_in_use_is_refused_naming_its_holder(tmp_path):
    holder = hold_lock(tmp_path)
    try:
        done = cli(*SMALL, f"hydra.run.dir={tmp_path}")
    finally:
        holder.kill()
        holder.wait()
    assert done.returncode == 1
    (line,) = error_lines(done.stderr)
    assert f"{tmp_path} is in use by another mtjax process, pid {holder.pid} on host" in line
    assert not (tmp_path / "checkpoint").exists()  # stopped before claiming the directory


def _terminate_part_way(outdir, min_chunks: int = 3) -> subprocess.CompletedProcess:
    """Starts the study, sends SIGTERM once a few chunks are committed."""
    cmd = [sys.executable, "-m", "mtjax.sweep", *SMALL, f"hydra.run.dir={outdir}"]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    records = outdir / "checkpoint" / "drift"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list(records.glob("b*_e*-*.sha256"))) >= min_chunks:
            proc.send_signal(signal.SIGTERM)
            break
        time.sleep(0.01)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


FULL_DISK = textwrap.dedent(
    """
    import errno, os, sys
    import pandas as pd
    from mtjax.cli.sweep import main

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    pd.DataFrame.to_parquet = full
    main()
    """
)


@pytest.mark.e2e
@pytest.mark.slow
def test_sigterm_a_damaged_checkpoint_and_a_full_disk_each_resume_bit_identical(tmp_path, clean):
    """One study meets the three in turn (each run costs seconds): SIGTERM part-way, a file of
    its checkpoint damaged while it waits, then a full disk when the results are written."""
    args = [*SMALL, f"hydra.run.dir={tmp_path}"]
    stopped = _terminate_part_way(tmp_path)
    assert stopped.returncode == 143, stopped.stderr[-2000:]
    assert f"interrupted by SIGTERM; every finished chunk is saved in {tmp_path}" in stopped.stderr
    hint = "to resume, run the same command: python -m mtjax.sweep +exp=drift"
    assert hint in stopped.stderr and f"hydra.run.dir={tmp_path}" in stopped.stderr
    assert not (tmp_path / "meta.json").exists()

    ckpt = tmp_path / "checkpoint" / "drift"
    *_, last = sorted(ckpt.glob("b00000_e*-*.npz"))
    truncate(last)  # and a flaky file system flipped a bit of the state before it
    flip(sorted(ckpt.glob("b00000_s*.npz"))[0])
    full = subprocess.run(
        [sys.executable, "-c", FULL_DISK, *args], capture_output=True, text=True, env=ENV
    )
    assert full.returncode == 1, full.stderr[-2000:]
    assert f"checkpoint file {last} is damaged" in full.stdout + full.stderr
    (line,) = error_lines(full.stderr)
    target = tmp_path / "episodes.parquet"
    assert line == (
        f"mtjax: error: cannot write {target}: No space left on device "
        "(free some space, then rerun the same command: it resumes)"
    )
    assert f"hydra.run.dir={tmp_path}" in full.stderr  # the command that resumes
    assert not target.exists() and not list(tmp_path.glob(".episodes*"))
    assert not (tmp_path / "meta.json").exists()

    resumed = cli(*args)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "resuming" in resumed.stdout + resumed.stderr
    assert_same_results(tmp_path, clean)


def test_the_resume_command_is_the_one_given_with_its_directory(monkeypatch):
    monkeypatch.setattr(sys, "argv", ["/v/mtjax/sweep.py", "+exp=drift", "advice.rho=[0.5]"])
    want = "python -m mtjax.sweep +exp=drift 'advice.rho=[0.5]' hydra.run.dir=/x/run"
    assert sweep.resume_command("/x/run") == want
    monkeypatch.setattr(sys, "argv", ["/v/mtjax/cli/sweep.py", "-m", "+exp=drift"])
    want = "python -m mtjax.cli.sweep -m +exp=drift hydra.sweep.dir=/x/sweep"
    assert sweep.resume_command("/x/sweep/3") == want
