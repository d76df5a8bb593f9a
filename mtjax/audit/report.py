"""The audit's sections of ``report.md``: claims vs measured, consistency checks, the ablation."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import pandas as pd

from mtjax.audit.ablation import ablation_markdown
from mtjax.audit.claims import claims_markdown, load_claims, measure_claims
from mtjax.audit.consistency_report import consistency_markdown
from mtjax.audit.context import bias_profiles_context


def audit_markdown(
    outdir: Path,
    runs: pd.DataFrame,
    context: Mapping | None = None,
    n_resamples: int = 2000,
) -> str:
    """The audit sections of ``report.md``: claims vs measured, the rule, consistency.

    Args:
        outdir: The run's output directory (figures of the audit go under it).
        runs: The run table (:func:`mtjax.analysis.tables.run_table`) of the paper experiment.
        context: The claims' inputs that are not runs (default
            :func:`mtjax.audit.context.bias_profiles_context`).
        n_resamples: Bootstrap resamples per claim.

    Returns:
        Markdown text starting with a level-2 heading.
    """
    setup, claims = load_claims()
    context = bias_profiles_context() if context is None else dict(context)
    table = measure_claims(runs, claims, context, n_resamples=n_resamples)
    parts = [
        claims_markdown(claims, table, n_resamples),
        consistency_markdown(setup, claims, runs),
    ]
    parts.append(ablation_markdown(Path(outdir), runs, context, n_resamples=n_resamples // 2))
    return "\n\n".join(p for p in parts if p) + "\n"
