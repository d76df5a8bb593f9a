"""Results of a grid of runs: arrays with named axes, and the tidy per-episode DataFrame."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pyarrow as pa

from mtjax.engine.metrics import COUNTER_NAMES

METRICS = ("return", "success", "length", "advised", "scores", *COUNTER_NAMES, "budget_left")


def named_metrics(metrics, budget: np.ndarray) -> dict[str, np.ndarray]:
    """An ``EpisodeMetrics`` of whole runs as arrays named by :data:`METRICS`.

    ``ret`` is ``return``; each counter of :data:`mtjax.engine.metrics.COUNTERS` has its name;
    ``budget_left`` (float32) is the advice budget left when each episode ended: the run's
    ``budget`` (R,) less its advised steps so far (``inf`` without a budget).
    """
    fields = ("ret", "success", "length", "advised", "scores")
    pairs = zip(METRICS[: len(fields)], fields, strict=True)
    named = {name: np.asarray(getattr(metrics, f)) for name, f in pairs}
    counts = np.asarray(metrics.counts)
    named.update({name: counts[..., i] for i, name in enumerate(COUNTER_NAMES)})
    budget = np.asarray(budget, np.float64)
    if np.isposinf(budget).all():  # no budget anywhere: inf less any count is inf
        named["budget_left"] = np.full(named["length"].shape, np.inf, np.float32)
        return named
    spent = np.cumsum(named["advised"].sum(axis=-1), axis=-1, dtype=np.float64)
    budget = budget.reshape(-1, *([1] * (spent.ndim - 1)))
    named["budget_left"] = (budget - spent).astype(np.float32)
    return named


@dataclasses.dataclass(frozen=True)
class GridResult:
    """Per-episode metrics of every run of a grid.

    Attributes:
      configs: one row per configuration, a column per swept axis.
      metrics: ``return`` (float32), ``success`` (bool), ``length`` (int32) of shape
        (n_configs, n_seeds, n_episodes); ``advised`` (int32, advised steps per teacher) and
        ``scores`` (float32, each teacher's selection score at the episode's end) of shape
        (n_configs, n_seeds, n_episodes, n_teachers); each counter of
        :data:`mtjax.engine.metrics.COUNTERS` (int32: ``wrong_advice``, ``offered``) and
        ``budget_left`` (float32) of shape (n_configs, n_seeds, n_episodes).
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
        ``advised``, ``advised_T0`` … ``advised_T{n-1}``, the counters (``wrong_advice``,
        ``offered``) and ``budget_left``.
        """
        n_configs, n_seeds = self.metrics["return"].shape[:2]
        flat = {k: v.reshape(n_configs * n_seeds, *v.shape[2:]) for k, v in self.metrics.items()}
        config = np.repeat(np.arange(n_configs), n_seeds)
        seed = np.tile(np.arange(n_seeds), n_configs)
        return episode_frame(self.configs, config, seed, flat, **constants)


def episode_frame(
    configs: pd.DataFrame,
    config: np.ndarray,
    seed: np.ndarray,
    metrics: dict[str, np.ndarray],
    **constants,
) -> pd.DataFrame:
    """One row per run and episode, for runs given by their configuration and seed.

    Args:
      configs: one row per configuration, a column per swept axis.
      config: (R,) the row of ``configs`` of each run.
      seed: (R,) each run's seed index.
      metrics: :data:`METRICS` arrays with a leading (R, n_episodes) shape.
      **constants: columns of one value.

    Returns:
      The columns of :meth:`GridResult.to_dataframe`.
    """
    n_runs, n_episodes = metrics["return"].shape
    frame = {name: constant_column(v, n_runs * n_episodes) for name, v in constants.items()}
    for name in configs.columns:
        column = configs[name]
        if isinstance(column.dtype, np.dtype):
            frame[name] = np.repeat(column.to_numpy()[config], n_episodes)
        else:  # strings: taken as Arrow arrays, not made Python objects and converted back
            frame[name] = column.array.take(np.repeat(config, n_episodes))
    frame["seed"] = np.repeat(seed, n_episodes)
    frame["episode"] = np.tile(np.arange(n_episodes), n_runs)
    for name in ("return", "success", "length"):
        frame[name] = metrics[name].reshape(-1)
    advised = metrics["advised"]
    advised = advised.reshape(n_runs * n_episodes, advised.shape[-1])
    frame["advised"] = advised.sum(axis=1)
    for i in range(advised.shape[1]):
        frame[f"advised_T{i}"] = advised[:, i]
    for name in (*COUNTER_NAMES, "budget_left"):
        frame[name] = metrics[name].reshape(-1)
    return pd.DataFrame(frame, copy=False)  # a column per array, none copied into a block


def constant_column(value, n: int):
    """``n`` rows of ``value``, of the dtype pandas gives ``np.full(n, value)`` in a DataFrame.

    A string is repeated as one Arrow array: from NumPy's fixed-width strings, pandas converts
    the rows one by one (0.56 s for an experiment's 1.25 M rows, against 0.08 s).
    """
    dtype = pd.DataFrame({"c": np.full(1, value)}).dtypes["c"]
    if isinstance(dtype, pd.StringDtype) and dtype.storage == "pyarrow":
        return pd.array(pa.repeat(pa.scalar(value, pa.large_string()), n), dtype=dtype)
    return np.full(n, value)
