"""The command line: every exp config composes into the spec's experiments, every option reaches
the params, bad values are refused, and tiny end-to-end runs write every documented output."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException

from mtjax.analysis.info import ExperimentInfo, reference
from mtjax.analysis.tables import (
    CONFIG_KEYS,
    DEFAULT_KEYS,
    learning_curve,
    present_keys,
    teacher_columns,
)
from mtjax.audit import report as audit_report
from mtjax.audit.context import bias_profiles_context
from mtjax.cli import pipeline, report, sweep
from mtjax.cli.config import CONF_DIR, build_experiments, register_schema
from mtjax.core.errors import ConfigError
from mtjax.engine import io
from mtjax.engine.compile_cache import ENV, MIN_COMPILE_ENV
from mtjax.engine.rollout import RANDOM_STREAM
from mtjax.engine.study import run_grid

EXPS = sorted(p.stem for p in (CONF_DIR / "exp").glob("*.yaml"))
TINY = [
    "runs.seeds=2",
    "runs.episodes=5",
    "runs.chunk=5",
    "teachers.episodes=20",
    "advice.rho=[0.5,1.0]",
    "advice.omega=[0.5,1.0]",
    "advice.sigma=[0.0,1.0]",
]
FILES = ["episodes.parquet", "runs.csv", "summary.csv", "stats.json", "report.md"]
FILES += ["config.yaml", "meta.json"]
EPISODE_COLS = [*CONFIG_KEYS, "seed", "episode", "return", "success", "length", "advised"]
RUN_COLS = [*CONFIG_KEYS, "seed", "mean_return", "success_rate", "mean_length", "advised_share"]
SUMMARY_COLS = [*CONFIG_KEYS, "n_runs", "mean_return", "std_return", "success_rate"]
SUMMARY_COLS += ["std_success", "mean_length", "recovery_episodes"]


def composed(*overrides: str):
    register_schema()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def specs(*overrides: str):
    return build_experiments(composed(*overrides), overrides)


def test_every_exp_matches_the_spec_table():
    assert {"drift", "bias", "baseline", "uncertainty", "paper"} <= set(EXPS)
    got = {s.name: s for s in specs("+exp=paper")}
    assert list(got) == ["drift", "bias", "baseline", "uncertainty"]
    for s in got.values():
        assert (s.seeds, s.base.n_episodes, s.teacher_episodes) == (50, 1000, 1000)
        assert not s.per_run_teachers
    grid = [0.2, 0.4, 0.6, 0.8, 1.0]
    for name, rule in (("drift", "goal"), ("bias", "cumulative")):
        assert got[name].axes == {"rho": grid, "omega": grid, "sigma": [0.0]}
        assert got[name].base.selection.rule.name == rule
        assert got[name].teachers.n_teachers == 5
    assert got["drift"].info.drifts and not got["bias"].info.drifts
    assert got["baseline"].info.is_baseline and not got["drift"].info.is_baseline
    assert got["bias"].info.teachers[4] == "T4 conservative"
    assert got["bias"].info.scored and not got["drift"].info.scored
    assert got["bias"].constants["drift_interval"] == 0
    assert got["drift"].constants["drift_interval"] == 10
    assert got["baseline"].teachers is None and got["baseline"].constants["rho"] == 0.0
    assert got["uncertainty"].axes["sigma"] == [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    assert got["uncertainty"].n_configs == 7
    bias = got["bias"].teachers
    np.testing.assert_allclose(bias.reward.goal, [100, 10, 10, 10, 5])
    np.testing.assert_allclose(bias.eps_start, [0.10, 0.15, 0.20, 0.25, 0.30])
    assert not bias.random_start and tuple(map(tuple, bias.start.tolist()))[3] == (3, 3)
    # every other exp file composes on its own too (ablation's 22 parts: tests/test_ablation.py)
    for name in sorted(set(EXPS) - {"paper", "ablation"}):
        assert specs(f"+exp={name}")


def test_every_option_reaches_the_params():
    (s,) = specs(
        "+exp=bias",
        "agent.random_ties=false",
        "agent.bootstrap_timeout=true",
        "agent.alpha=0.3",
        "agent.gamma=0.5",
        "agent.eps_start=0.4",
        "agent.eps_final=0.05",
        "agent.eps_decay=0.9",
        "selection=ucb",
        "selection.ucb_c=2.5",
        "selection.random_ties=true",
        "selection.credit_selected=true",
        "advice.sigma_per_episode=true",
        "teachers.per_run=true",
        "env.random_start=false",
        "env.start=[1,2]",
        "env.height=12",
        "env.width=11",
        "env.max_steps=30",
        "env.reward.timeout=-5",
        "env.goals=[[5,6]]",
        "runs.seed=7",
    )
    p = s.base
    assert not p.agent.random_ties and p.agent.bootstrap_timeout
    np.testing.assert_allclose(
        [p.agent.alpha, p.agent.gamma, p.agent.eps_start, p.agent.eps_final, p.agent.eps_decay],
        [0.3, 0.5, 0.4, 0.05, 0.9],
    )
    assert (p.selection.rule.name, p.selection.random_ties, p.selection.credit_selected) == (
        "ucb",
        True,
        True,
    )
    assert float(p.selection.ucb_c) == 2.5
    assert p.advice.sigma_per_episode and s.per_run_teachers and s.seed == 7
    assert not p.env.random_start and p.env.start.tolist() == [1, 2]
    assert (p.env.height, p.env.width, p.env.max_steps) == (12, 11, 30)
    assert float(p.env.reward.timeout) == -5.0 and p.goals.tolist() == [[5, 6]]
    (d,) = specs("+exp=drift", "env.drift_interval=5", "selection=softmax")
    assert int(d.base.drift_interval) == 5 and d.constants["drift_interval"] == 5
    assert d.base.selection.rule.name == "softmax"


@pytest.mark.parametrize(
    "override",
    ["runs.bogus=1", "runs.seeds=many", "agent.random_ties=maybe", "teachers=nobody"],
)
def test_unknown_keys_and_wrong_types_are_refused(override):
    with pytest.raises(ConfigCompositionException):
        composed("+exp=drift", override)


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("advice.rho=[0.5,1.5]", "advice.rho"),
        ("advice.omega=[]", "advice.omega"),
        ("selection.rule=best", "selection.rule"),
        ("runs.seeds=0", "runs.seeds"),
        ("env.goals=[[0,10]]", "env.goals[0]"),
    ],
)
def test_values_out_of_range_name_their_key(override, key):
    with pytest.raises(ConfigError) as err:
        specs("+exp=drift", override)
    assert err.value.key == key


def test_parts_compose_with_the_command_line_and_their_own_overrides():
    variant = "{name:bias_ties,exp:bias,overrides:['selection.random_ties=true','runs.seeds=3']}"
    got = specs("+exp=paper", f"parts=[baseline,{variant}]", "runs.seeds=4")
    assert [s.name for s in got] == ["baseline", "bias_ties"]
    base, ties = got
    assert base.seeds == 4 and ties.seeds == 3  # the part's own setting wins
    assert ties.base.selection.random_ties and ties.base.selection.rule.name == "cumulative"
    assert ties.constants["experiment"] == "bias_ties"
    assert "selection.random_ties=true" in ties.overrides


def test_parts_must_be_well_formed():
    with pytest.raises(ConfigError):
        specs("+exp=paper", "parts=[bias,bias]")
    with pytest.raises(ConfigError):
        specs("+exp=paper", "parts=[paper]")


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    def fail(path):
        path.write_text("half")
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        io.write_with(tmp_path / "runs.csv", fail)
    assert list(tmp_path.iterdir()) == []
    io.write_text(tmp_path / "a.md", "whole")
    assert [p.name for p in tmp_path.iterdir()] == ["a.md"]


def test_the_audit_runs_when_its_result_is_asked_for_and_ends_the_report(monkeypatch, tmp_path):
    calls = []

    def fake(outdir, runs, context):
        calls.append(context)
        return "## Claims vs measured"

    monkeypatch.setattr(audit_report, "audit_markdown", fake)
    monkeypatch.setattr(report, "SECTIONS", (lambda inputs: "# Study",))
    inputs = report.ReportInputs("paper", Path("."), (), None, None, {}, {}, ())
    assert report.build_report(inputs) == "# Study\n"
    audited = report.start_audit(tmp_path, pd.DataFrame())  # no workers: at result(), here
    assert calls == []
    assert report.build_report(inputs, audit=audited.result()).endswith("## Claims vs measured\n")
    assert calls == [bias_profiles_context()]  # computed by the caller: workers never touch JAX


def check_outputs(outdir: Path, experiments: set[str]) -> None:
    """Every output exists, tables have their columns, one row per run or configuration."""
    for name in FILES:
        assert (outdir / name).is_file(), name
    assert not list(outdir.glob(".*.tmp*")) and not list(outdir.glob(".*episodes*"))
    episodes = pd.read_parquet(outdir / "episodes.parquet")
    runs = pd.read_csv(outdir / "runs.csv")
    summary = pd.read_csv(outdir / "summary.csv")
    assert set(episodes["experiment"]) == set(runs["experiment"]) == experiments
    for frame, cols in ((episodes, EPISODE_COLS), (runs, RUN_COLS), (summary, SUMMARY_COLS)):
        assert set(cols) <= set(frame.columns)
    keys = present_keys(runs, DEFAULT_KEYS)  # the strategies' keys only where they were set
    assert len(runs) == len(episodes.groupby([*keys, "seed"], dropna=False))
    assert len(summary) == len(runs.groupby(keys, dropna=False))
    assert (summary["n_runs"] == 2).all()
    shares = runs[teacher_columns(runs, "share_T")]
    advised = runs["advised"] > 0
    np.testing.assert_allclose(shares[advised].sum(axis=1), 1.0)
    assert shares[~advised].isna().all().all()
    stats = json.loads((outdir / "stats.json").read_text())
    assert set(stats) == experiments
    meta = json.loads((outdir / "meta.json").read_text())
    assert set(meta["experiments"]) == experiments and meta["wall_s"]["compile_run"] > 0
    assert meta["environment"]["random_stream"] == RANDOM_STREAM and meta["environment"]["mtjax"]
    infos = [ExperimentInfo.from_dict(e["info"]) for e in meta["experiments"].values()]
    assert {i.name for i in infos} == experiments
    text = (outdir / "report.md").read_text()
    for png in (outdir / "figures").glob("*.png"):
        assert png.stat().st_size > 10_000 and f"figures/{png.name}" in text


def figure_names(outdir: Path) -> set[str]:
    return {p.stem for p in (outdir / "figures").glob("*.png")}


def cli(*args: str, cwd: Path, **env_vars: str | None) -> subprocess.CompletedProcess:
    """``python -m mtjax.cli.sweep *args``; ``env_vars`` set variables (None: unset one)."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore", **env_vars}
    env = {k: v for k, v in env.items() if v is not None}
    cmd = [sys.executable, "-m", "mtjax.sweep", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env, timeout=300)


@pytest.mark.e2e
def test_cli_runs_bias_into_the_run_dir(tmp_path):
    out = tmp_path / "run"
    done = cli("+exp=bias", *TINY, f"hydra.run.dir={out}", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    check_outputs(out, {"bias"})
    assert figure_names(out) == {"selection_bias", "heatmap_bias"}
    assert str(out) in done.stdout and "bias" in done.stdout


@pytest.mark.e2e
def test_cli_refuses_a_bad_value_in_one_line(tmp_path):
    done = cli("+exp=bias", "advice.rho=[2.0]", f"hydra.run.dir={tmp_path}", cwd=tmp_path)
    assert done.returncode == 2
    assert "advice.rho = 2.0 is not allowed" in done.stdout + done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.e2e
def test_the_compile_cache_is_filled_then_read_and_changes_no_result(tmp_path):
    cache = tmp_path / "cache"
    args = ["+exp=baseline", *TINY, "report.figures=false"]
    # cache every program, however fast this machine compiles; runs.compile_cache decides
    # where, not the suite's own cache directory (conftest), which would win over it
    every = {MIN_COMPILE_ENV: "0", ENV: None}

    def run(name: str, where: str) -> None:
        done = cli(
            *args,
            f"runs.compile_cache={where}",
            f"hydra.run.dir={tmp_path / name}",
            cwd=tmp_path,
            **every,
        )
        assert done.returncode == 0, done.stderr[-3000:]

    run("a", str(cache))
    entries = {p: p.stat().st_mtime_ns for p in cache.rglob("*") if p.is_file()}
    assert entries
    run("b", str(cache))
    assert {p: p.stat().st_mtime_ns for p in entries} == entries  # read, not compiled again
    run("c", "null")
    want = pd.read_parquet(tmp_path / "a" / "episodes.parquet")
    for name in ("b", "c"):
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / name / "episodes.parquet"), want)


@pytest.mark.e2e
def test_multirun_writes_one_result_set_per_drift_interval_with_its_figures(tmp_path):
    sweep_dir = tmp_path / "multi"
    args = ["-m", "+exp=drift", "env.drift_interval=5,10", *TINY]
    done = cli(*args, f"hydra.sweep.dir={sweep_dir}", cwd=tmp_path, MTJAX_ANALYSIS_WORKERS="2")
    assert done.returncode == 0, done.stderr[-3000:]
    taus = set()
    for job in ("0", "1"):  # the second job in the same process, its analysis workers anew
        check_outputs(sweep_dir / job, {"drift"})
        assert {"selection_drift", "heatmap_drift"} <= figure_names(sweep_dir / job)
        taus |= set(pd.read_csv(sweep_dir / job / "summary.csv")["drift_interval"])
    assert taus == {5, 10}


@pytest.mark.e2e
@pytest.mark.parametrize("exp", ["drift", "baseline", "uncertainty", "paper"])
def test_each_exp_end_to_end_in_process(exp, tmp_path):
    overrides = [f"+exp={exp}", *TINY, "report.audit=false"]
    study = sweep.run(composed(*overrides), tmp_path, overrides)
    names = {s.name for s in study.specs}
    check_outputs(tmp_path, names)
    figs = figure_names(tmp_path)
    if "drift" in names:
        assert {"selection_drift", "heatmap_drift", "trajectories_drift"} <= figs
    if "uncertainty" in names:
        assert "sigma_uncertainty" in figs
    if "baseline" in names:
        assert "baseline_curve_baseline" in figs
        runs = pd.read_csv(tmp_path / "runs.csv")
        base = runs[runs["experiment"] == "baseline"]
        assert (base["rho"] == 0).all() and (base["advised"] == 0).all()
    if exp == "paper":
        assert names == {"drift", "bias", "baseline", "uncertainty"}
        assert math.isfinite(study.stats["drift"]["cohens_d"]["d"])
    assert "best config" in sweep.summary_text(study)


@pytest.mark.e2e
def test_pipeline_teachers_are_those_run_grid_would_train(tmp_path):
    (spec,) = specs("+exp=bias", *TINY)
    episodes, times = pipeline.run_experiment(spec, tmp_path)
    direct = run_grid(
        spec.base,
        spec.axes,
        seeds=spec.seeds,
        seed=spec.seed,
        teachers=spec.teachers,
        teacher_episodes=spec.teacher_episodes,
        chunk=spec.chunk,
    )
    pd.testing.assert_frame_equal(episodes, direct.to_dataframe(**spec.constants))
    assert times["teacher_training_s"] > 0 and times["compile_run_s"] >= times["compile_s"]


def test_concat_episodes_gives_absent_teachers_zero_int_counts():
    advised = pd.DataFrame(
        {"experiment": ["drift"] * 2, "advised_T0": [3, 1], "advised_T1": [0, 2]}
    )
    alone = pd.DataFrame({"experiment": ["baseline"] * 3})
    both = pipeline.concat_episodes(
        [advised.astype({"advised_T0": "int32", "advised_T1": "int32"}), alone]
    )
    assert list(both.columns) == ["experiment", "advised_T0", "advised_T1"]
    assert both["advised_T0"].tolist() == [3, 1, 0, 0, 0]
    assert both["advised_T1"].tolist() == [0, 2, 0, 0, 0]
    assert (both.dtypes[["advised_T0", "advised_T1"]] == "int32").all()


def _episodes(experiment: str, n_teachers: int, seeds: int = 3, n: int = 12) -> pd.DataFrame:
    """An engine-like frame: runs one after another, each in episode order."""
    rng = np.random.default_rng(len(experiment))
    rows = seeds * 2 * n
    frame = pd.DataFrame(
        {
            "experiment": experiment,
            "drift_interval": 4,
            "rho": np.repeat([0.5, 1.0], seeds * n),
            "omega": np.nan if n_teachers == 0 else 1.0,
            "sigma": np.nan if n_teachers == 0 else 0.0,
            "seed": np.tile(np.repeat(np.arange(seeds), n), 2),
            "episode": np.tile(np.arange(n), 2 * seeds),
            "return": rng.normal(size=rows).astype(np.float32),
            "success": rng.random(rows) < 0.5,
            "length": rng.integers(1, 100, rows).astype(np.int32),
        }
    )
    advised = rng.integers(0, 5, (rows, n_teachers)).astype(np.int32)
    for i in range(n_teachers):
        frame[f"advised_T{i}"] = advised[:, i]
    frame.insert(10, "advised", advised.sum(axis=1).astype(np.int32))
    return frame


STUDY_FRAMES = [("drift", 3), ("bias", 5), ("baseline", 0)]  # run order, not name order


def no_concatenation(*args, **kwargs):
    raise AssertionError("the frames were copied into one")


def test_run_tables_of_experiment_frames_equal_the_run_table_of_them_all(monkeypatch):
    frames = [_episodes(name, n) for name, n in STUDY_FRAMES]
    whole = pipeline.run_table(pipeline.concat_episodes(frames))
    assert list(whole["experiment"].unique()) == ["baseline", "bias", "drift"]
    aligned = pipeline.align_episodes(frames)
    assert all(list(f.columns) == list(aligned[0].columns) for f in aligned)
    with monkeypatch.context() as m:
        m.setattr(pipeline, "concat_episodes", no_concatenation)
        per_frame = pipeline.study_runs(aligned)
    pd.testing.assert_frame_equal(per_frame, whole, check_exact=True)
    drift = aligned[0]
    split = [drift.iloc[:36], *aligned[1:], drift.iloc[36:]]  # drift in two frames
    pd.testing.assert_frame_equal(pipeline.study_runs(split), whole, check_exact=True)
    unlike = [aligned[0].astype({"length": "int64"}), *aligned[1:]]
    pd.testing.assert_frame_equal(
        pipeline.study_runs(unlike), pipeline.run_table(pipeline.concat_episodes(unlike))
    )


def test_run_tables_made_beside_the_run_are_kept_only_where_aligning_added_no_teacher(
    monkeypatch,
):
    frames = [_episodes(name, n) for name, n in [("drift", 5), ("bias", 3), ("baseline", 0)]]
    made = [(f, pipeline.run_table(f)) for f in frames]
    aligned, tables = pipeline.aligned_runs(made)
    assert tables[0] is made[0][1] and tables[1] is None and tables[2] is None
    whole = pipeline.run_table(pipeline.concat_episodes(frames))
    calls = []
    run_table = pipeline.run_table
    monkeypatch.setattr(pipeline, "run_table", lambda f: calls.append(len(f)) or run_table(f))
    pd.testing.assert_frame_equal(pipeline.study_runs(aligned, tables), whole, check_exact=True)
    assert calls == [len(frames[1]), len(frames[2])]  # drift's table was not made again


def test_frames_written_to_parquet_read_back_as_their_concatenation(tmp_path, monkeypatch):
    aligned = pipeline.align_episodes([_episodes(name, n) for name, n in STUDY_FRAMES])
    with monkeypatch.context() as m:
        m.setattr(pd, "concat", no_concatenation)
        path = io.write_parquet(tmp_path / "episodes.parquet", aligned)
    back = pd.read_parquet(path)
    pd.testing.assert_frame_equal(back, pipeline.concat_episodes(aligned), check_exact=True)
    assert back.dtypes.equals(aligned[0].dtypes)
    unlike = [aligned[0].astype({"length": "float64"}), *aligned[1:]]  # concatenated first
    back = pd.read_parquet(io.write_parquet(tmp_path / "unlike.parquet", unlike))
    pd.testing.assert_frame_equal(back, pd.concat(unlike, ignore_index=True), check_exact=True)


def test_the_figure_plan_follows_the_experiments_facts():
    got = {s.name: s for s in specs("+exp=paper")}
    stems = {name: [stem for stem, _ in report._figure_plan(s, None)] for name, s in got.items()}
    assert stems["drift"] == ["selection", "heatmap", "trajectories"]
    assert stems["bias"] == ["selection", "heatmap"]  # one fixed goal: no trajectories
    assert stems["baseline"] == ["baseline_curve"]  # no teachers
    assert stems["uncertainty"] == ["selection", "sigma"]
    counts = {f"advised_T{i}": [i + 1] for i in range(5)}
    runs = pd.DataFrame({"experiment": ["bias"], **counts})
    draw = dict(report._figure_plan(got["bias"], None))["selection"]
    ax = draw(None, None, None, runs).axes[0]  # no path: the Figure itself
    names = [t.get_text() for t in ax.get_xticklabels()]
    assert names == list(got["bias"].teachers.names)
    assert ax.get_legend().get_texts()[0].get_text() == "T0 high reward, r_goal=100, r_step=-0.1"


def test_the_learning_curves_are_computed_for_the_drawn_configurations_only():
    got = {s.name: s for s in specs("+exp=paper")}
    infos = [s.info for s in got.values()]
    baselines = {i.name: getattr(reference(i, infos), "name", None) for i in infos}
    plans = {n: report._figure_plan(s, baselines[n]) for n, s in got.items()}
    drift = _episodes("drift", 3)
    other = drift.assign(omega=0.5, **{"return": drift["return"] - 1})
    frames = [pd.concat([drift, other], ignore_index=True), _episodes("baseline", 0)]
    whole = pipeline.concat_episodes(frames)
    summary = pipeline.summary_table(pipeline.run_table(whole))
    wanted = report._curves_wanted(plans, baselines, summary)
    assert wanted["baseline"] is None and len(wanted["drift"]) == 3 and len(wanted) == 2
    rows = report._rows_of(frames, wanted)
    drawn = rows.loc[rows["experiment"] == "drift", ["rho", "omega"]].drop_duplicates()
    assert len(drawn) == 3 < len(whole[["rho", "omega"]].drop_duplicates())  # of 4
    assert (rows["experiment"] == "baseline").sum() == len(frames[1])
    full = learning_curve(whole)
    picked = set(drawn.itertuples(index=False))
    pairs = zip(full["rho"], full["omega"], strict=True)
    keep = full["experiment"].eq("baseline") | pd.Series([p in picked for p in pairs])
    pd.testing.assert_frame_equal(
        learning_curve(rows), full[keep].reset_index(drop=True), check_exact=True
    )


def test_leave_ends_the_process_at_once_with_its_output_flushed():
    code = "from mtjax.cli.sweep import leave; print('done', end=''); leave(); print('after')"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout == "done"


def test_leave_returns_while_another_thread_still_runs():
    import threading

    release = threading.Event()
    busy = threading.Thread(target=release.wait)
    busy.start()
    try:
        assert sweep.leave() is None  # returned: the process is still here
    finally:
        release.set()
        busy.join()
