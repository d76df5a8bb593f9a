"""The per-episode metrics that count steps: each declared once, here.

A :class:`Counter` says what one step adds; the engine sums it over the episode into the
episode's record (:class:`mtjax.engine.rollout.EpisodeMetrics` ``counts``, in the order of
:data:`COUNTERS`), and from there it reaches checkpoints, :class:`mtjax.GridResult`
(``metrics[name]``), ``episodes.parquet`` (a column ``name``) and, where ``share_of`` names
another count, ``runs.csv`` and ``summary.csv`` (``{name}_share``: the run's total over the
run's total of ``share_of``). Adding a metric is one entry in :data:`COUNTERS`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from mtjax.core.types import Array


class StepFacts(NamedTuple):
    """What a counter may read about one step of a student with teachers."""

    advised: Array  # () bool the selected teacher's advice was taken
    offered: Array  # () bool advice was offered or asked for (before availability ρ), while
    # the run's budget lasted
    wrong: Array  # () bool the advice rule chose its deliberately wrong action


class Counter(NamedTuple):
    """A per-episode count of steps.

    Attributes:
      name: the column of ``episodes.parquet`` and the key of ``GridResult.metrics``.
      count: ``(facts) -> () bool`` whether a step counts.
      share_of: the count it is a share of in ``runs.csv``/``summary.csv`` ("" for none).
      doc: one line for the docs.
    """

    name: str
    count: Callable[[StepFacts], Array]
    share_of: str = ""
    doc: str = ""


COUNTERS: tuple[Counter, ...] = (
    Counter(
        "wrong_advice",
        lambda s: s.advised & s.wrong,
        share_of="advised",
        doc="advised steps on which the advice was the deliberately wrong action",
    ),
    Counter(
        "offered",
        lambda s: s.offered,
        doc="steps on which advice was offered or asked for, while the budget lasted",
    ),
)
COUNTER_NAMES = tuple(c.name for c in COUNTERS)


def share_column(counter: Counter) -> str:
    """The ``runs.csv`` / ``summary.csv`` column of a counter's share."""
    return f"{counter.name}_share"
