"""The ablation section: which open readings of the paper change which claims.

An ablation output holds several *parts* (``conf/exp/ablation.yaml``), each an experiment
(``drift``, ``bias``, ``baseline``, ``uncertainty``) composed with the overrides of one reading.
Parts without overrides are the spec's defaults. For every reading the claims that read its
experiments are measured on its runs, each experiment it lacks taken from the default parts,
and compared with the defaults.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from mtjax.analysis.tables import teacher_columns
from mtjax.audit.claims import NOT_COMPARABLE, REPRODUCED, Claim, load_claims, measure_claims

DEFAULT = "spec default"
BIAS_SHARE = "share_t4"


@dataclasses.dataclass(frozen=True)
class Part:
    """One part of an ablation: its runs' experiment name, the experiment, the reading."""

    name: str
    exp: str
    overrides: tuple[str, ...]

    @property
    def reading(self) -> str:
        return " ".join(self.overrides) or DEFAULT


def parse_parts(raw: Sequence) -> list[Part]:
    """Parts from the ``parts`` list of a config: names or ``{name, exp, overrides}``."""
    parts = []
    for p in raw:
        if isinstance(p, str):
            parts.append(Part(p, p, ()))
        else:
            exp = str(p["exp"])
            parts.append(Part(str(p.get("name") or exp), exp, tuple(p.get("overrides") or ())))
    return parts


def parts_of(outdir: Path, runs: pd.DataFrame) -> list[Part]:
    """The parts of an output: from its ``config.yaml``, else one default part per experiment."""
    path = Path(outdir) / "config.yaml"
    if path.exists():
        cfg = yaml.safe_load(path.read_text()) or {}
        if cfg.get("parts"):
            return parse_parts(cfg["parts"])
    return parse_parts(sorted(runs["experiment"].unique()))


def runs_of_reading(runs: pd.DataFrame, parts: Sequence[Part], reading: str) -> pd.DataFrame:
    """The reading's runs, experiments relabelled to their base name; missing ones from defaults."""
    own = [p for p in parts if p.reading == reading]
    have = {p.exp for p in own}
    fill = [p for p in parts if p.reading == DEFAULT and p.exp not in have]
    frames = [runs[runs["experiment"] == p.name].assign(experiment=p.exp) for p in own + fill]
    return pd.concat(frames, ignore_index=True) if frames else runs.iloc[:0]


def claims_for(claims: Sequence[Claim], exps: set[str]) -> list[Claim]:
    """Claims that read at least one experiment in ``exps``."""

    def reads(c: Claim) -> set[str]:
        out = {c.measure["experiment"]}
        return out | ({c.measure["versus"]["experiment"]} if "versus" in c.measure else set())

    return [c for c in claims if reads(c) & exps]


def measure_readings(
    runs: pd.DataFrame, parts: Sequence[Part], claims: Sequence[Claim], context: dict, **kw
) -> pd.DataFrame:
    """Every reading's measured claims, one row per (reading, claim).

    Returns:
        :func:`mtjax.audit.claims.measure_claims`'s columns plus ``reading``, for the claims
        that read an experiment the reading has parts for.
    """
    out = []
    for reading in dict.fromkeys(p.reading for p in parts):
        exps = {p.exp for p in parts if p.reading == reading}
        chosen = claims_for(claims, exps)
        table = measure_claims(runs_of_reading(runs, parts, reading), chosen, context, **kw)
        out.append(table.assign(reading=reading))
    return pd.concat(out, ignore_index=True)


def changes(table: pd.DataFrame) -> pd.DataFrame:
    """Claims a reading changes: verdict differs from the default's, or the 95% CIs are disjoint.

    Claims that are not comparable under the reading or the default are left out.

    Returns:
        One row per (reading, claim) that changed: ``reading``, ``id``, ``default``,
        ``default_verdict``, ``value``, ``low``, ``high``, ``verdict``, ``how`` and
        ``flipped`` (the verdict changed).
    """
    base = table[table["reading"] == DEFAULT].set_index("id")
    rows = []
    for r in table[table["reading"] != DEFAULT].itertuples():
        if r.id not in base.index:
            continue
        b = base.loc[r.id]
        if NOT_COMPARABLE in (r.verdict, b["verdict"]):
            continue
        disjoint = r.low > b["high"] or r.high < b["low"]
        flipped = r.verdict != b["verdict"]
        if disjoint or flipped:
            how = " and ".join(
                w for w, on in (("verdict changes", flipped), ("CIs disjoint", disjoint)) if on
            )
            rows.append(
                {
                    "reading": r.reading,
                    "id": r.id,
                    "default": b["value"],
                    "default_verdict": b["verdict"],
                    "value": r.value,
                    "low": r.low,
                    "high": r.high,
                    "verdict": r.verdict,
                    "how": how,
                    "flipped": flipped,
                }
            )
    return pd.DataFrame(rows)


def selection_by_reading(runs: pd.DataFrame, parts: Sequence[Part], exp: str = "bias") -> list:
    """Per bias part: its reading, pooled teacher shares, and how many runs each teacher led."""
    out = []
    for p in parts:
        if p.exp != exp:
            continue
        part = runs[runs["experiment"] == p.name]
        counts = part[teacher_columns(part)].to_numpy(float)
        if counts.size == 0 or counts.sum() == 0:
            continue
        led = np.bincount(counts.argmax(axis=1), minlength=counts.shape[1])
        out.append(
            {
                "reading": p.reading,
                "shares": counts.sum(axis=0) / counts.sum(),
                "led": led,
                "n_runs": len(part),
                "mean_return": float(part["mean_return"].mean()),
            }
        )
    return out


def _f(x: float, digits: int = 3) -> str:
    if x is None or not np.isfinite(x):
        return "none" if x == np.inf else "–"
    return f"{x:.{digits}g}"


def selection_markdown(rows: Sequence[Mapping], verdicts: Mapping[str, str]) -> str:
    """Markdown table of the bias study's selection under every reading."""
    if not rows:
        return ""
    k = len(rows[0]["shares"])
    head = " | ".join(f"T{i} %" for i in range(k))
    lines = [
        f"| reading | {head} | runs led by T0…T{k - 1} | mean return | T4 ≈ 93.16%? |",
        f"|---|{'---|' * k}---|---|---|",
    ]
    for r in rows:
        shares = " | ".join(f"{100 * s:.1f}" for s in r["shares"])
        led = "/".join(str(int(x)) for x in r["led"])
        lines.append(
            f"| `{r['reading']}` | {shares} | {led} of {r['n_runs']} | {r['mean_return']:.2f} | "
            f"{verdicts.get(r['reading'], '–')} |"
        )
    return "\n".join(lines)


def _changes_table(rows: pd.DataFrame, how: bool) -> str:
    head = "| reading | claim | default | this reading [95% CI] | verdict |"
    lines = [head + (" how |" if how else ""), "|---|---|---|---|---|" + ("---|" if how else "")]
    for r in rows.itertuples():
        lines.append(
            f"| `{r.reading}` | `{r.id}` | {_f(r.default, 4)} ({r.default_verdict}) | "
            f"{_f(r.value, 4)} [{_f(r.low)}, {_f(r.high)}] | {r.verdict} |"
            + (f" {r.how} |" if how else "")
        )
    return "\n".join(lines)


def changes_markdown(changed: pd.DataFrame) -> str:
    """Markdown: verdicts each reading changes, then measured values it shifts."""
    if changed.empty:
        return "No reading changes any claim's verdict or moves its CI clear of the default's."
    flipped, shifted = changed[changed["flipped"]], changed[~changed["flipped"]]
    out = ["**Verdicts that change.**"]
    out.append(_changes_table(flipped, True) if len(flipped) else "None.")
    out.append(
        "**Values that shift without a change of verdict** (CIs disjoint; readings share "
        "their random numbers with the defaults, so small shifts are resolved):"
    )
    out.append(_changes_table(shifted, False) if len(shifted) else "None.")
    return "\n\n".join(out)


@dataclasses.dataclass(frozen=True)
class Ablation:
    """The measured ablation: parts, claims per reading, and the bias study's selection."""

    parts: list[Part]
    table: pd.DataFrame  # measure_readings
    selection: list[dict]  # selection_by_reading

    @property
    def changed(self) -> pd.DataFrame:
        return changes(self.table)

    def t4(self) -> pd.DataFrame:
        """The T4-share claim under every reading, indexed by reading."""
        return self.table[self.table["id"] == BIAS_SHARE].set_index("reading")


def measure_ablation(
    outdir: Path, runs: pd.DataFrame, context: dict, n_resamples: int = 1000
) -> Ablation | None:
    """Measures every reading of an ablation output; None if it has one reading only."""
    parts = parts_of(outdir, runs)
    if len({p.reading for p in parts}) < 2:
        return None
    _, claims = load_claims()
    table = measure_readings(runs, parts, claims, context, n_resamples=n_resamples)
    return Ablation(parts, table, selection_by_reading(runs, parts))


def ablation_markdown(
    outdir: Path, runs: pd.DataFrame, context: dict, n_resamples: int = 1000
) -> str:
    """The ablation section of an ablation output's report.

    Args:
        outdir: The output directory (its ``config.yaml`` lists the parts).
        runs: The run table of every part.
        context: Extra inputs of some quantities (``profiles`` for the Pearson claim).
        n_resamples: Bootstrap resamples per claim and reading.

    Returns:
        Markdown starting with a level-2 heading, or "" if the output has one reading only.
    """
    ablation = measure_ablation(outdir, runs, context, n_resamples)
    return "" if ablation is None else markdown(ablation)


def markdown(ablation: Ablation) -> str:
    """The ablation section from a measured :class:`Ablation`."""
    t4 = ablation.t4()
    verdicts = {
        r: f"{row.value:.1f}% [{row.low:.1f}, {row.high:.1f}]: {row.verdict}"
        for r, row in t4.iterrows()
    }
    reproduced = [r for r, v in t4["verdict"].items() if v == REPRODUCED]
    answer = (
        f"Readings that reproduce the paper's T4 share: {', '.join(f'`{r}`' for r in reproduced)}."
        if reproduced
        else "No reading reproduces the paper's T4 share of 93.16%."
    )
    parts_text = "\n".join(f"- `{p.name}`: {p.exp}, `{p.reading}`" for p in ablation.parts)
    return "\n\n".join(
        [
            "## Open readings (ablation)",
            "Parts of this output:\n" + parts_text,
            "### Bias study: teacher selection under each reading",
            selection_markdown(ablation.selection, verdicts),
            answer,
            "### Which readings change which claims",
            "A reading *changes* a claim when its verdict differs from the spec default's or "
            "when the two 95% bootstrap CIs are disjoint. Claims are measured as in the claims "
            "table; a reading's missing experiments are taken from the default parts.",
            changes_markdown(ablation.changed),
        ]
    )
