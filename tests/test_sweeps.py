"""Sweeps: one grid split into shards equals one process; a multirun is collected side by side,
with failed jobs listed; an optimiser sweep gets each job's objective."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from hydra import compose, initialize_config_dir

from mtjax.cli import collect, pipeline
from mtjax.cli.config import CONF_DIR, build_experiments, register_schema
from mtjax.core.errors import ConfigError
from mtjax.engine.compile_cache import MIN_COMPILE_ENV
from mtjax.engine.study import Shard, run_grid, run_shard
from mtjax.engine.validate import check_shard

TINY = [
    "runs.seeds=2",
    "runs.episodes=6",
    "runs.chunk=3",
    "teachers.episodes=20",
    "advice.rho=[0.5,1.0]",
    "advice.omega=[0.5,1.0]",
    "runs.compile_cache=null",  # last: the shard test replaces it
]
TABLES = ("runs.csv", "summary.csv")


def composed(*overrides: str):
    register_schema()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def cli(*args: str, module: str = "mtjax.sweep", **env_vars: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env |= {"PYTHONWARNINGS": "ignore", **env_vars}
    cmd = [sys.executable, "-m", module, *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)


def test_shards_are_disjoint_and_together_the_grid():
    (spec,) = build_experiments(composed("+exp=baseline", *TINY, "runs.seeds=5"), ())
    kw = {"seeds": 5, "seed": 3, "block": 2}
    whole = run_grid(spec.base, spec.axes, **kw)
    parts = [run_shard(spec.base, spec.axes, shard=Shard(i, 2), **kw) for i in range(2)]
    assert parts[0].blocks == (0, 2) and parts[1].blocks == (1,)  # 5 runs in blocks of 2
    assert parts[0].fingerprint == parts[1].fingerprint
    runs = np.concatenate([p.runs for p in parts])
    assert sorted(runs.tolist()) == list(range(5))
    for part in parts:
        want = whole.metrics["return"].reshape(5, -1)[part.runs]
        np.testing.assert_array_equal(part.metrics["return"], want)  # bit for bit
    with pytest.raises(ConfigError, match="runs.shards"):
        run_shard(spec.base, spec.axes, shard=Shard(0, 6), **kw)  # 3 blocks, 6 shards


@pytest.mark.parametrize(
    ("shards", "shard", "key"),
    [(0, 0, "runs.shards"), (2, 2, "runs.shard"), (2, -1, "runs.shard"), (1.5, 0, "runs.shards")],
)
def test_bad_shard_values_name_their_key(shards, shard, key):
    with pytest.raises(ConfigError) as err:
        check_shard(shards, shard)
    assert err.value.key == key


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("report.objective=wins", "report.objective"),
        ("report.objective=share_Tx", "report.objective"),
        ("report.objective_over=median", "report.objective_over"),
        ("runs.shard=3", "runs.shard"),
        ("runs.shards=2000", "runs.shards"),  # 1,250 runs: fewer blocks than shards
    ],
)
def test_bad_new_keys_are_refused_before_anything_runs(override, key):
    with pytest.raises(ConfigError) as err:
        build_experiments(composed("+exp=drift", "runs.shards=2", override), ())
    assert err.value.key == key
    assert f"{key} = " in str(err.value) and "\n" not in str(err.value)


def test_objective_of_the_best_configuration_or_the_mean():
    summary = pd.DataFrame(
        {"mean_return": [1.0, 3.0, 2.0], "success_rate": [0.9, 0.2, 0.4], "name": list("abc")}
    )
    assert pipeline.objective(summary) == 3.0
    assert pipeline.objective(summary, "success_rate") == 0.2  # at the best mean return
    assert pipeline.objective(summary, "success_rate", "mean") == pytest.approx(0.5)
    with pytest.raises(ConfigError, match="report.objective"):
        pipeline.objective(summary, "recovery_episodes")


@pytest.mark.e2e
@pytest.mark.slow
def test_two_shards_on_the_local_launcher_merge_into_one_process_outputs(tmp_path, capsys):
    # 8 runs: 4 blocks, 2 per shard. One process first, through the command line (the same
    # devices as the jobs): it fills a compile cache the two jobs then read, rather than each
    # compiling the same programs again on a shared machine (results do not depend on it).
    cache = f"runs.compile_cache={tmp_path / 'xla'}"
    overrides = ["+exp=drift", *TINY[:-1], "runs.block=2", cache, "report.figures=false"]
    every = {MIN_COMPILE_ENV: "0"}
    one = tmp_path / "one"
    alone = cli(*overrides, f"hydra.run.dir={one}", **every)
    assert alone.returncode == 0, alone.stderr[-3000:]
    sweep_dir = tmp_path / "sweep"
    shards = ["runs.shards=2", "runs.shard=range(0,2)", "hydra/launcher=local"]
    done = cli("-m", *overrides, *shards, f"hydra.sweep.dir={sweep_dir}", **every)
    assert done.returncode == 0, done.stderr[-3000:]
    for job in ("0", "1"):
        record = json.loads((sweep_dir / job / "shard.json").read_text())
        assert record["experiments"]["drift"]["blocks"] == [int(job), int(job) + 2]
    assert (sweep_dir / "episodes.parquet").is_dir()  # a dataset, one file per block
    got = pd.read_parquet(sweep_dir / "episodes.parquet")
    pd.testing.assert_frame_equal(got, pd.read_parquet(one / "episodes.parquet"))
    for name in TABLES:
        pd.testing.assert_frame_equal(pd.read_csv(sweep_dir / name), pd.read_csv(one / name))
    stats = json.loads((sweep_dir / "stats.json").read_text())
    assert stats == json.loads((one / "stats.json").read_text())
    assert (sweep_dir / "report.md").is_file()
    rows = pd.read_csv(sweep_dir / collect.SUMMARY_FILE)
    assert (rows["job"] == "0,1").all() and len(rows) == 4

    # what collect refuses, each in one line naming what is missing
    def refused(edit, capsys) -> str:
        copy = tmp_path / f"copy{len(list(tmp_path.glob('copy*')))}"
        shutil.copytree(sweep_dir, copy)
        edit(copy)
        capsys.readouterr()
        assert collect.main([str(copy)]) == 2
        (line,) = [x for x in capsys.readouterr().err.splitlines() if x.startswith("mtjax:")]
        return line

    assert "missing shard runs.shard=1" in refused(lambda d: shutil.rmtree(d / "1"), capsys)
    line = refused(lambda d: (d / "1" / "meta.json").unlink(), capsys)
    assert "shard 1" in line and "unfinished" in line

    def other_grid(d: Path) -> None:
        path = d / "1" / "shard.json"
        record = json.loads(path.read_text())
        record["experiments"]["drift"]["fingerprint"] = "0123456789abcdef"
        path.write_text(json.dumps(record))

    assert "another grid" in refused(other_grid, capsys)


@pytest.mark.e2e
@pytest.mark.slow
def test_a_multirun_is_collected_with_its_failed_job_listed(tmp_path, capsys):
    sweep_dir = tmp_path / "sweep"
    args = ["-m", "+exp=drift", *TINY, "advice.omega=[1.0]", "report.figures=false"]
    done = cli(*args, "env.drift_interval=0,3,6", f"hydra.sweep.dir={sweep_dir}")
    assert done.returncode != 0  # job 0 failed: env.drift_interval = 0 is refused
    report = (sweep_dir / collect.REPORT_FILE).read_text()
    assert "3 jobs, 1 failed" in report and "env.drift_interval = 0 is not allowed" in report
    assert "[report](1/report.md)" in report and "[report](2/report.md)" in report
    rows = pd.read_csv(sweep_dir / collect.SUMMARY_FILE)
    assert rows["job"].tolist() == [1, 1, 2, 2]  # job × configuration; job 0 has none
    assert rows["env.drift_interval"].tolist() == [3, 3, 6, 6]
    assert rows["drift_interval"].tolist() == [3, 3, 6, 6]
    assert list(rows.columns[:3]) == ["job", "exp", "runs.seeds"]
    assert "![sweep_env.drift_interval]" in report
    assert (sweep_dir / "figures" / "sweep_env.drift_interval.png").stat().st_size > 10_000
    assert collect.main([str(sweep_dir)]) == 0  # the same by hand
    assert "3 jobs (1 failed)" in capsys.readouterr().out
    assert (sweep_dir / collect.REPORT_FILE).read_text() == report


@pytest.mark.e2e
@pytest.mark.slow
def test_optuna_runs_three_trials_on_the_objective(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_optuna_sweeper")
    sweep_dir = tmp_path / "optuna"
    done = cli(
        "-m",
        "hydra/sweeper=optuna_drift",
        "hydra.sweeper.n_trials=3",
        "+exp=drift",
        *TINY,
        "report.figures=false",
        "report.objective=success_rate",
        f"hydra.sweep.dir={sweep_dir}",
    )
    assert done.returncode == 0, done.stderr[-3000:]
    results = yaml.safe_load((sweep_dir / "optimization_results.yaml").read_text())
    assert set(results["best_params"]) == {"agent.alpha", "agent.gamma", "env.drift_interval"}
    rows = pd.read_csv(sweep_dir / collect.SUMMARY_FILE)
    assert rows["job"].nunique() == 3
    best = [
        g.loc[g["mean_return"].idxmax(), "success_rate"] for _, g in rows.groupby("job", sort=True)
    ]
    assert results["best_value"] == pytest.approx(max(best))
