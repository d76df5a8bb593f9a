"""How the bias study's selection locks in: teacher scores and advice over the first episodes.

For each reading of the selection rule (tie-breaking, credit rule, or another rule) this runs a
few bias-experiment runs for a few dozen episodes with :func:`mtjax.run_grid` and draws, per
reading, each teacher's score ``C_i`` at every episode's end in one run and the share of the
advised steps each teacher gave, averaged over runs, per episode.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from mtjax.core.qlearning import agent_params
from mtjax.core.selection import selection_params
from mtjax.core.teachers import bias_profiles
from mtjax.engine.presets import bias_run
from mtjax.engine.results import GridResult
from mtjax.engine.study import run_grid

COLOURS = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7")

# Reading name -> keyword arguments of selection_params (rule first) and agent_params.
READINGS: dict[str, dict] = {
    "spec default (cumulative, lowest-index ties, credit advised)": {"rule": "cumulative"},
    "selection.random_ties=true": {"rule": "cumulative", "random_ties": True},
    "selection.credit_selected=true": {"rule": "cumulative", "credit_selected": True},
    "agent.random_ties=false": {"rule": "cumulative", "agent": {"random_ties": False}},
    "selection.rule=mean": {"rule": "mean"},
    "selection.rule=softmax": {"rule": "softmax"},
    "selection.rule=ucb": {"rule": "ucb"},
    "selection.rule=risk": {"rule": "risk"},
}


def score_runs(
    reading: Mapping,
    *,
    rho: float = 1.0,
    omega: float = 1.0,
    seeds: int = 8,
    episodes: int = 50,
    teacher_episodes: int = 1000,
    seed: int = 0,
) -> GridResult:
    """Bias-experiment runs of one reading, for a few episodes.

    Args:
        reading: ``rule`` and other :func:`mtjax.core.selection.selection_params` keywords, and
            optionally ``agent``: keywords of :func:`mtjax.core.qlearning.agent_params`.
        rho, omega: the advice configuration.
        seeds: runs.
        episodes: episodes per run.
        teacher_episodes: training episodes per teacher.
        seed: experiment seed (teachers and runs).

    Returns:
        The :class:`GridResult`, one configuration.
    """
    reading = dict(reading)
    agent = agent_params(**reading.pop("agent", {}))
    base = bias_run(n_episodes=episodes, selection=selection_params(**reading), agent=agent)
    return run_grid(
        base,
        {"rho": [rho], "omega": [omega]},
        seeds=seeds,
        seed=seed,
        teachers=bias_profiles(),
        teacher_episodes=teacher_episodes,
    )


def advice_by_episode(result: GridResult) -> np.ndarray:
    """(n_episodes, n_teachers) share of each teacher in the advised steps of an episode.

    Pooled over the runs of the first configuration; NaN for episodes without advice.
    """
    advised = result.metrics["advised"][0].sum(axis=0).astype(float)  # episodes × teachers
    total = advised.sum(axis=1, keepdims=True)
    return np.divide(advised, total, out=np.full_like(advised, np.nan), where=total > 0)


def leader_share(result: GridResult) -> np.ndarray:
    """(n_teachers,) share of runs whose largest advised total over the run is each teacher's."""
    totals = result.metrics["advised"][0].sum(axis=1)  # seeds × teachers
    return np.bincount(totals.argmax(axis=1), minlength=totals.shape[1]) / totals.shape[0]


def scores_figure(results: Mapping[str, GridResult], path: str | Path, names=None) -> Path:
    """Per reading: C_i of run 0 by episode (top) and the advice share by episode (bottom).

    Args:
        results: Reading name to its :class:`GridResult`.
        path: PNG to write.
        names: Teacher display names (default the results' own).

    Returns:
        The path written.
    """
    n, ncols = len(results), min(4, len(results))
    nrows = -(-n // ncols)
    fig = Figure(figsize=(3.2 * ncols, 4.6 * nrows), layout="constrained")
    axes = fig.subplots(2 * nrows, ncols, squeeze=False, sharex=True)
    for j, (reading, result) in enumerate(results.items()):
        top, bottom = axes[2 * (j // ncols), j % ncols], axes[2 * (j // ncols) + 1, j % ncols]
        names = names or result.teacher_names
        scores = result.metrics["scores"][0, 0]  # episodes × teachers
        share = advice_by_episode(result)
        episodes = np.arange(1, scores.shape[0] + 1)
        for i in range(scores.shape[1]):
            label = names[i] if j == 0 else None
            top.plot(episodes, scores[:, i], color=COLOURS[i % 5], lw=1.4, label=label)
            bottom.plot(episodes, 100 * share[:, i], color=COLOURS[i % 5], lw=1.4)
        top.set_yscale("symlog", linthresh=1.0)
        top.set_title(reading.replace(" (", "\n("), fontsize=9)
        top.set_ylabel("C_i, run 0 (symlog)", fontsize=8)
        bottom.set_ylabel(f"% of advice, {result.n_seeds} runs", fontsize=8)
        bottom.set_xlabel("episode", fontsize=8)
        bottom.set_ylim(-2, 102)
    for j in range(n, nrows * ncols):
        axes[2 * (j // ncols), j % ncols].set_visible(False)
        axes[2 * (j // ncols) + 1, j % ncols].set_visible(False)
    fig.legend(loc="outside lower center", ncols=5, fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def mechanism(
    path: str | Path, readings: Mapping[str, Mapping] | None = None, **kw
) -> tuple[Path, dict[str, np.ndarray]]:
    """Runs every reading and draws :func:`scores_figure`.

    Args:
        path: PNG to write.
        readings: Reading name to its keywords (default :data:`READINGS`).
        **kw: Passed to :func:`score_runs`.

    Returns:
        The figure's path and, per reading, :func:`leader_share` of its runs.
    """
    results = {name: score_runs(r, **kw) for name, r in (readings or READINGS).items()}
    return scores_figure(results, path), {k: leader_share(v) for k, v in results.items()}
