"""Results of a grid of runs: arrays with named axes, and the tidy per-episode DataFrame."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

METRICS = ("return", "success", "length", "advised", "scores")


@dataclasses.dataclass(frozen=True)
class GridResult:
    """Per-episode metrics of every run of a grid.

    Attributes:
      configs: one row per configuration, a column per swept axis.
      metrics: ``return`` (float32), ``success`` (bool), ``length`` (int32) of shape
        (n_configs, n_seeds, n_episodes); ``advised`` (int32, advised steps per teacher) and
        ``scores`` (float32, each teacher's selection score at the episode's end) of shape
        (n_configs, n_seeds, n_episodes, n_teachers).
      finite: (n_configs, n_seeds) bool, False where a run's Q-table or scores went non-finite.
      teacher_names: display names of the teachers.
    """

    configs: pd.DataFrame
    metrics: dict[str, np.ndarray]
    finite: np.ndarray
    teacher_names: tuple[str, ...] = ()

    @property
    def dims(self) -> tuple[str, ...]:
        return ("config", "seed", "episode", "teacher")

    @property
    def n_seeds(self) -> int:
        return self.metrics["return"].shape[1]

    @property
    def n_episodes(self) -> int:
        return self.metrics["return"].shape[2]

    def to_dataframe(self, **constants) -> pd.DataFrame:
        """One row per run and episode.

        Columns: ``constants`` (e.g. ``experiment="drift"``, or values of axes that were not
        swept), the swept axes, ``seed``, ``episode``, ``return``, ``success``, ``length``,
        ``advised`` and ``advised_T0`` … ``advised_T{n-1}``.
        """
        n_configs, n_seeds, n_episodes = self.metrics["return"].shape
        per_config = n_seeds * n_episodes
        frame = {name: np.full(n_configs * per_config, v) for name, v in constants.items()}
        for name in self.configs.columns:
            frame[name] = np.repeat(self.configs[name].to_numpy(), per_config)
        frame["seed"] = np.tile(np.repeat(np.arange(n_seeds), n_episodes), n_configs)
        frame["episode"] = np.tile(np.arange(n_episodes), n_configs * n_seeds)
        for name in ("return", "success", "length"):
            frame[name] = self.metrics[name].reshape(-1)
        advised = self.metrics["advised"]
        advised = advised.reshape(advised.shape[0] * per_config, advised.shape[-1])
        frame["advised"] = advised.sum(axis=1)
        for i in range(advised.shape[1]):
            frame[f"advised_T{i}"] = advised[:, i]
        return pd.DataFrame(frame)
