"""The advising study's part of a run directory: its figures and its section of ``report.md``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from mtjax.analysis import advising as adv
from mtjax.cli.config import ExperimentSpec
from mtjax.engine.io import write_with

N_RESAMPLES = 2000
CHALLENGERS = ("importance", "mistake")  # what the two papers found beats early advising


def parts_of(specs: Sequence[ExperimentSpec]) -> dict[str, adv.Part]:
    """Each experiment's strategy and setting, from its params (not its name)."""
    return {
        s.name: adv.Part(
            strategy=s.base.advice.rule.name,
            setting="drift" if s.constants.get("drift_interval", 0) else "bias",
        )
        for s in specs
        if s.teachers is not None
    }


def _budget(b: float) -> str:
    return "∞" if not np.isfinite(b) else f"{b:,.0f}"


def _signed(mean: float, low: float, high: float) -> str:
    return f"{mean:+.2f} [{low:+.2f}, {high:+.2f}]"


def _winners_table(winners: pd.DataFrame) -> list[str]:
    lines = [
        "| setting | budget | best strategy | its mean return | runner-up | lead [95% CI] |",
        "|---|---|---|---|---|---|",
    ]
    for r in winners.itertuples():
        lead = _signed(r.lead, r.lead_low, r.lead_high) + ("" if r.clear else " (unresolved)")
        lines.append(
            f"| {r.where} | {_budget(r.budget)} | **{r.winner}** | {r.mean_return:.2f} | "
            f"{r.runner_up} | {lead} |"
        )
    return lines


def _versus_table(diffs: pd.DataFrame) -> list[str]:
    if diffs.empty:
        return ["(no setting ran `always` beside another strategy)"]
    strategies = adv.ordered_strategies(diffs["strategy"])
    lines = [
        "| setting | budget | " + " | ".join(strategies) + " |",
        "|---|---|" + "---|" * len(strategies),
    ]
    for (where, budget), rows in diffs.groupby(["where", "budget"], sort=False):
        by = rows.set_index("strategy")
        cells = [
            _signed(*by.loc[s, ["difference", "ci_low", "ci_high"]]) if s in by.index else "–"
            for s in strategies
        ]
        lines.append(f"| {where} | {_budget(budget)} | " + " | ".join(cells) + " |")
    return lines


def _findings(diffs: pd.DataFrame) -> list[str]:
    if diffs.empty:
        return ["- not measurable here: no setting ran `always` beside another strategy."]
    finite = diffs[np.isfinite(diffs["budget"])]
    lines = []
    for s in CHALLENGERS:
        mine = finite[finite["strategy"] == s]
        if not len(mine):
            continue
        n = len(mine)
        better = int((mine["verdict"] == "better").sum())
        worse = int((mine["verdict"] == "worse").sum())
        lines.append(
            f"- `{s}` against early advising (`always`) at equal finite budget: better in "
            f"{better} of {n} (setting, budget) cells, worse in {worse}, no resolved difference "
            f"in {n - better - worse}."
        )
    return lines


def advising_outputs(
    outdir: Path,
    specs: Sequence[ExperimentSpec],
    episodes: pd.DataFrame,
    runs: pd.DataFrame,
    n_resamples: int = N_RESAMPLES,
) -> tuple[str, list[Path]]:
    """Writes the study's three figures and returns its report section and their paths."""
    parts = parts_of(specs)
    if not parts:
        return "", []
    table = adv.budget_table(runs, parts, n_resamples=n_resamples)
    diffs = adv.paired_differences(runs, parts, n_resamples=n_resamples)
    winners = adv.winners(runs, parts, n_resamples=n_resamples)
    budgets = sorted(table["budget"].unique())
    shown = [b for b in budgets if b > 0][:: max(1, len(budgets) // 3)][:3]
    figures = outdir / "figures"
    paths = [
        write_with(
            figures / "advising_budget.png", lambda p: adv.save(adv.budget_figure(table), p)
        ),
        write_with(
            figures / "advising_spent.png",
            lambda p: adv.save(adv.spent_figure(adv.spent_curves(episodes, parts), shown), p),
        ),
    ]
    bias = {k: v for k, v in parts.items() if v.setting == "bias"}
    names = next((s.teachers.names for s in specs if s.name in bias), ())
    if bias:
        draw = lambda p: adv.save(adv.selection_figure(runs, bias, names), p)  # noqa: E731
        paths.append(write_with(figures / "advising_selection.png", draw))
    n_runs = int(table["n_runs"].max())
    text = [
        "## Advising strategies",
        "",
        f"Five strategies × budgets {', '.join(_budget(b) for b in budgets)} (advised steps per "
        f"run), {n_runs} runs each. Within a setting every strategy and budget ran on the same "
        "seeds with the same random numbers, so differences are paired by seed; CIs are 95% "
        f"percentile bootstraps over runs ({n_resamples} resamples).",
        "",
        "### Which strategy wins at which budget",
        "",
        *_winners_table(winners),
        "",
        "### Each strategy against early advising (`always`), paired by seed",
        "",
        "Mean return difference per run [95% CI]; positive is better than `always` at the same "
        "budget.",
        "",
        *_versus_table(diffs),
        "",
        "### Against the literature",
        "",
        "Torrey & Taylor (2013) and Amir et al. (2016) found importance-based and "
        "mistake-correcting advising better than early advising at equal budget. Measured here:",
        "",
        *_findings(diffs),
        "",
        *[f"![{p.stem}](figures/{p.name})" for p in paths],
    ]
    return "\n".join(text), paths
