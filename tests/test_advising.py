"""The advising study: its tables and figures from known runs, and +exp=advising end to end."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from mtjax.analysis import advising as adv

INF = float("inf")
PARTS = {
    "d-always": adv.Part("always", "drift"),
    "d-mistake": adv.Part("mistake", "drift"),
    "b-always": adv.Part("always", "bias"),
    "b-mistake": adv.Part("mistake", "bias"),
}


def known_runs(n_seeds: int = 40) -> pd.DataFrame:
    """Per-run mean returns: mistake beats always by 2 at B = 100 (paired noise), ties at ∞."""
    rng = np.random.default_rng(0)
    noise = {(s, b): rng.normal(0, 1, n_seeds) for s in ("drift", "bias") for b in (100.0, INF)}
    rows = []
    for exp, part in PARTS.items():
        for budget in (100.0, INF):
            noise_of = noise[part.setting, budget]  # paired: the same seeds' noise
            for seed in range(n_seeds):
                lead = 2.0 if part.strategy == "mistake" and budget == 100.0 else 0.0
                rows.append(
                    {
                        "experiment": exp,
                        "rho": 0.8,
                        "omega": 0.8,
                        "budget": budget,
                        "seed": seed,
                        "mean_return": 5.0 + lead + 0.1 * noise_of[seed] + 0.01 * seed,
                        "advised": min(budget, 300.0),
                        "budget_spent_episode": 7.0 if budget == 100.0 else np.nan,
                        "share_T0": 0.25,
                        "share_T1": 0.75,
                    }
                )
    return pd.DataFrame(rows)


def test_budget_table_means_and_cis_bracket_the_known_values():
    table = adv.budget_table(known_runs(), PARTS, n_resamples=500)
    assert list(table["where"].unique()) == ["drift ρ=0.8 ω=0.8", "bias ρ=0.8 ω=0.8"]
    row = table[(table["strategy"] == "mistake") & (table["budget"] == 100.0)].iloc[0]
    assert row["n_runs"] == 40 and 6.5 < row["mean_return"] < 7.6
    assert row["ci_low"] < row["mean_return"] < row["ci_high"]
    assert row["spent_out"] == 1.0
    assert (table[table["budget"] == INF]["spent_out"] == 0.0).all()


def test_paired_differences_and_winners_find_the_planted_lead():
    runs = known_runs()
    diffs = adv.paired_differences(runs, PARTS, n_resamples=500)
    at_100 = diffs[diffs["budget"] == 100.0]
    assert (at_100["verdict"] == "better").all()
    np.testing.assert_allclose(at_100["difference"], 2.0, atol=0.2)
    assert (diffs[diffs["budget"] == INF]["verdict"] == "no difference").all()
    winners = adv.winners(runs, PARTS, n_resamples=500)
    lead = winners[winners["budget"] == 100.0]
    assert (lead["winner"] == "mistake").all() and lead["clear"].all()
    np.testing.assert_allclose(lead["lead"], 2.0, atol=0.2)
    assert not winners[winners["budget"] == INF]["clear"].any()  # a tie is no lead


def test_budget_figure_draws_the_table():
    table = adv.budget_table(known_runs(), PARTS, n_resamples=200)
    fig = adv.budget_figure(table)
    assert len(fig.axes) == 2
    for ax, where in zip(fig.axes, ["drift ρ=0.8 ω=0.8", "bias ρ=0.8 ω=0.8"], strict=True):
        assert ax.get_title() == where
        for line in ax.get_lines():
            rows = table[(table["where"] == where) & (table["strategy"] == line.get_label())]
            np.testing.assert_allclose(line.get_ydata(), rows.sort_values("budget")["mean_return"])
            assert line.get_xdata()[-1] == 1000.0  # ∞ drawn one decade past the largest budget


def test_the_advising_experiment_is_five_strategies_by_four_settings():
    from hydra import compose, initialize_config_dir

    from mtjax.cli.config import CONF_DIR, build_experiments, register_schema

    register_schema()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        specs = build_experiments(
            compose("config", overrides=["+exp=advising"]), ("+exp=advising",)
        )
    assert len(specs) == 20
    cells = {
        (
            s.base.advice.rule.name,
            bool(s.constants["drift_interval"]),
            s.axes["rho"][0],
            s.axes["omega"][0],
        )
        for s in specs
    }
    assert len(cells) == 20
    for s in specs:
        assert s.axes["budget"] == [100.0, 500.0, 2000.0, 10000.0, INF]
        assert [s.axes["rho"], s.axes["omega"]] in ([[0.8], [0.8]], [[1.0], [0.6]])
        assert s.seeds == 50 and s.base.n_episodes == 1000


THREE_PARTS = (
    "parts=[{name:d-always,exp:drift,overrides:['advice.strategy=always']},"
    "{name:d-mistake,exp:drift,overrides:['advice.strategy=mistake']},"
    "{name:b-always,exp:bias,overrides:['advice.strategy=always']}]"
)


@pytest.mark.e2e
@pytest.mark.slow
def test_advising_outputs_end_to_end(tmp_path):
    """Three parts of the study (its composition is tested above) through the command line."""
    out = tmp_path / "adv"
    cmd = [
        sys.executable,
        "-m",
        "mtjax.sweep",
        "+exp=advising",
        THREE_PARTS,
        "runs=smoke",
        "runs.seeds=2",
        "runs.episodes=12",
        "teachers.episodes=40",
        "advice.rho=[1.0]",
        "advice.omega=[0.8]",
        "advice.budget=[30,inf]",
        f"hydra.run.dir={out}",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ), timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    runs = pd.read_csv(out / "runs.csv")
    assert set(runs["budget"]) == {30, INF}
    assert set(runs["experiment"]) == {"d-always", "d-mistake", "b-always"}
    spent = runs[runs["budget"] == 30]
    assert (spent["advised"] <= 30).all() and "budget_spent_episode" in runs
    episodes = pd.read_parquet(out / "episodes.parquet", columns=["offered", "budget_left"])
    assert (episodes["budget_left"] >= 0).all()
    for name in ("advising_budget", "advising_spent", "advising_selection"):
        assert (out / "figures" / f"{name}.png").is_file()
    report = (out / "report.md").read_text()
    assert "## Advising strategies" in report and "### Against the literature" in report
    assert "`mistake` against early advising (`always`) at equal finite budget" in report


def test_a_strategy_that_does_not_exist_is_one_line_and_exit_2(tmp_path):
    cmd = [sys.executable, "-m", "mtjax.sweep", "+exp=drift", "advice.strategy=sometimes"]
    cmd.append(f"hydra.run.dir={tmp_path / 'x'}")
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip().startswith("mtjax: error: advice.strategy = 'sometimes'")
    assert "Traceback" not in done.stderr
