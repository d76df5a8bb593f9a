"""The advising-strategies study: which strategy wins at which budget, its figures and report.

Input is the study's run table (:func:`mtjax.analysis.tables.run_table`, a ``budget`` column) and
its episodes, with each part's strategy and setting told by the caller (``Part``), never read
from part names. A *setting* is one experiment (drift or bias) at one (ρ, ω); within a setting the
strategies ran on the same seeds with the same random numbers (budgets and thresholds are not
folded into run keys), so they are compared on paired runs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from scipy import stats as sps

from mtjax.analysis.figures import DPI, OKABE_ITO
from mtjax.analysis.tables import SHARE_PREFIX, teacher_columns
from mtjax.core.advice import STRATEGIES

BASELINE_STRATEGY = "always"  # early advising under a budget: what the others are measured against
CONFIDENCE = 0.95


class Part(NamedTuple):
    """What the analysis needs to know of one part of the study."""

    strategy: str  # the advising strategy of every run of the part
    setting: str  # the experiment it ran under, e.g. "drift" or "bias"


def _tagged(frame: pd.DataFrame, parts: Mapping[str, Part]) -> pd.DataFrame:
    """The rows of the study's parts, with their ``strategy`` and ``setting``."""
    frame = frame[frame["experiment"].isin(list(parts))]
    return frame.assign(
        strategy=frame["experiment"].map(lambda e: parts[e].strategy),
        setting=frame["experiment"].map(lambda e: parts[e].setting),
    )


def _with_where(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with ``where``, its setting's label, e.g. ``drift ρ=0.8 ω=0.8``."""
    cells = zip(frame["setting"], frame["rho"], frame["omega"], strict=True)
    return frame.assign(where=[f"{s} ρ={r:g} ω={o:g}" for s, r, o in cells])


def _labelled(runs: pd.DataFrame, parts: Mapping[str, Part]) -> pd.DataFrame:
    """``runs`` of the study's parts with ``strategy``, ``setting`` and ``where`` columns."""
    return _with_where(_tagged(runs, parts))


def _ci(values: np.ndarray, seed: int, n_resamples: int) -> tuple[float, float]:
    if len(values) < 2 or np.all(values == values[0]):
        return float(values.mean()), float(values.mean())
    res = sps.bootstrap(
        (values,),
        np.mean,
        confidence_level=CONFIDENCE,
        n_resamples=n_resamples,
        method="percentile",
        vectorized=True,
        random_state=np.random.default_rng(seed),
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def budget_table(
    runs: pd.DataFrame, parts: Mapping[str, Part], n_resamples: int = 2000, seed: int = 0
) -> pd.DataFrame:
    """Mean return per run with its 95% bootstrap CI, by setting, strategy and budget.

    Returns:
      Columns ``where``, ``setting``, ``rho``, ``omega``, ``strategy``, ``budget``, ``n_runs``,
      ``mean_return``, ``ci_low``, ``ci_high``, ``advised`` (mean advised steps per run) and
      ``spent_out`` (share of runs whose budget ran out).
    """
    runs = _labelled(runs, parts)
    rows = []
    keys = ["where", "setting", "rho", "omega", "strategy", "budget"]
    for key, group in runs.groupby(keys, sort=True):
        values = group["mean_return"].to_numpy(float)
        low, high = _ci(values, seed, n_resamples)
        spent = group.get("budget_spent_episode")
        rows.append(
            {
                **dict(zip(keys, key, strict=True)),
                "n_runs": len(values),
                "mean_return": values.mean(),
                "ci_low": low,
                "ci_high": high,
                "advised": group["advised"].mean(),
                "spent_out": np.nan if spent is None else spent.notna().mean(),
            }
        )
    return settings_first(pd.DataFrame(rows))


def paired_differences(
    runs: pd.DataFrame,
    parts: Mapping[str, Part],
    versus: str = BASELINE_STRATEGY,
    n_resamples: int = 2000,
    seed: int = 0,
) -> pd.DataFrame:
    """Each strategy's mean return less ``versus``'s on the same seeds, with a 95% bootstrap CI.

    Returns:
      Columns ``where``, ``budget``, ``strategy``, ``difference``, ``ci_low``, ``ci_high`` and
      ``verdict``: ``better``, ``worse`` or ``no difference`` (the CI holds 0).
    """
    runs = _labelled(runs, parts)
    rows = []
    for (where, budget), group in runs.groupby(["where", "budget"], sort=True):
        by = group.pivot_table(index="seed", columns="strategy", values="mean_return")
        if versus not in by:
            continue
        for strategy in by.columns.drop(versus):
            diff = (by[strategy] - by[versus]).dropna().to_numpy(float)
            if len(diff) == 0:
                continue
            low, high = _ci(diff, seed, n_resamples)
            verdict = "better" if low > 0 else "worse" if high < 0 else "no difference"
            rows.append(
                {
                    "where": where,
                    "budget": budget,
                    "strategy": strategy,
                    "difference": diff.mean(),
                    "ci_low": low,
                    "ci_high": high,
                    "verdict": verdict,
                }
            )
    return settings_first(pd.DataFrame(rows))


def winners(
    runs: pd.DataFrame, parts: Mapping[str, Part], n_resamples: int = 2000, seed: int = 0
) -> pd.DataFrame:
    """The strategy of the highest mean return per setting and budget, and whether its lead over
    the runner-up is resolved: the 95% bootstrap CI of their paired difference excludes 0."""
    runs = _labelled(runs, parts)
    rows = []
    for (where, budget), group in runs.groupby(["where", "budget"], sort=True):
        by = group.pivot_table(index="seed", columns="strategy", values="mean_return")
        ranked = by.mean().sort_values(ascending=False)
        best = ranked.index[0]
        second = ranked.index[1] if len(ranked) > 1 else None
        low = high = np.nan
        if second is not None:
            low, high = _ci((by[best] - by[second]).dropna().to_numpy(float), seed, n_resamples)
        rows.append(
            {
                "where": where,
                "budget": budget,
                "winner": best,
                "mean_return": ranked.iloc[0],
                "runner_up": second,
                "lead": np.nan if second is None else ranked.iloc[0] - ranked.iloc[1],
                "lead_low": low,
                "lead_high": high,
                "clear": second is None or low > 0,
            }
        )
    return settings_first(pd.DataFrame(rows))


def _budget_positions(budgets: Sequence[float]) -> tuple[dict[float, float], list[str]]:
    """x positions on a log axis for the budgets, ∞ one decade past the largest finite one."""
    finite = sorted(b for b in budgets if np.isfinite(b) and b > 0)
    top = finite[-1] * 10 if finite else 10.0
    pos = {b: (b if np.isfinite(b) else top) for b in budgets if b > 0}
    labels = [f"{b:,.0f}" if np.isfinite(b) else "∞" for b in sorted(pos)]
    return pos, labels


def _colours(strategies: Sequence[str]) -> dict[str, str]:
    return {s: OKABE_ITO[i % len(OKABE_ITO)] for i, s in enumerate(strategies)}


def settings_first(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with drift settings before bias ones (as the paper shows them), stably."""
    if frame.empty:
        return frame
    rank = frame["where"].str.startswith("bias").astype(int)
    return frame.iloc[np.argsort(rank.to_numpy(), kind="stable")].reset_index(drop=True)


def ordered_strategies(names) -> list[str]:
    """Strategies in the order of :data:`mtjax.core.advice.STRATEGIES`, then any others."""
    names = list(dict.fromkeys(names))
    return [s for s in STRATEGIES if s in names] + [s for s in names if s not in STRATEGIES]


def budget_figure(table: pd.DataFrame) -> Figure:
    """Mean return against budget (log axis, ∞ at the right), a panel per setting, a line per
    strategy with its 95% CI as a band."""
    wheres = list(dict.fromkeys(table["where"]))
    strategies = ordered_strategies(table["strategy"])
    colours = _colours(strategies)
    fig = Figure(figsize=(4.2 * len(wheres), 3.8), layout="constrained")
    axes = fig.subplots(1, len(wheres), squeeze=False)[0]
    pos, labels = _budget_positions(table["budget"].unique())
    for ax, where in zip(axes, wheres, strict=True):
        for s in strategies:
            rows = table[(table["where"] == where) & (table["strategy"] == s)]
            rows = rows[rows["budget"] > 0].sort_values("budget")
            x = rows["budget"].map(pos).to_numpy(float)
            ax.plot(x, rows["mean_return"], marker="o", color=colours[s], label=s)
            ax.fill_between(x, rows["ci_low"], rows["ci_high"], color=colours[s], alpha=0.15)
        ax.set_xscale("log")
        ax.set_xticks(sorted(pos.values()), labels)
        ax.minorticks_off()
        ax.set_title(where, fontsize=10)
        ax.set_xlabel("advice budget B (advised steps per run)")
    axes[0].set_ylabel("mean return per run (95% CI)")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=5)
    return fig


def spent_curves(episodes: pd.DataFrame, parts: Mapping[str, Part]) -> pd.DataFrame:
    """Mean advised steps spent so far by each episode's end, by setting, strategy, budget."""
    frame = _tagged(episodes, parts)
    keys = ["setting", "rho", "omega", "strategy", "budget", "seed"]
    frame = frame.sort_values([*keys, "episode"])
    frame = frame.assign(spent=frame.groupby(keys, sort=False)["advised"].cumsum())
    curves = frame.groupby([*keys[:-1], "episode"], sort=True)["spent"].mean().reset_index()
    return _with_where(curves)  # labelled after averaging: one label per curve point


def spent_figure(curves: pd.DataFrame, budgets: Sequence[float]) -> Figure:
    """Advice spent over episodes: a panel per setting, a line per strategy, a style per budget."""
    wheres = list(dict.fromkeys(curves["where"]))
    strategies = ordered_strategies(curves["strategy"])
    colours = _colours(strategies)
    styles = dict(zip(budgets, ["-", "--", ":", "-."], strict=False))
    fig = Figure(figsize=(4.2 * len(wheres), 3.8), layout="constrained")
    axes = fig.subplots(1, len(wheres), squeeze=False)[0]
    for ax, where in zip(axes, wheres, strict=True):
        for s in strategies:
            for b in budgets:
                rows = curves[(curves["where"] == where) & (curves["strategy"] == s)]
                rows = rows[rows["budget"] == b]
                label = f"{s}, B={'∞' if not np.isfinite(b) else f'{b:,.0f}'}"
                ax.plot(rows["episode"], rows["spent"], styles[b], color=colours[s], label=label)
        ax.set_yscale("symlog", linthresh=10)
        ax.set_title(where, fontsize=10)
        ax.set_xlabel("episode")
    axes[0].set_ylabel("advised steps so far (mean over runs)")
    fig.legend(
        *axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=5, fontsize=7
    )
    return fig


def selection_figure(runs: pd.DataFrame, parts: Mapping[str, Part], names: Sequence[str]) -> Figure:
    """Each teacher's share of the advised steps, per strategy, at every budget (bias setting)."""
    runs = _labelled(runs, parts)
    shares = teacher_columns(runs, SHARE_PREFIX)
    wheres = list(dict.fromkeys(runs["where"]))
    fig = Figure(figsize=(max(8.0, 5.0 * len(wheres)), 4.4), layout="constrained")
    axes = fig.subplots(1, len(wheres), squeeze=False)[0]
    for ax, where in zip(axes, wheres, strict=True):
        mine = runs[(runs["where"] == where) & (runs["budget"] > 0)]
        table = mine.groupby(["strategy", "budget"], sort=True)[shares].mean()
        order = {s: i for i, s in enumerate(ordered_strategies(mine["strategy"]))}
        table = table.sort_index(key=lambda ix: ix.map(order) if ix.name == "strategy" else ix)
        labels = [f"{s}\nB={'∞' if not np.isfinite(b) else f'{b:,.0f}'}" for s, b in table.index]
        bottom = np.zeros(len(table))
        for i, col in enumerate(shares):
            values = 100 * table[col].to_numpy(float)
            name = names[i] if i < len(names) else col
            ax.bar(range(len(table)), values, bottom=bottom, color=OKABE_ITO[i % 7], label=name)
            bottom += np.nan_to_num(values)
        ax.set_xticks(range(len(table)), labels, rotation=90, fontsize=6)
        ax.set_ylabel("% of advised steps")
        ax.set_title(where, fontsize=10)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=3)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """Writes ``fig`` as a PNG."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path
