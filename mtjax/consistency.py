"""Internal consistency of the paper's numbers under its own reward structure (first version)."""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd


def consistency_markdown(setup: dict, claims: Sequence, runs: pd.DataFrame) -> str:
    """The internal-consistency section (placeholder until the checks land)."""
    return "## Internal consistency\n\n(checks pending)"
