"""Writes docs/REPRODUCTION.md from the outputs of ``+exp=paper`` and ``+exp=ablation``.

    python -m mtjax.sweep +exp=paper hydra.run.dir=outputs/paper
    python -m mtjax.sweep +exp=ablation hydra.run.dir=outputs/ablation
    python experiments/write_reproduction.py outputs/paper outputs/ablation

and its section "Beyond the paper" from the outputs of ``+exp=advising`` (in place, leaving the
rest of the document as it is):

    python -m mtjax.sweep +exp=advising hydra.run.dir=outputs/advising
    python experiments/write_reproduction.py --advising outputs/advising

Every number in the document comes from those outputs (runs.csv, meta.json, config.yaml) or from
the mechanism runs this script does itself with ``mtjax.run_grid``; the paper's numbers come from
``mtjax/audit/data/claims.yaml``. Figures are copied to ``docs/figures/``.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from mtjax.analysis.mechanism import READINGS, mechanism
from mtjax.audit import ablation as ab
from mtjax.audit.claims import (
    NOT_REPRODUCED,
    REPRODUCED,
    claims_markdown,
    load_claims,
    measure_claims,
)
from mtjax.audit.consistency_report import consistency_markdown, pair_rows
from mtjax.audit.context import bias_profiles_context

ROOT = Path(__file__).resolve().parents[1]
PAPER_FIGURES = {
    "selection_bias.png": "Teacher selection in the bias study (spec defaults)",
    "heatmap_drift.png": "Mean return over ρ × ω under drift",
    "trajectories_drift.png": "Learning curves of the best, medium and worst drift configurations",
    "baseline_curve_baseline.png": "Q-learning alone under drift",
    "sigma_uncertainty.png": "Goal-perception noise σ",
}


def _wall(outdir: Path) -> str:
    if not (outdir / "meta.json").exists():
        return "wall time not recorded"
    meta = json.loads((outdir / "meta.json").read_text())
    env = meta["environment"]
    return f"{meta['wall_s']['total']:.0f} s on {env['backend']} ({', '.join(env['devices'])})"


def copy_figures(outdir: Path, figures: Path) -> list[str]:
    """Copies the paper run's figures; markdown image lines of those that exist."""
    figures.mkdir(parents=True, exist_ok=True)
    lines = []
    for name, caption in PAPER_FIGURES.items():
        src = outdir / "figures" / name
        if src.exists():
            shutil.copyfile(src, figures / name)
            lines.append(f"![{caption}](figures/{name})\n*{caption}.*")
    return lines


def shares_figure(selection: list[dict], path: Path) -> Path:
    """Stacked bars: the bias study's teacher shares under every reading."""
    colours = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7")
    fig = Figure(figsize=(8.0, 0.45 * len(selection) + 1.6), layout="constrained")
    ax = fig.subplots()
    names = [r["reading"] for r in selection][::-1]
    left = np.zeros(len(names))
    shares = np.array([r["shares"] for r in selection][::-1]) * 100
    for i in range(shares.shape[1]):
        ax.barh(names, shares[:, i], left=left, color=colours[i % 5], label=f"T{i}")
        left += shares[:, i]
    ax.axvline(100 - 93.16, color="black", ls=":", lw=1)
    ax.set_xlabel("% of advised steps (all 25 configurations × runs); dotted: paper's T4 share")
    fig.legend(ncols=5, loc="outside upper center", fontsize=8)
    ax.tick_params(axis="y", labelsize=8)
    fig.savefig(path, dpi=110)
    return path


def top_teacher(row: dict) -> str:
    i = int(np.argmax(row["shares"]))
    return f"T{i} ({100 * row['shares'][i]:.1f}%)"


def findings(table: pd.DataFrame, claims, setup, abl: ab.Ablation, runs: pd.DataFrame) -> list[str]:
    """The headline findings, each sentence built from measured numbers."""
    counts = table["verdict"].value_counts()
    out = [
        f"Of {len(table)} quantitative claims, {counts.get(REPRODUCED, 0)} are reproduced, "
        f"{counts.get(NOT_REPRODUCED, 0)} are not and {counts.get('not comparable', 0)} are not "
        "comparable under the spec's defaults (table below)."
    ]
    impossible = [r["claim"].id for r in pair_rows(setup, claims) if not r["possible"]]
    out.append(
        "The paper's own numbers are inconsistent: the (return, success) pairs "
        f"{', '.join(f'`{i}`' for i in impossible)} cannot occur under its reward profile "
        "(see Internal consistency)."
    )
    default = next(r for r in abl.selection if r["reading"] == ab.DEFAULT)
    t4 = abl.t4()
    out.append(
        f"Under the spec defaults the bias study's selection is led by {top_teacher(default)}; "
        f"T4 gets {t4.loc[ab.DEFAULT, 'value']:.1f}% (paper: 93.16%)."
    )
    for r in abl.selection:
        if r["reading"] != ab.DEFAULT and not r["reading"].startswith("selection="):
            v = t4.loc[r["reading"]]
            out.append(
                f"`{r['reading']}`: bias study led by {top_teacher(r)}; T4 {v.value:.1f}% "
                f"[{v.low:.1f}, {v.high:.1f}], {v.verdict}."
            )
    out += risk_findings(abl, runs)
    changed = abl.changed
    for reading, group in changed.groupby("reading", sort=False):
        flips = group[group["flipped"]]
        verdicts = ", ".join(
            f"`{r.id}` ({r.default_verdict} → {r.verdict})" for r in flips.itertuples()
        )
        shifts = len(group) - len(flips)
        head = f"changes the verdict of {verdicts}" if verdicts else "changes no verdict"
        out.append(f"`{reading}` {head}; it shifts {shifts} other measured values (CIs disjoint).")
    unchanged = {p.reading for p in abl.parts} - set(changed["reading"]) - {ab.DEFAULT}
    if unchanged:
        out.append(
            "Readings that change neither a verdict nor a measured value: "
            + ", ".join(f"`{r}`" for r in sorted(unchanged))
            + "."
        )
    steps = np.asarray(bias_profiles_context()["profiles"]["step"])
    out.append(
        f"The paper's mechanism (\"teachers with smaller step penalties accumulate higher "
        f'cumulative scores") names the teacher with the smallest step penalty, '
        f"T{int(np.argmax(steps))} (r_step = {steps.max():g}), not T4 (r_step = {steps[4]:g})."
    )
    return out


def config_t4_range(runs: pd.DataFrame, abl: ab.Ablation, reading: str) -> tuple[float, float]:
    """Smallest and largest T4 share (%) over the configurations with ρ, ω ≥ 0.6."""
    names = [p.name for p in abl.parts if p.reading == reading and p.exp == "bias"]
    part = runs[runs["experiment"].isin(names) & (runs["rho"] >= 0.6) & (runs["omega"] >= 0.6)]
    counts = part.groupby(["rho", "omega"])[[f"advised_T{i}" for i in range(5)]].sum()
    share = 100 * counts["advised_T4"] / counts.sum(axis=1)
    return float(share.min()), float(share.max())


def risk_findings(abl: ab.Ablation, runs: pd.DataFrame) -> list[str]:
    """What the other selectors say about the paper's risk-aversion explanation."""
    rows = {r["reading"]: r for r in abl.selection}
    t4 = lambda r: 100 * rows[r]["shares"][4]  # noqa: E731
    led4 = lambda r: int(np.argmax(rows[r]["shares"])) == 4  # noqa: E731
    out = []
    risky = [r for r in rows if r.startswith("selection=risk")]
    if risky and ab.DEFAULT in rows:
        r = risky[0]
        if led4(r) and not led4(ab.DEFAULT):
            led = abl.table.query("reading == @r and id == 'configs_led_by_t4'")["value"]
            lo, hi = config_t4_range(runs, abl, r)
            out.append(
                f"Only a selector with risk aversion built in (`{r}`: mean − λ·std of the "
                f"credited rewards) makes T4 the main teacher ({t4(r):.1f}% pooled, leading in "
                f"{int(led.iloc[0])} of 25 configurations, {lo:.1f}–{hi:.1f}% in each "
                f"configuration with ρ, ω ≥ 0.6), against {t4(ab.DEFAULT):.1f}% under the "
                "paper's cumulative rule: under the spec the conservative bias does not "
                "emerge from cumulative reward tracking; it appears when the selector is "
                "risk-averse by construction."
            )
        else:
            out.append(f"`{r}` gives T4 {t4(r):.1f}% (cumulative: {t4(ab.DEFAULT):.1f}%).")
    for r in ("selection=mean", "selection=softmax", "selection=ucb"):
        if r in rows:
            out.append(
                f"`{r}` (risk-neutral) makes {top_teacher(rows[r])} the main teacher; "
                f"T4 gets {t4(r):.1f}%."
            )
    return out


def write(
    paper: Path,
    ablation: Path,
    out: Path,
    figures: Path,
    seeds: int,
    episodes: int,
    commit: str = "",
) -> None:
    """Builds the document; see the module docstring."""
    setup, claims = load_claims()
    context = bias_profiles_context()
    runs = pd.read_csv(paper / "runs.csv")
    table = measure_claims(runs, claims, context)
    abl_runs = pd.read_csv(ablation / "runs.csv")
    abl = ab.measure_ablation(ablation, abl_runs, context)
    if abl is None:
        raise SystemExit(f"{ablation} holds one reading only; run +exp=ablation")
    images = copy_figures(paper, figures)
    shares_figure(abl.selection, figures / "ablation_shares.png")
    lead = {}
    if seeds > 0:
        png = figures / "mechanism_scores.png"
        _, lead = mechanism(png, READINGS, seeds=seeds, episodes=episodes)
    lead_rows = [
        f"| `{name}` | " + " | ".join(f"{100 * x:.0f}" for x in shares) + " |"
        for name, shares in lead.items()
    ]
    doc = [
        "# Reproduction of Mesto & Cruz (ACRA 2025) under SPEC.md",
        "Generated by `experiments/write_reproduction.py` from the outputs of "
        f"`python -m mtjax.sweep +exp=paper` ({_wall(paper)}) and `+exp=ablation` "
        f"({_wall(ablation)}); every measured number below comes from those outputs, the "
        "paper's from `mtjax/audit/data/claims.yaml`. Regenerate with the commands in the script's "
        "docstring." + (f" The outputs were produced by commit `{commit}`." if commit else ""),
        "## Findings",
        "\n".join(f"- {s}" for s in findings(table, claims, setup, abl, abl_runs)),
        claims_markdown(claims, table, 2000),
        "## Figures of the paper run",
        "\n\n".join(images),
        consistency_markdown(setup, claims, runs),
        ab.markdown(abl),
        "![Teacher shares per reading](figures/ablation_shares.png)\n*Bias study, teacher "
        "shares under each reading (ablation output).*",
    ]
    if lead:
        doc += mechanism_section(seeds, episodes, lead_rows)
    out.write_text("\n\n".join(doc) + "\n")


def mechanism_section(seeds: int, episodes: int, lead_rows: list[str]) -> list[str]:
    """The mechanism figure and its table of leading teachers."""
    return [
        "## Mechanism: how selection locks in",
        f"Bias runs at ρ = ω = 1, {seeds} runs of {episodes} episodes per reading (run here "
        "with `mtjax.run_grid`, same teachers as the study's seed 0). Top: each teacher's "
        "score C_i (the sum of credited rewards) at every episode's end in run 0; for `mean`, "
        "`ucb`, `risk` and `softmax` the rule ranks by a function of the credited rewards, "
        "not C_i itself. Bottom: each teacher's share of the advised steps per episode, "
        "pooled over the runs.",
        "How cumulative credit decides (SPEC.md's rule): all scores start at 0, so the first "
        "advised step of a teacher makes its score negative by its step penalty and the "
        "selection moves on to the best remaining score. While every score is negative the "
        "teacher with the smallest step penalty holds the best score most of the time, so it "
        "is the one most often advising when the student first reaches the goal; the goal "
        "reward credited then puts it ahead for good (a score in the top row that jumps and "
        "keeps rising). Which teacher that is, and how often, is read off the figure and "
        "the table below.",
        "![Scores per reading](figures/mechanism_scores.png)",
        "Share of runs (%) whose most-advising teacher is T0 … T4, per reading:",
        "| reading | T0 | T1 | T2 | T3 | T4 |\n|---|---|---|---|---|---|\n" + "\n".join(lead_rows),
    ]


BEYOND = "## Beyond the paper: advising strategies"
ADVISING_FIGURES = ("advising_budget.png", "advising_spent.png", "advising_selection.png")


def beyond_the_paper(advising: Path, figures: Path, commit: str = "") -> str:
    """The section from ``+exp=advising``'s report, its figures copied to ``figures``."""
    report = (advising / "report.md").read_text()
    start = report.index("## Advising strategies")
    body = report[start:].split("\n", 1)[1]
    for name in ADVISING_FIGURES:
        if (advising / "figures" / name).exists():
            shutil.copy2(advising / "figures" / name, figures / name)
    made = f" The outputs were produced by commit `{commit}`." if commit else ""
    head = (
        f"Generated from the outputs of `python -m mtjax.sweep +exp=advising` ({_wall(advising)})"
        f'; the strategies are SPEC.md\'s "Advising strategies", their defaults and readings in '
        f"docs/SPEC_READINGS.md.{made}"
    )
    return f"{BEYOND}\n\n{head}\n{body.rstrip()}\n"


def replace_section(doc: str, heading: str, section: str) -> str:
    """``doc`` with the level-2 section ``heading`` replaced by ``section`` (or appended)."""
    if heading not in doc:
        return doc.rstrip() + "\n\n" + section
    before, rest = doc.split(heading, 1)
    after = rest.split("\n## ", 1)
    return before + section + ("\n## " + after[1] if len(after) > 1 else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paper", type=Path, nargs="?", help="output dir of +exp=paper")
    parser.add_argument("ablation", type=Path, nargs="?", help="output dir of +exp=ablation")
    parser.add_argument("--advising", type=Path, help="output dir of +exp=advising")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "REPRODUCTION.md")
    parser.add_argument("--figures", type=Path, default=ROOT / "docs" / "figures")
    parser.add_argument(
        "--seeds", type=int, default=16, help="runs per reading, mechanism (0: skip)"
    )
    parser.add_argument("--episodes", type=int, default=50, help="episodes, mechanism")
    parser.add_argument("--commit", default="", help="commit that produced the outputs")
    args = parser.parse_args()
    if args.paper is not None:
        write(
            args.paper,
            args.ablation,
            args.out,
            args.figures,
            args.seeds,
            args.episodes,
            args.commit,
        )
    if args.advising is not None:
        section = beyond_the_paper(args.advising, args.figures, args.commit)
        args.out.write_text(replace_section(args.out.read_text(), BEYOND, section))
    print(args.out)


if __name__ == "__main__":
    main()
