"""What the analysis knows about an experiment, carried with its results instead of its name.

An :class:`ExperimentInfo` says whether the goal drifts, who the teachers are and what they are
rewarded, and whether their rewards steer the selection. The pipeline builds one per experiment
from its spec and writes it into ``meta.json``; without one, :func:`infer_experiments` reads the
same facts off the run table's columns (``drift_interval``, ``rho``, ``advised_T*``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from mtjax.analysis.tables import teacher_columns


@dataclasses.dataclass(frozen=True)
class ExperimentInfo:
    """The facts about one experiment that its statistics, figures and report depend on.

    Attributes:
      name: the ``experiment`` column's value.
      drift_interval: τ, episodes per goal; 0 where the goal never changes.
      teachers: each teacher's display name; empty for Q-learning alone.
      rewards: each teacher's reward parameters and ε_0 (``r_goal``, ``r_step``, ``r_timeout``,
        ``eps_start``: one value per teacher), or None where unknown.
      scored: teachers are chosen by the rewards credited to them (a score rule), so their
        reward parameters can explain the selection.
    """

    name: str
    drift_interval: int = 0
    teachers: tuple[str, ...] = ()
    rewards: Mapping[str, Sequence[float]] | None = None
    scored: bool = False

    @property
    def drifts(self) -> bool:
        """Whether the goal changes during a run."""
        return self.drift_interval > 0

    @property
    def is_baseline(self) -> bool:
        """Q-learning alone: no teacher to consult."""
        return not self.teachers

    @property
    def selection_rewards(self) -> Mapping[str, Sequence[float]] | None:
        """The teachers' reward parameters where they steer the selection, else None."""
        return self.rewards if self.scored else None

    def to_dict(self) -> dict:
        """Plain containers, for ``meta.json``."""
        rewards = None if self.rewards is None else {k: list(v) for k, v in self.rewards.items()}
        return {**dataclasses.asdict(self), "teachers": list(self.teachers), "rewards": rewards}

    @classmethod
    def from_dict(cls, data: Mapping) -> ExperimentInfo:
        """The inverse of :meth:`to_dict`."""
        return cls(**{**data, "teachers": tuple(data.get("teachers", ()))})


def reference(info: ExperimentInfo, infos: Iterable[ExperimentInfo]) -> ExperimentInfo | None:
    """The baseline ``info`` is compared with: the first experiment without teachers whose goal
    drifts as ``info``'s does (same τ), unless that is ``info`` itself.

    Args:
      info: the experiment.
      infos: every experiment of the study, in order.

    Returns:
      The baseline's info, or None where the study has none for ``info``.
    """
    for other in infos:
        if other.is_baseline and other.drift_interval == info.drift_interval:
            return None if other.name == info.name else other
    return None


def infer_experiments(runs: pd.DataFrame) -> list[ExperimentInfo]:
    """The :class:`ExperimentInfo` of each experiment of a run or episode table, from its columns.

    τ is the ``drift_interval`` column (0 where absent or not positive); an experiment whose
    runs all have ``rho == 0`` consults no one and counts as a baseline; the teachers are named
    after the ``advised_T*`` columns. Reward parameters are unknown here.

    Args:
      runs: a frame with an ``experiment`` column.

    Returns:
      One info per experiment, in sorted order of the names.
    """
    names = [c.removeprefix("advised_") for c in teacher_columns(runs)]
    out = []
    for name, rows in runs.groupby("experiment", sort=True):
        tau = rows["drift_interval"].iloc[0] if "drift_interval" in rows else 0
        tau = int(tau) if np.isfinite(tau) and tau > 0 else 0
        alone = "rho" in rows and bool((rows["rho"] == 0).all())
        out.append(ExperimentInfo(str(name), tau, () if alone else tuple(names)))
    return out
