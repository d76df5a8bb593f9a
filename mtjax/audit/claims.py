"""Reproduction audit: every quantitative claim of the paper against this run's own outputs.

The claims are data (``mtjax/audit/data/claims.yaml``); each is measured by
:mod:`mtjax.analysis.measures` with a 95% bootstrap CI and judged by :func:`verdict`.
:func:`mtjax.audit.report.audit_markdown` writes the report sections: the claims table, the
verdict rule, and the internal-consistency checks of :mod:`mtjax.audit.consistency`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from mtjax.analysis.measures import QUANTITIES, Measured, measure
from mtjax.audit.consistency import printed_unit

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_COMPARABLE = "not comparable"
KINDS = ("value", "share", "ratio", "range", "threshold", "inequality")

RULE = (
    "**Verdict rule.** The measured value is the statistic on all runs of the configuration(s) "
    "the claim names; its 95% CI is a percentile bootstrap (`scipy.stats.bootstrap`, {n} "
    "resamples) that resamples runs with replacement within each configuration. A printed "
    "number stands for its rounding interval (e.g. 18.1% for [18.05, 18.15]). "
    "*value / share / ratio / threshold*: **reproduced** if the CI meets the claim's rounding "
    "interval, else **not reproduced**. *range* (e.g. 2-3 episodes): reproduced if the CI meets "
    "the range widened by half a printed unit. *inequality* (e.g. d > 2): reproduced if the "
    "whole CI lies on the claimed side of the bound, else not reproduced (the detail says "
    "whether the CI straddles the bound or lies wholly on the other side). **not comparable**: "
    "the paper's definition cannot be matched (marked in the claims file), the runs the claim "
    "needs are not in this output, or the CI is undefined (fewer than two runs per "
    "configuration)."
)


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim of the paper, as typed into the claims file."""

    id: str
    text: str
    kind: str
    claimed: float | tuple[float, float]
    measure: dict
    where: str
    op: str = ">"
    scale: float = 1.0
    spread: float | None = None
    pair: str | None = None
    compares: tuple[str, ...] = ()
    comparable: bool = True
    why: str = ""
    note: str = ""

    @property
    def unit(self) -> float:
        """The last printed digit's unit: 0.01 for 93.16, 1 for 159."""
        values = self.claimed if isinstance(self.claimed, tuple) else (self.claimed,)
        return min(printed_unit(v) for v in values)


def load_claims(path: Path | None = None) -> tuple[dict, list[Claim]]:
    """The claims file: the paper's setup and its claims.

    Args:
        path: A claims YAML; default the packaged ``mtjax/audit/data/claims.yaml``.

    Returns:
        ``(setup, claims)``.
    """
    if path is None:
        text = resources.files("mtjax.audit").joinpath("data/claims.yaml").read_text()
    else:
        text = Path(path).read_text()
    data = yaml.safe_load(text)
    return data["setup"], [_claim(c) for c in data["claims"]]


def _claim(raw: dict) -> Claim:
    raw = dict(raw)
    if raw["kind"] not in KINDS:
        raise ValueError(f"claim {raw['id']}: kind {raw['kind']!r} is not one of {KINDS}")
    if raw["measure"]["quantity"] not in QUANTITIES:
        raise ValueError(f"claim {raw['id']}: unknown quantity {raw['measure']['quantity']!r}")
    claimed = raw.pop("claimed")
    raw["claimed"] = tuple(claimed) if isinstance(claimed, list) else claimed
    raw["compares"] = tuple(raw.get("compares", ()))
    return Claim(**raw)


def verdict(claim: Claim, measured: Measured) -> tuple[str, str]:
    """The verdict on a claim and a short detail, by the rule in :data:`RULE`.

    Args:
        claim: The claim.
        measured: Its measured value and CI, on the claim's scale.

    Returns:
        ``(verdict, detail)``.
    """
    if not claim.comparable:
        return NOT_COMPARABLE, claim.why or "definition cannot be matched"
    if measured.why_missing or not (np.isfinite(measured.low) or np.isfinite(measured.high)):
        return NOT_COMPARABLE, measured.why_missing or "CI undefined"
    lo, hi = measured.low, measured.high
    if claim.kind == "inequality":
        return _inequality(claim.op, float(claim.claimed), lo, hi)
    half = claim.unit / 2
    a, b = claim.claimed if claim.kind == "range" else (claim.claimed, claim.claimed)
    a, b = a - half, b + half
    if hi >= a and lo <= b:
        return REPRODUCED, "CI meets the claim"
    return NOT_REPRODUCED, "CI below the claim" if hi < a else "CI above the claim"


def _inequality(op: str, bound: float, lo: float, hi: float) -> tuple[str, str]:
    holds = lo > bound if op == ">" else hi < bound
    fails = hi <= bound if op == ">" else lo >= bound
    if holds:
        return REPRODUCED, f"whole CI {op} {bound:g}"
    return NOT_REPRODUCED, "CI wholly on the other side" if fails else "CI straddles the bound"


def measure_claims(
    runs: pd.DataFrame, claims: Sequence[Claim], context: dict | None = None, **kw
) -> pd.DataFrame:
    """Measures every claim and judges it.

    Args:
        runs: The run table.
        claims: Claims from :func:`load_claims`.
        context: Extra inputs of some quantities (see :func:`mtjax.analysis.measures.measure`).
        **kw: Passed to :func:`mtjax.analysis.measures.measure` (``n_resamples``, ``seed``).

    Returns:
        One row per claim: ``id``, ``text``, ``kind``, ``claimed``, ``value``, ``low``,
        ``high`` (on the claim's scale), ``n_runs``, ``verdict``, ``detail``.
    """
    rows = []
    for claim in claims:
        raw = measure(runs, claim.measure, context, **kw)
        m = dataclasses.replace(
            raw,
            value=raw.value * claim.scale,
            low=raw.low * claim.scale,
            high=raw.high * claim.scale,
        )
        label, detail = verdict(claim, m)
        rows.append(
            {
                "id": claim.id,
                "text": claim.text,
                "kind": claim.kind,
                "claimed": claim.claimed,
                "value": m.value,
                "low": m.low,
                "high": m.high,
                "n_runs": m.n_runs,
                "verdict": label,
                "detail": detail,
            }
        )
    return pd.DataFrame(rows)


def _num(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and np.isnan(x)):
        return "–"
    if np.isinf(x):
        return "none" if x > 0 else "−∞"
    return f"{x:.{digits}g}" if abs(x) < 1000 else f"{x:.0f}"


def _claimed_text(claim: Claim) -> str:
    if claim.kind == "range":
        return f"{claim.claimed[0]:g}–{claim.claimed[1]:g}"
    if claim.kind == "inequality":
        return f"{claim.op} {claim.claimed:g}"
    spread = f" ± {claim.spread:g}" if claim.spread is not None else ""
    return f"{claim.claimed:g}{spread}"


def claims_table(claims: Sequence[Claim], table: pd.DataFrame) -> str:
    """The markdown table of claims vs measured values."""
    lines = [
        "| claim | paper | measured [95% CI] | runs | verdict |",
        "|---|---|---|---|---|",
    ]
    for claim, row in zip(claims, table.itertuples(), strict=True):
        ci = f"[{_num(row.low)}, {_num(row.high)}]"
        lines.append(
            f"| `{claim.id}`: {claim.text} | {_claimed_text(claim)} | {_num(row.value, 4)} {ci} "
            f"| {row.n_runs} | **{row.verdict}** ({row.detail}) |"
        )
    return "\n".join(lines)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def sources_table(claims: Sequence[Claim]) -> str:
    """Where each claim appears in the paper, and how its wording was read."""
    lines = ["| claim | where in the paper | reading |", "|---|---|---|"]
    for c in claims:
        lines.append(f"| `{c.id}` | {_cell(c.where)} | {_cell(c.note or '–')} |")
    return "\n".join(lines)


def claims_markdown(claims: Sequence[Claim], table: pd.DataFrame, n_resamples: int) -> str:
    """The claims section: tally, table, verdict rule and sources.

    Args:
        claims: The claims.
        table: Their :func:`measure_claims` table.
        n_resamples: Bootstrap resamples the table used (stated in the rule).

    Returns:
        Markdown starting with a level-2 heading.
    """
    counts = table["verdict"].value_counts()
    tally = ", ".join(
        f"{counts.get(v, 0)} {v}" for v in (REPRODUCED, NOT_REPRODUCED, NOT_COMPARABLE)
    )
    return "\n\n".join(
        [
            "## Claims vs measured",
            f"{len(claims)} claims of the paper: {tally}.",
            claims_table(claims, table),
            RULE.format(n=n_resamples),
            "### Where the claims come from",
            sources_table(claims),
        ]
    )
