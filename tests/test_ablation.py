"""The ablation experiment: every open reading reaches the params, the comparison logic, and a
tiny end-to-end run through the command line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from hydra import compose, initialize_config_dir

from mtjax.analysis.mechanism import advice_by_episode, leader_share, score_runs, scores_figure
from mtjax.audit.ablation import DEFAULT, Part, changes, parse_parts, runs_of_reading
from mtjax.audit.claims import NOT_COMPARABLE, NOT_REPRODUCED, REPRODUCED
from mtjax.cli.config import CONF_DIR, build_experiments, register_schema

ABLATION = CONF_DIR / "exp" / "ablation.yaml"
TINY = ["runs.seeds=2", "runs.episodes=5", "runs.chunk=5", "teachers.episodes=20"]


@pytest.fixture(scope="module")
def ablation_specs():
    register_schema()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["+exp=ablation"])
    return {s.name: s for s in build_experiments(cfg, ("+exp=ablation",))}


def test_every_reading_reaches_the_params(ablation_specs):
    s = ablation_specs
    assert {"drift", "bias", "baseline", "uncertainty"} <= set(s)
    assert s["drift"].base.agent.random_ties and not s["drift-lowest_ties"].base.agent.random_ties
    assert s["bias-bootstrap"].base.agent.bootstrap_timeout
    assert not s["bias"].base.agent.bootstrap_timeout
    assert s["drift-per_run"].per_run_teachers and not s["drift"].per_run_teachers
    assert s["uncertainty-sigma_episode"].base.advice.sigma_per_episode
    assert s["bias-select_ties"].base.selection.random_ties
    assert not s["bias"].base.selection.random_ties
    assert s["bias-credit_selected"].base.selection.credit_selected
    rules = {
        n: s[n].base.selection.rule.name for n in ("bias", "bias-mean", "bias-ucb", "bias-risk")
    }
    assert rules == {
        "bias": "cumulative",
        "bias-mean": "mean",
        "bias-ucb": "ucb",
        "bias-risk": "risk",
    }
    assert s["bias-softmax"].base.selection.rule.name == "softmax"
    assert all(x.seeds == 50 and x.base.n_episodes == 1000 for x in s.values())


def test_parts_file_names_each_experiment_of_a_reading_once():
    parts = parse_parts(yaml.safe_load(ABLATION.read_text())["parts"])
    keys = [(p.reading, p.exp) for p in parts]
    assert len(keys) == len(set(keys)) == 22
    assert {p.name for p in parts if p.reading == DEFAULT} == {
        "drift",
        "baseline",
        "bias",
        "uncertainty",
    }


def _runs(experiment: str, value: float, n: int = 3) -> pd.DataFrame:
    return pd.DataFrame({"experiment": experiment, "seed": range(n), "mean_return": value})


def test_runs_of_reading_relabels_and_fills_missing_experiments_from_defaults():
    parts = [Part("bias", "bias", ()), Part("drift", "drift", ()), Part("bias-x", "bias", ("a=1",))]
    runs = pd.concat([_runs("bias", 1.0), _runs("drift", 2.0), _runs("bias-x", 3.0)])
    got = runs_of_reading(runs, parts, "a=1")
    assert set(got["experiment"]) == {"bias", "drift"}
    assert got.loc[got["experiment"] == "bias", "mean_return"].eq(3.0).all()
    assert got.loc[got["experiment"] == "drift", "mean_return"].eq(2.0).all()


def test_changes_flags_disjoint_cis_and_flipped_verdicts_only():
    rows = [
        (DEFAULT, "a", 1.0, 0.5, 1.5, REPRODUCED),
        ("r", "a", 1.2, 0.9, 1.6, REPRODUCED),  # overlaps, same verdict: no change
        (DEFAULT, "b", 1.0, 0.5, 1.5, REPRODUCED),
        ("r", "b", 3.0, 2.0, 4.0, REPRODUCED),  # disjoint
        (DEFAULT, "c", 1.0, 0.5, 1.5, REPRODUCED),
        ("r", "c", 1.4, 1.0, 2.0, NOT_REPRODUCED),  # verdict flips
        (DEFAULT, "d", np.nan, np.nan, np.nan, NOT_COMPARABLE),
        ("r", "d", 3.0, 2.0, 4.0, REPRODUCED),  # nothing to compare with
    ]
    table = pd.DataFrame(rows, columns=["reading", "id", "value", "low", "high", "verdict"])
    got = changes(table).set_index("id")
    assert list(got.index) == ["b", "c"]
    assert got.loc["b", "how"] == "CIs disjoint" and got.loc["c", "how"] == "verdict changes"


def test_mechanism_scores_and_advice_of_a_tiny_run(tmp_path: Path):
    result = score_runs({"rule": "cumulative"}, seeds=2, episodes=4, teacher_episodes=20)
    assert result.metrics["scores"].shape == (1, 2, 4, 5)
    share = advice_by_episode(result)
    assert share.shape == (4, 5)
    assert np.allclose(np.nansum(share, axis=1)[np.isfinite(share).any(axis=1)], 1.0)
    assert leader_share(result).sum() == pytest.approx(1.0)
    png = scores_figure({"spec default": result, "again": result}, tmp_path / "m.png")
    assert png.stat().st_size > 10_000


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "MTJAX_ANALYSIS_WORKERS": "2"}  # the audit
    cmd = [sys.executable, "-m", "mtjax.sweep", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env, timeout=600)


def _subset_override() -> str:
    """Three parts of ablation.yaml itself, as a ``parts=[...]`` override."""
    raw = yaml.safe_load(ABLATION.read_text())["parts"]
    keep = [p for p in raw if p["name"] in ("bias", "bias-risk", "bias-select_ties")]
    items = []
    for p in keep:
        ov = ",".join(f"'{o}'" for o in p.get("overrides", []))
        items.append(f"{{name:{p['name']},exp:{p['exp']},overrides:[{ov}]}}")
    return f"parts=[{','.join(items)}]"


@pytest.mark.e2e
def test_ablation_parts_run_end_to_end_through_the_cli(tmp_path: Path):
    out = tmp_path / "run"
    grid = ["advice.rho=[0.6,1.0]", "advice.omega=[0.6,1.0]", "report.figures=false"]
    done = _cli(
        "+exp=ablation", _subset_override(), *TINY, *grid, f"hydra.run.dir={out}", cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr[-3000:]
    runs = pd.read_csv(out / "runs.csv")
    assert set(runs["experiment"]) == {"bias", "bias-risk", "bias-select_ties"}
    text = (out / "report.md").read_text()
    assert "## Claims vs measured" in text and "## Open readings (ablation)" in text
    assert "| `selection=risk` |" in text and "| `selection.random_ties=true` |" in text
