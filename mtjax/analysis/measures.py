"""Measured quantities of the audit, each with a 95% bootstrap CI over runs.

A claim's ``measure`` names a quantity and the runs it reads: one *group* of runs (an experiment,
optionally one configuration) and, for comparisons, a ``versus`` group. A group is a list of
:class:`Stratum` objects, one per configuration. The bootstrap (``scipy.stats.bootstrap``,
percentile method) resamples runs with replacement within every stratum independently, so each
resample keeps the design (runs per configuration) of the study.

Every quantity is computed for all resamples at once: a resampled stratum's columns carry a
leading resample axis, ``(n_resamples, n_runs)`` (``advised``: ``(n_resamples, n_runs,
n_teachers)``), and the quantities reduce over the run axis. On a group of plain strata they
return a float.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd
from scipy import stats as sps

from mtjax.analysis.stats import cramers_v_gof, pooled_d
from mtjax.analysis.tables import DEFAULT_KEYS, selection_diversity, teacher_columns

CONFIDENCE = 0.95
N_RESAMPLES = 2000
VALUE_COLUMNS = ("mean_return", "success_rate", "recovery_episodes")


@dataclasses.dataclass(frozen=True)
class Stratum:
    """The runs of one configuration: its key values and per-run columns.

    Attributes:
        key: Configuration values (e.g. ``{"rho": 0.6, "omega": 0.6}``).
        cols: Column name to a (n_runs,) array; ``advised`` is (n_runs, n_teachers). A
            resampled stratum (:meth:`take` with 2-D indices) has a leading resample axis.
    """

    key: dict[str, float]
    cols: Mapping[str, np.ndarray]

    def __len__(self) -> int:
        """Runs of the stratum (the run axis, also of a resampled one)."""
        return self.cols["mean_return"].shape[-1]

    def take(self, idx: np.ndarray) -> Stratum:
        """The stratum restricted to run indices ``idx``: (n,), or (n_resamples, n) resamples.

        The columns are gathered when first read, so a quantity pays only for what it reads.
        """
        return Stratum(self.key, _Taken(self.cols, np.asarray(idx, dtype=np.int64)))

    def totals(self, name: str = "advised") -> np.ndarray:
        """Sums over the runs of a (..., n_runs, n_teachers) column: (..., n_teachers)."""
        if isinstance(self.cols, _Taken):
            return self.cols.totals(name)
        return self.cols[name].sum(axis=-2)


class _Taken(Mapping):
    """Columns at run indices ``idx`` (leading axes of ``idx`` first), each gathered once."""

    def __init__(self, cols: Mapping[str, np.ndarray], idx: np.ndarray):
        self._cols, self._idx, self._taken = cols, idx, {}

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._taken:
            v = self._cols[name]
            # a 2-D column one run-indexed column at a time: 1-D gathers are the fast ones
            taken = v[self._idx] if v.ndim == 1 else np.stack([c[self._idx] for c in v.T])
            self._taken[name] = taken if v.ndim == 1 else np.moveaxis(taken, 0, -1)
        return self._taken[name]

    def totals(self, name: str) -> np.ndarray:
        """:meth:`Stratum.totals`, one teacher column at a time, without the gathered array."""
        if name in self._taken:
            return self._taken[name].sum(axis=-2)
        return np.stack([c[self._idx].sum(axis=-1) for c in self._cols[name].T], axis=-1)

    def __iter__(self):
        return iter(self._cols)

    def __len__(self) -> int:
        return len(self._cols)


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
        runs: The run table (:func:`mtjax.analysis.tables.run_table`).
        experiment: Value of the ``experiment`` column.
        where: Configuration values the runs must have (floats compared with a tolerance).

    Returns:
        One :class:`Stratum` per configuration, empty if nothing matches.
    """
    exp = runs[(runs["experiment"] == experiment) & _matches(runs, where or {})]
    keys = [k for k in DEFAULT_KEYS if k != "experiment" and k in exp]
    advised = teacher_columns(exp)
    cols = {c: exp[c].to_numpy(float) for c in VALUE_COLUMNS if c in exp}
    cols["advised"] = np.asfortranarray(
        exp[advised].to_numpy(float).reshape(len(exp), len(advised))
    )  # teacher columns contiguous: a resample gathers them one by one
    if not keys:
        return [Stratum({}, cols)]
    config = exp.groupby(keys, sort=True, dropna=False).ngroup().to_numpy()
    order = np.argsort(config, kind="stable")  # configurations in key order, runs as they come
    values = {k: exp[k].to_numpy(float) for k in keys}
    strata = []
    for rows in np.split(order, np.flatnonzero(np.diff(config[order])) + 1) if len(order) else []:
        key = {k: float(v[rows[0]]) for k, v in values.items()}
        strata.append(Stratum(key, {c: v[rows] for c, v in cols.items()}))
    return strata


def _out(x: np.ndarray | float) -> np.ndarray | float:
    """A 0-d result as a float; one value per resample as an array."""
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


def _pooled(group: Group, col: str) -> np.ndarray:
    """(..., n_runs of the group): the column of all strata, along the run axis."""
    return np.concatenate([s.cols[col] for s in group], axis=-1) if group else np.array([])


def _mean(group: Group, col: str = "mean_return") -> np.ndarray | float:
    """Mean of ``col`` over the group's runs, ignoring NaN; NaN if no value is finite."""
    if not group:
        return float("nan")
    parts = [s.cols[col] for s in group]
    total = sum(np.nansum(x, axis=-1) for x in parts)
    count = sum((~np.isnan(x)).sum(axis=-1) for x in parts)
    finite = np.any([np.isfinite(x).any(axis=-1) for x in parts], axis=0)
    return _out(np.where(finite, total / count, np.nan))


def _counts(group: Group) -> np.ndarray:
    """(..., n_teachers) advised steps of each teacher, summed over the group's runs."""
    return np.sum([s.totals("advised") for s in group], axis=0)


def _config_means(group: Group, factor: str, other: str) -> dict[float, np.ndarray | float]:
    top = max(s.key[other] for s in group)
    return {s.key[factor]: _mean([s]) for s in group if np.isclose(s.key[other], top)}


def threshold(group: Group, factor: str, other: str, boundary: float = 0.0) -> np.ndarray | float:
    """Smallest level of ``factor`` from which on the mean return is >= ``boundary``.

    The other factor is held at its highest level. ``inf`` if even the highest level fails.
    """
    means = _config_means(group, factor, other)
    levels = sorted(means, reverse=True)
    if not levels:
        return float("inf")
    fails = np.stack([np.asarray(means[v]) < boundary for v in levels], axis=-1)
    passed = np.cumprod(~fails, axis=-1).sum(axis=-1)  # levels from the top that all pass
    return _out(np.array([np.inf, *levels])[passed])


def eta_sq(group: Group, factor: str) -> np.ndarray | float:
    """η² = SS_factor / SS_total of per-run mean return (the type-2 SS of a balanced design)."""
    if not group:
        return float("nan")
    ys = [s.cols["mean_return"] for s in group]
    sums = [y.sum(axis=-1) for y in ys]
    n_runs = sum(len(s) for s in group)
    grand = sum(sums) / n_runs
    ss_total = sum(((y - grand[..., None]) ** 2).sum(axis=-1) for y in ys)
    ss = 0.0
    for level in np.unique([s.key[factor] for s in group]):
        at = [i for i, s in enumerate(group) if s.key[factor] == level]
        n = sum(len(group[i]) for i in at)
        ss = ss + n * (sum(sums[i] for i in at) / n - grand) ** 2
    return _out(np.where(ss_total > 0, ss / ss_total, np.nan))


def share(group: Group, teachers: Sequence[int]) -> np.ndarray | float:
    """Advised steps of ``teachers`` over all advised steps, pooled over the group."""
    counts = _counts(group)
    total = counts.sum(axis=-1)
    return _out(np.where(total > 0, counts[..., list(teachers)].sum(axis=-1) / total, np.nan))


def configs_led(group: Group, teacher: int) -> np.ndarray | float:
    """Number of configurations whose largest advised count is ``teacher``'s (ties: lowest)."""
    led = 0.0
    for s in group:
        c = s.totals("advised")
        led = led + ((c.sum(axis=-1) != 0) & (np.argmax(c, axis=-1) == teacher))
    return _out(led)


def _main(fn: Callable[..., np.ndarray | float]) -> Callable[..., np.ndarray | float]:
    """A quantity of the main group alone."""
    return lambda groups, context, **kw: fn(groups[0], **kw)


def _pearson(groups: list[Group], context: dict, parameter: str) -> np.ndarray | float:
    counts = _counts(groups[0])
    x = np.asarray(context["profiles"][parameter], dtype=float)
    if x.size != counts.shape[-1]:
        return float("nan")
    total = counts.sum(axis=-1)
    defined = (total > 0) & (np.ptp(counts, axis=-1) != 0)
    shares = counts / total[..., None]
    r = sps.pearsonr(np.broadcast_to(x, shares.shape), shares, axis=-1).statistic
    return _out(np.where(defined, r, np.nan))


def _d(groups: list[Group], context: dict) -> np.ndarray | float:
    return _out(pooled_d(_pooled(groups[0], "mean_return"), _pooled(groups[1], "mean_return")))


def _improvement(groups: list[Group], context: dict) -> np.ndarray | float:
    a, b = np.asarray(_mean(groups[0])), np.asarray(_mean(groups[1]))
    return _out(np.where(b != 0, (a - b) / np.abs(b), np.nan))


def _cramers_v(group: Group) -> np.ndarray | float:
    counts = _counts(group)
    v = cramers_v_gof(counts)["cramers_v"]
    return _out(np.where(counts.sum(axis=-1) > 0, v, np.nan))


def _diversity(group: Group) -> np.ndarray | float:
    counts = _counts(group)
    return _out(selection_diversity(counts / counts.sum(axis=-1, keepdims=True)))


def _below(group: Group, level: float) -> np.ndarray | float:
    below = [s for s in group if s.key["rho"] < level - 1e-9 or s.key["omega"] < level - 1e-9]
    return _mean(below)


QUANTITIES: dict[str, Callable[..., np.ndarray | float]] = {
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
    "diversity": _main(_diversity),
    "pearson": _pearson,
    "cohens_d": _d,
    "improvement": _improvement,
    "difference": lambda groups, context: _out(
        np.asarray(_mean(groups[0])) - np.asarray(_mean(groups[1]))
    ),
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
    """Percentile CI of ``stat``; all resamples go through ``stat`` at once (``vectorized``)."""
    strata = [s for g in groups for s in g]
    if min(len(s) for s in strata) < 2:
        return np.nan, np.nan
    cuts = np.cumsum([0, *(len(g) for g in groups)])

    def statistic(*idx, axis=-1):
        # idx: one (n_resamples, n_runs) array of resampled run indices per stratum
        taken = [s.take(i) for s, i in zip(strata, idx, strict=True)]
        value = stat([taken[a:b] for a, b in zip(cuts[:-1], cuts[1:], strict=True)])
        return np.broadcast_to(np.asarray(value, dtype=float), idx[0].shape[:-1])

    res = sps.bootstrap(
        [np.arange(len(s)) for s in strata],
        statistic,
        vectorized=True,
        paired=False,
        n_resamples=n_resamples,
        confidence_level=CONFIDENCE,
        method="percentile",
        random_state=np.random.default_rng(seed),
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)
