"""Scale-out through existing engines: Hydra's submitit launcher runs one job per value, and the
command line shards each job's runs over one JAX device per CPU core."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pandas as pd
import pytest

TINY = [
    "runs.seeds=2",
    "runs.episodes=5",
    "runs.chunk=5",
    "teachers.episodes=20",
    "advice.rho=[1.0]",
    "advice.omega=[1.0]",
    "report.figures=false",
]


def cli(*args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    cmd = [sys.executable, "-m", "mtjax.sweep", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)


@pytest.mark.e2e
def test_submitit_local_multirun_writes_every_job(tmp_path):
    done = cli(
        "-m",
        "hydra/launcher=submitit_local",
        "+exp=drift",
        "env.drift_interval=5,10",
        *TINY,
        f"hydra.sweep.dir={tmp_path}",
    )
    assert done.returncode == 0, done.stderr[-3000:]
    taus = set()
    for job in ("0", "1"):
        for name in ("episodes.parquet", "runs.csv", "summary.csv", "stats.json", "meta.json"):
            assert (tmp_path / job / name).is_file(), (job, name)
        taus |= set(pd.read_csv(tmp_path / job / "summary.csv")["drift_interval"])
    assert taus == {5, 10}


def test_slurm_launcher_config_composes_with_its_defaults():
    done = cli("--cfg", "hydra", "hydra/launcher=slurm", "+exp=drift")
    assert done.returncode == 0, done.stderr[-2000:]
    text = done.stdout
    assert "SlurmLauncher" in text and "gpus_per_node: 1" in text and "tasks_per_node: 1" in text


@pytest.mark.e2e
def test_cli_uses_one_device_per_cpu_core(tmp_path):
    done = cli("+exp=bias", *TINY, f"hydra.run.dir={tmp_path}")
    assert done.returncode == 0, done.stderr[-2000:]
    devices = json.loads((tmp_path / "meta.json").read_text())["environment"]["devices"]
    assert len(devices) == os.cpu_count()
