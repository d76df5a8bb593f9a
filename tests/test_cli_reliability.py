"""The command line never loses work or computes the wrong thing quietly: every bad value is
named before anything compiles, an interrupted study resumes bit-identical, a finished or foreign
run directory is refused."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException, MissingConfigException

from mtjax.cli import sweep
from mtjax.cli.config import CONF_DIR, build_experiments, register_schema
from mtjax.core.errors import ConfigError


def composed(*overrides: str):
    register_schema()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


# (override, key named in the error): one row per check of the conversion.
BAD = [
    ("advice.rho=[0.5,1.5]", "advice.rho"),
    ("advice.omega=[-0.2]", "advice.omega"),
    ("advice.sigma=[-1.0]", "advice.sigma"),
    ("advice.rho=[]", "advice.rho"),
    ("env.drift_interval=0", "env.drift_interval"),
    ("env.width=0", "env.width"),
    (("env.height=1", "env.width=1", "env.goals=[[0,0]]"), "env.height × env.width"),
    ("env.max_steps=0", "env.max_steps"),
    ("env.goals=[[0,10]]", "env.goals[0]"),
    ("env.random_start=false", "env.start"),  # the default fixed start (0, 0) is a drift goal
    ("env.reward.step=nan", "env.reward.step"),
    ("agent.alpha=0", "agent.alpha"),
    ("agent.gamma=1.5", "agent.gamma"),
    ("agent.eps_start=2", "agent.eps_start"),
    ("agent.eps_decay=0", "agent.eps_decay"),
    ("selection.rule=best", "selection.rule"),
    ("selection.temperature=0", "selection.temperature"),
    ("runs.seeds=0", "runs.seeds"),
    ("runs.episodes=0", "runs.episodes"),
    ("runs.chunk=0", "runs.chunk"),
    ("teachers.episodes=0", "teachers.episodes"),
    ("teachers.profiles.0.goal=[12,0]", "teachers[0].goal"),
    ("teachers.profiles.1.eps_start=1.5", "teachers[1].eps_start"),
    ("teachers.profiles.2.reward.goal=inf", "teachers[2].reward.goal"),
]


@pytest.mark.parametrize(("override", "key"), BAD)
def test_every_bad_value_names_its_key(override, key):
    overrides = ("+exp=drift", *([override] if isinstance(override, str) else override))
    with pytest.raises(ConfigError) as err:
        build_experiments(composed(*overrides), overrides)
    assert err.value.key == key
    assert "is not allowed" in str(err.value)


@pytest.mark.parametrize(
    "override", ["runs.bogus=1", "runs.seeds=many", "agent.alpha=fast", "advice.rho=high"]
)
def test_unknown_keys_and_wrong_types_are_refused_by_the_schema(override):
    with pytest.raises(ConfigCompositionException):
        composed("+exp=drift", override)


def test_an_unknown_experiment_lists_the_known_ones():
    with pytest.raises(MissingConfigException) as err:
        composed("+exp=nope")
    for known in ("drift", "bias", "baseline", "uncertainty", "paper"):
        assert known in str(err.value)


def cli(*args: str, timeout: float = 300, **env_vars: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore", **env_vars}
    cmd = [sys.executable, "-m", "mtjax.sweep", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)


@pytest.mark.e2e
def test_user_errors_exit_non_zero_without_traceback_unless_debug(tmp_path):
    args = ("+exp=drift", "advice.omega=[3]", f"hydra.run.dir={tmp_path}")
    plain = cli(*args)
    assert plain.returncode == 2
    assert plain.stderr.startswith("mtjax: error: advice.omega = 3.0 is not allowed")
    assert "Traceback" not in plain.stderr
    debug = cli(*args, "debug=true")
    assert debug.returncode != 0 and "Traceback" in debug.stderr
    workers = cli("+exp=drift", f"hydra.run.dir={tmp_path}", MTJAX_ANALYSIS_WORKERS="two")
    assert workers.returncode == 2
    assert workers.stderr.startswith("mtjax: error: MTJAX_ANALYSIS_WORKERS = 'two' is not allowed")
    assert "Traceback" not in workers.stderr


SMALL = [
    "+exp=drift",
    "runs.seeds=2",
    "runs.episodes=1000",
    "runs.chunk=10",
    "teachers.episodes=20",
    "advice.rho=[0.5,1.0]",
    "advice.omega=[1.0]",
    "report.figures=false",
]


def _kill_part_way(outdir, min_chunks: int = 3) -> None:
    """Starts the study, SIGKILLs it once a few chunks are on disk."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    cmd = [sys.executable, "-m", "mtjax.sweep", *SMALL, f"hydra.run.dir={outdir}"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    chunks = outdir / "checkpoint" / "drift"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list(chunks.glob("b*_e*-*.npz"))) >= min_chunks:
            proc.send_signal(signal.SIGKILL)
            break
        time.sleep(0.01)
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, "the study ended before it could be interrupted"


@pytest.mark.e2e
def test_killed_study_resumes_bit_identical_and_refuses_other_configs(tmp_path):
    killed, clean = tmp_path / "killed", tmp_path / "clean"
    _kill_part_way(killed)
    assert not (killed / "meta.json").exists()

    other = cli(*SMALL, "runs.seeds=3", f"hydra.run.dir={killed}")
    assert other.returncode == 2 and "runs.seeds: 2 -> 3" in other.stdout + other.stderr

    resumed = cli(*SMALL, f"hydra.run.dir={killed}")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "resuming" in resumed.stdout + resumed.stderr
    assert not (killed / "checkpoint").exists()  # released once the study finished

    sweep.run(composed(*SMALL), clean, SMALL)
    pd.testing.assert_frame_equal(
        pd.read_parquet(killed / "episodes.parquet"), pd.read_parquet(clean / "episodes.parquet")
    )


TINY = [
    "+exp=bias",
    "runs.seeds=2",
    "runs.episodes=4",
    "teachers.episodes=10",
    "advice.rho=[1.0]",
    "advice.omega=[1.0]",
    "report.figures=false",
]


def test_a_finished_run_dir_is_refused_and_fresh_overwrites_it(tmp_path):
    sweep.run(composed(*TINY), tmp_path, TINY)
    first = (tmp_path / "meta.json").stat().st_mtime_ns
    with pytest.raises(ConfigError, match="finished"):
        sweep.run(composed(*TINY), tmp_path, TINY)
    assert (tmp_path / "meta.json").stat().st_mtime_ns == first
    fresh = [*TINY, "runs.fresh=true"]
    sweep.run(composed(*fresh), tmp_path, fresh)
    assert (tmp_path / "meta.json").stat().st_mtime_ns > first


def test_outputs_record_the_jax_version_and_the_config(tmp_path):
    import json

    import jax

    sweep.run(composed(*TINY), tmp_path, TINY)
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert jax.__version__ in json.dumps(meta["environment"])
    assert "runs:" in (tmp_path / "config.yaml").read_text()
