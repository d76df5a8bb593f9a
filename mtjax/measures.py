"""Measured quantities of the audit, each with a 95% bootstrap CI over runs.

A claim's ``measure`` names a quantity and the runs it reads: one *group* of runs (an experiment,
optionally one configuration) and, for comparisons, a ``versus`` group. A group is a list of
:class:`Stratum` objects, one per configuration. The bootstrap (``scipy.stats.bootstrap``,
percentile method) resamples runs with replacement within every stratum independently, so each
resample keeps the design (runs per configuration) of the study.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd
from scipy import stats as sps

from mtjax.stats import cohens_d, cramers_v_gof
from mtjax.tables import DEFAULT_KEYS, selection_diversity, teacher_columns

CONFIDENCE = 0.95
N_RESAMPLES = 2000
VALUE_COLUMNS = ("mean_return", "success_rate", "recovery_episodes")


@dataclasses.dataclass(frozen=True)
class Stratum:
    """The runs of one configuration: its key values and per-run columns.

    Attributes:
        key: Configuration values (e.g. ``{"rho": 0.6, "omega": 0.6}``).
        cols: Column name to a (n_runs,) array; ``advised`` is (n_runs, n_teachers).
    """

    key: dict[str, float]
    cols: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.cols["mean_return"])

    def take(self, idx: np.ndarray) -> Stratum:
        """The stratum restricted to (resampled) run indices ``idx``."""
        idx = np.asarray(idx, dtype=np.int64)
        return Stratum(self.key, {k: v[idx] for k, v in self.cols.items()})


Group = list[Stratum]


def _matches(runs: pd.DataFrame, where: Mapping[str, float]) -> pd.Series:
    mask = pd.Series(True, index=runs.index)
    for key, value in where.items():
        if key not in runs:
            return pd.Series(False, index=runs.index)
        mask &= np.isclose(runs[key].astype(float), float(value))
    return mask


def select_group(
    runs: pd.DataFrame, experiment: str, where: Mapping[str, float] | None = None
) -> Group:
    """The strata (one per configuration) of an experiment's runs matching ``where``.

    Args:
        runs: The run table (:func:`mtjax.tables.run_table`).
        experiment: Value of the ``experiment`` column.
        where: Configuration values the runs must have (floats compared with a tolerance).

    Returns:
        One :class:`Stratum` per configuration, empty if nothing matches.
    """
    exp = runs[(runs["experiment"] == experiment) & _matches(runs, where or {})]
    keys = [k for k in DEFAULT_KEYS if k != "experiment" and k in exp]
    advised = teacher_columns(exp)
    strata = []
    for values, part in exp.groupby(keys, sort=True, dropna=False) if keys else [((), exp)]:
        values = values if isinstance(values, tuple) else (values,)
        cols = {c: part[c].to_numpy(float) for c in VALUE_COLUMNS if c in part}
        cols["advised"] = part[advised].to_numpy(float).reshape(len(part), len(advised))
        strata.append(Stratum(dict(zip(keys, map(float, values), strict=True)), cols))
    return strata


def _pooled(group: Group, col: str) -> np.ndarray:
    return np.concatenate([s.cols[col] for s in group]) if group else np.array([])


def _mean(group: Group, col: str = "mean_return") -> float:
    values = _pooled(group, col)
    return float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")


def _counts(group: Group) -> np.ndarray:
    return np.sum([s.cols["advised"].sum(axis=0) for s in group], axis=0)


def _config_means(group: Group, factor: str, other: str) -> dict[float, float]:
    top = max(s.key[other] for s in group)
    return {s.key[factor]: _mean([s]) for s in group if np.isclose(s.key[other], top)}


def threshold(group: Group, factor: str, other: str, boundary: float = 0.0) -> float:
    """Smallest level of ``factor`` from which on the mean return is >= ``boundary``.

    The other factor is held at its highest level. ``inf`` if even the highest level fails.
    """
    means = _config_means(group, factor, other)
    level = float("inf")
    for value in sorted(means, reverse=True):
        if means[value] < boundary:
            break
        level = value
    return level


def eta_sq(group: Group, factor: str) -> float:
    """η² = SS_factor / SS_total of per-run mean return (the type-2 SS of a balanced design)."""
    y = _pooled(group, "mean_return")
    levels = np.concatenate([np.full(len(s), s.key[factor]) for s in group])
    grand = y.mean()
    ss_total = float(((y - grand) ** 2).sum())
    ss = sum(y[levels == v].size * (y[levels == v].mean() - grand) ** 2 for v in np.unique(levels))
    return float(ss / ss_total) if ss_total > 0 else float("nan")


def share(group: Group, teachers: Sequence[int]) -> float:
    """Advised steps of ``teachers`` over all advised steps, pooled over the group."""
    counts = _counts(group)
    total = counts.sum()
    return float(counts[list(teachers)].sum() / total) if total > 0 else float("nan")


def configs_led(group: Group, teacher: int) -> float:
    """Number of configurations whose largest advised count is ``teacher``'s (ties: lowest)."""
    led = [np.argmax(c) == teacher for s in group if (c := s.cols["advised"].sum(axis=0)).sum()]
    return float(sum(led))


def _main(fn: Callable[..., float]) -> Callable[..., float]:
    """A quantity of the main group alone."""
    return lambda groups, context, **kw: fn(groups[0], **kw)


def _pearson(groups: list[Group], context: dict, parameter: str) -> float:
    counts = _counts(groups[0])
    x = np.asarray(context["profiles"][parameter], dtype=float)
    if counts.sum() <= 0 or np.ptp(counts) == 0 or x.size != counts.size:
        return float("nan")
    return float(sps.pearsonr(x, counts / counts.sum())[0])


def _d(groups: list[Group], context: dict) -> float:
    res = cohens_d(_pooled(groups[0], "mean_return"), _pooled(groups[1], "mean_return"))
    return float("nan") if res is None else float(res["d"])


def _improvement(groups: list[Group], context: dict) -> float:
    a, b = _mean(groups[0]), _mean(groups[1])
    return (a - b) / abs(b) if b != 0 else float("nan")


def _cramers_v(group: Group) -> float:
    counts = _counts(group)
    return float(cramers_v_gof(counts)["cramers_v"]) if counts.sum() > 0 else float("nan")


def _below(group: Group, level: float) -> float:
    below = [s for s in group if s.key["rho"] < level - 1e-9 or s.key["omega"] < level - 1e-9]
    return _mean(below)


QUANTITIES: dict[str, Callable[..., float]] = {
    "mean_return": _main(lambda g: _mean(g, "mean_return")),
    "success_rate": _main(lambda g: _mean(g, "success_rate")),
    "recovery_episodes": _main(lambda g: _mean(g, "recovery_episodes")),
    "below_threshold_return": _main(_below),
    "threshold": _main(threshold),
    "eta_sq": _main(eta_sq),
    "eta_sq_difference": _main(lambda g, factor, other: eta_sq(g, factor) - eta_sq(g, other)),
    "share": _main(share),
    "configs_led": _main(configs_led),
    "cramers_v": _main(_cramers_v),
    "diversity": _main(lambda g: selection_diversity(_counts(g) / _counts(g).sum())),
    "pearson": _pearson,
    "cohens_d": _d,
    "improvement": _improvement,
    "difference": lambda groups, context: _mean(groups[0]) - _mean(groups[1]),
}
GROUP_FIELDS = ("quantity", "experiment", "where", "versus")


@dataclasses.dataclass(frozen=True)
class Measured:
    """A measured quantity: point estimate, 95% bootstrap CI, and the runs it used."""

    value: float
    low: float
    high: float
    n_runs: int
    why_missing: str = ""


def groups_of(runs: pd.DataFrame, measure: Mapping) -> list[Group]:
    """The main group and, with ``versus``, the comparison group of a claim's measure."""
    groups = [select_group(runs, measure["experiment"], measure.get("where"))]
    if "versus" in measure:
        versus = measure["versus"]
        groups.append(select_group(runs, versus["experiment"], versus.get("where")))
    return groups


def measure(
    runs: pd.DataFrame,
    spec: Mapping,
    context: dict | None = None,
    n_resamples: int = N_RESAMPLES,
    seed: int = 0,
) -> Measured:
    """Measures one claim's quantity with a stratified 95% percentile-bootstrap CI.

    Args:
        runs: The run table.
        spec: The claim's ``measure`` mapping (quantity, experiment, where, versus, arguments).
        context: Extra inputs of some quantities (``profiles`` for ``pearson``).
        n_resamples: Bootstrap resamples.
        seed: Seed of the bootstrap's generator.

    Returns:
        The :class:`Measured` value; NaN with ``why_missing`` set where the runs lack the data.
    """
    fn = QUANTITIES[spec["quantity"]]
    kwargs = {k: v for k, v in spec.items() if k not in GROUP_FIELDS}
    groups = groups_of(runs, spec)
    n_runs = sum(len(s) for g in groups for s in g)
    if any(not g for g in groups):
        return Measured(np.nan, np.nan, np.nan, n_runs, "no such runs in this output")
    stat = lambda gs: fn(gs, context or {}, **kwargs)  # noqa: E731
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        value = stat(groups)
        if not np.isfinite(value) and value != np.inf:
            return Measured(value, np.nan, np.nan, n_runs, "undefined on these runs")
        low, high = _bootstrap(groups, stat, n_resamples, seed)
    why = "" if np.isfinite([low, high]).any() else "fewer than 2 runs per configuration"
    return Measured(value, low, high, n_runs, why)


def _bootstrap(groups: list[Group], stat, n_resamples: int, seed: int) -> tuple[float, float]:
    strata = [s for g in groups for s in g]
    if min(len(s) for s in strata) < 2:
        return np.nan, np.nan
    sizes = [len(g) for g in groups]

    def statistic(*idx):
        taken = [s.take(i) for s, i in zip(strata, idx, strict=True)]
        cuts = np.cumsum([0, *sizes])
        return stat([taken[a:b] for a, b in zip(cuts[:-1], cuts[1:], strict=True)])

    res = sps.bootstrap(
        [np.arange(len(s)) for s in strata],
        statistic,
        vectorized=False,
        paired=False,
        n_resamples=n_resamples,
        confidence_level=CONFIDENCE,
        method="percentile",
        random_state=np.random.default_rng(seed),
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)
