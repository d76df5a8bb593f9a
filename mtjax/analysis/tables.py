"""Tidy tables from per-episode results: one row per run, per configuration, per episode.

Input is the engine's ``episodes`` frame: one row per run and episode, with the configuration
keys, ``seed``, ``episode``, ``return``, ``success``, ``length``, ``advised``,
``advised_T0`` ... ``advised_T{n-1}`` and the counters of :data:`mtjax.engine.metrics.COUNTERS`.
A run is identified by the keys plus ``seed``. Success rates stay fractions in [0, 1] here;
figures turn them into percentages.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from scipy import special

from mtjax.engine.metrics import COUNTERS, share_column

CONFIG_KEYS: tuple[str, ...] = ("experiment", "rho", "omega", "sigma", "drift_interval")
STRATEGY_KEYS: tuple[str, ...] = ("budget", "threshold", "ask_threshold")  # where they were set
DEFAULT_KEYS: tuple[str, ...] = CONFIG_KEYS + STRATEGY_KEYS
ADVISED_PREFIX = "advised_T"
SHARE_PREFIX = "share_T"


def teacher_columns(df: pd.DataFrame, prefix: str = ADVISED_PREFIX) -> list[str]:
    """Names of the per-teacher columns, ordered by teacher index.

    Args:
        df: Any frame with columns ``{prefix}0``, ``{prefix}1``, ...
        prefix: Column prefix, ``"advised_T"`` or ``"share_T"``.

    Returns:
        The matching column names sorted by their integer suffix (empty if none).
    """
    cols = [c for c in df.columns if c.startswith(prefix) and c[len(prefix) :].isdigit()]
    return sorted(cols, key=lambda c: int(c[len(prefix) :]))


def present_keys(df: pd.DataFrame, keys: Sequence[str]) -> list[str]:
    """The configuration keys that ``df`` has, in order (absent keys are simply not split on)."""
    return [k for k in keys if k in df.columns]


def config_labels(df: pd.DataFrame, keys: Sequence[str] = DEFAULT_KEYS) -> pd.Series:
    """Readable configuration labels such as ``"rho=0.6,omega=0.8"``.

    Only the keys (other than ``experiment``) that take more than one value in ``df`` are named,
    so labels stay short; if none varies every row is labelled ``"all"``.

    Args:
        df: Frame holding the key columns.
        keys: Configuration key columns.

    Returns:
        A string Series aligned with ``df``.
    """
    varying = [k for k in keys if k != "experiment" and k in df and df[k].nunique() > 1]
    if not varying:
        return pd.Series("all", index=df.index)
    # each key's distinct values formatted once, then joined column-wise
    parts = [df[k].map({v: f"{k}={_fmt(v)}" for v in df[k].unique()}) for k in varying]
    return parts[0].str.cat(parts[1:], sep=",").rename(None)


def _fmt(value: object) -> str:
    return f"{value:g}" if isinstance(value, (float, np.floating)) else str(value)


def recovery_episodes(success: np.ndarray, drift_interval: int | None) -> float:
    """Mean number of episodes after a drift until the first successful episode.

    Drift events are at episodes τ, 2τ, ... (episode 0 is not a drift). For an event at ``d`` the
    recovery is the ``k`` for which ``d + k`` is the first success in ``[d, d + τ)``; ``k = 0``
    when the first episode after the drift succeeds. A phase without any success is censored at
    ``τ`` (the recovery is at least τ; counting it as τ keeps never-recovering runs worst instead
    of dropping them). A last phase cut short by the end of the run is treated the same way.

    Args:
        success: Boolean success per episode, indexed by episode (0-based, contiguous).
        drift_interval: τ; ``None`` or ``<= 0`` means no drift.

    Returns:
        The mean recovery over drift events, or NaN without drift or without any drift event.
    """
    if drift_interval is None or not np.isfinite(drift_interval) or drift_interval <= 0:
        return float("nan")
    return float(_recoveries(np.asarray(success, dtype=bool)[None, :], int(drift_interval))[0])


def _recoveries(success: np.ndarray, tau: int) -> np.ndarray:
    """:func:`recovery_episodes` of each row of a (n_runs, n_episodes) success matrix."""
    n_runs, length = success.shape
    n_events = len(range(tau, length, tau))
    if n_events == 0:
        return np.full(n_runs, np.nan)
    phases = np.zeros((n_runs, (n_events + 1) * tau), dtype=bool)  # the last one maybe cut short
    phases[:, :length] = success
    phases = phases[:, tau:].reshape(n_runs, n_events, tau)
    first = np.where(phases.any(axis=-1), phases.argmax(axis=-1), tau)  # censored at tau
    return first.mean(axis=-1)


def run_table(episodes: pd.DataFrame, keys: Sequence[str] = DEFAULT_KEYS) -> pd.DataFrame:
    """One row per run with its mean metrics, teacher shares and recovery after drift.

    Args:
        episodes: The engine's per-episode frame.
        keys: Configuration key columns. A run drifts every ``drift_interval`` episodes; its
            ``recovery_episodes`` is NaN where that is 0 (one fixed goal) or the column absent.

    Returns:
        Keys, ``seed``, ``n_episodes``, ``mean_return``, ``success_rate``, ``mean_length``,
        ``steps``, ``advised``, ``advised_share``, ``advised_T*`` (totals), ``share_T*`` (each
        teacher's advised steps over the run's advised steps, NaN without advice), the counters
        and their shares (``wrong_advice_share``), ``budget_spent_episode`` (the episode in
        which the advice budget ran out, NaN if it never did) and ``recovery_episodes``.
    """
    run_keys = [*present_keys(episodes, keys), "seed"]
    rows, starts, rank = _run_stretches(episodes, run_keys)
    sizes = np.diff(np.append(starts, len(rows)))
    stretch = np.repeat(np.arange(len(starts)), sizes)  # rising, so pandas reduces each stretch
    counts = ["advised", *teacher_columns(episodes), *counter_columns(episodes)]
    budget = ["budget_left"] if "budget_left" in episodes.columns else []
    values = ["episode", "return", "success", "length", *counts, *budget]
    grouped = rows[values].groupby(stretch, sort=True)
    runs = grouped.agg(
        n_episodes=("episode", "size"),
        mean_return=("return", "mean"),
        success_rate=("success", "mean"),
        mean_length=("length", "mean"),
        steps=("length", "sum"),
    ).join(grouped[counts].sum())
    firsts = rows.iloc[starts]  # a row of every run
    runs.index = pd.MultiIndex.from_frame(firsts[run_keys])
    runs["advised_share"] = runs["advised"] / runs["steps"].where(runs["steps"] > 0)
    runs = _add_counter_shares(_add_shares(runs))
    if budget:
        out = (rows["budget_left"] <= 0).to_numpy()
        spent = rows["episode"][out].groupby(stretch[out]).min()
        runs["budget_spent_episode"] = spent.reindex(range(len(runs))).to_numpy(float)
    runs["recovery_episodes"] = _run_recoveries(
        rows["success"].to_numpy(bool), firsts, sizes, starts
    )
    return runs.iloc[np.argsort(rank)].reset_index()


def _run_stretches(
    episodes: pd.DataFrame, run_keys: list[str]
) -> tuple[pd.DataFrame, np.ndarray, np.ndarray]:
    """The episodes with each run's rows as one stretch in episode order, and where they lie.

    The engine writes every run's rows so, and then the frame itself is returned: nothing is
    copied, and each stretch's rows reach pandas in the order they would in key order, so the
    sums are the same. Otherwise the rows are taken run by run in key order (a stable sort).

    Returns:
      The frame, where each stretch starts (ascending), and each stretch's run in key order
      (the number ``groupby(run_keys, sort=True, dropna=False).ngroup()`` gives it).
    """
    first, codes = _stretch_runs(episodes, run_keys)
    bounds = np.append(first, len(episodes))
    episode = episodes["episode"].to_numpy()
    rising = np.diff(episode) >= 0
    rising[bounds[1:-1] - 1] = True  # a step from one stretch into the next is not within a run
    if len(np.unique(codes)) == len(codes) and rising.all():
        return episodes, first, codes
    run = np.repeat(codes, np.diff(bounds))
    order = np.lexsort((episode, run))  # stable
    sizes = np.bincount(run)  # runs are numbered 0 .. n - 1
    starts = np.cumsum(sizes) - sizes
    return episodes.take(order).reset_index(drop=True), starts, np.arange(len(starts))


def _runs_in_episode_order(
    episodes: pd.DataFrame, run_keys: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    """Each row's run (numbered in key order) and the row order run by run, by episode.

    The order is that of a stable sort by run keys and episode, taken without sorting the
    frame where every run's rows already come in episode order (the engine writes them so).
    """
    first, codes = _stretch_runs(episodes, run_keys)
    run = np.repeat(codes, np.diff(np.append(first, len(episodes))))
    episode = episodes["episode"].to_numpy()
    order = np.argsort(run, kind="stable")
    same_run = run[order][1:] == run[order][:-1]
    if not (np.diff(episode[order]) >= 0)[same_run].all():
        order = np.lexsort((episode, run))  # stable too
    return run, order


def _stretch_runs(episodes: pd.DataFrame, run_keys: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Where each stretch of rows with the same run keys starts, and its run in key order.

    Only the first row of each stretch (a key differs from the row before) is grouped; runs are
    numbered as ``groupby(run_keys, sort=True, dropna=False).ngroup()`` numbers them.
    """
    n = len(episodes)
    starts = np.zeros(n, dtype=bool)
    starts[:1] = True
    for k in run_keys:
        col = episodes[k]
        if isinstance(col.dtype, np.dtype):
            x = col.to_numpy()
            differs = x[1:] != x[:-1]
            if x.dtype.kind == "f":  # NaN is one key value, as groupby(dropna=False) has it
                differs &= ~(np.isnan(x[1:]) & np.isnan(x[:-1]))
            starts[1:] |= differs
        else:  # e.g. Arrow strings
            starts[1:] |= col.ne(col.shift()).to_numpy(bool, na_value=True)[1:]
    first = np.flatnonzero(starts)
    heads = episodes[run_keys].iloc[first]
    return first, heads.groupby(run_keys, sort=True, dropna=False).ngroup().to_numpy()


def _run_recoveries(
    success: np.ndarray,
    firsts: pd.DataFrame,
    sizes: np.ndarray,
    starts: np.ndarray,
) -> np.ndarray:
    """Each run's :func:`recovery_episodes`.

    Args:
        success: Success per episode, run by run in episode order.
        firsts: The first row of each run.
        sizes: Episodes of each run.
        starts: Where each run's episodes begin in ``success``.
    """
    out = np.full(len(sizes), np.nan)
    if "drift_interval" not in firsts or not len(sizes):
        return out
    tau = firsts["drift_interval"].to_numpy(float)
    drifts = np.isfinite(tau) & (tau > 0)
    taus = np.where(drifts, tau, 0).astype(np.int64)
    for size, t in set(zip(sizes[drifts], taus[drifts], strict=True)):
        which = np.flatnonzero(drifts & (sizes == size) & (taus == t))
        out[which] = _recoveries(success[starts[which][:, None] + np.arange(size)], int(t))
    return out


def _add_shares(frame: pd.DataFrame) -> pd.DataFrame:
    """Add ``share_T*`` = each teacher's advised steps over all advised steps of the row."""
    cols = teacher_columns(frame)
    total = frame[cols].sum(axis=1)
    shares = frame[cols].div(total.where(total > 0), axis=0)
    shares.columns = [SHARE_PREFIX + c[len(ADVISED_PREFIX) :] for c in cols]
    return frame.join(shares)


def counter_columns(frame: pd.DataFrame) -> list[str]:
    """The columns of :data:`mtjax.engine.metrics.COUNTERS` that ``frame`` has."""
    return [c.name for c in COUNTERS if c.name in frame.columns]


def _add_counter_shares(frame: pd.DataFrame) -> pd.DataFrame:
    """``{name}_share``: each counter's total over its ``share_of`` total (NaN where 0)."""
    for c in COUNTERS:
        if c.share_of and c.name in frame.columns:
            total = frame[c.share_of]
            frame[share_column(c)] = frame[c.name] / total.where(total > 0)
    return frame


def selection_diversity(shares: np.ndarray) -> float | np.ndarray:
    """Normalised Shannon entropy of teacher shares: 0 one teacher only, 1 uniform.

    Args:
        shares: Shares of the ``k`` teachers (summing to 1), possibly NaN; a (..., k) array
            gives one value per leading index.

    Returns:
        ``H(shares) / log k`` (a float for 1-D shares), NaN where the shares are undefined or
        ``k < 2``.
    """
    p = np.asarray(shares, dtype=float)
    k = p.shape[-1] if p.ndim else 0
    if k < 2:
        return float("nan") if p.ndim <= 1 else np.full(p.shape[:-1], np.nan)
    positive = p > 0
    terms = np.where(positive, p * np.log(np.where(positive, p, 1.0)), 0.0)
    h = np.where(np.isfinite(p).all(axis=-1), -terms.sum(axis=-1) / np.log(k), np.nan)
    return float(h) if h.ndim == 0 else h


def summary_table(runs: pd.DataFrame, keys: Sequence[str] = DEFAULT_KEYS) -> pd.DataFrame:
    """One row per configuration, aggregated over its runs.

    Args:
        runs: Output of :func:`run_table`.
        keys: Configuration key columns.

    Returns:
        Keys, ``n_runs``, ``mean_return``, ``std_return`` (across runs, ddof=1),
        ``success_rate``, ``std_success``, ``mean_length``, ``advised_share``, ``advised_T*``
        (totals), ``share_T*`` (from the summed counts), ``selection_diversity`` (normalised
        entropy of those shares) and ``recovery_episodes`` (mean over runs, ignoring NaN).
    """
    grouped = runs.groupby(present_keys(runs, keys), sort=True, dropna=False)
    counts = ["steps", "advised", *teacher_columns(runs), *counter_columns(runs)]
    summary = grouped.agg(
        n_runs=("seed", "size"),
        mean_return=("mean_return", "mean"),
        std_return=("mean_return", "std"),
        success_rate=("success_rate", "mean"),
        std_success=("success_rate", "std"),
        mean_length=("mean_length", "mean"),
        recovery_episodes=("recovery_episodes", "mean"),
    ).join(grouped[counts].sum())
    summary["advised_share"] = summary["advised"] / summary["steps"].where(summary["steps"] > 0)
    summary = _add_counter_shares(_add_shares(summary))
    share_cols = teacher_columns(summary, SHARE_PREFIX)
    summary["selection_diversity"] = [
        selection_diversity(r) for r in summary[share_cols].to_numpy()
    ]
    return summary.reset_index()


def t_half_width(n: np.ndarray) -> np.ndarray:
    """Per mean over ``n`` values, the half-width of its 95% t-interval in standard deviations:
    the Student-t quantile over √n (NaN below two values). ``scipy.special`` computes the
    quantile, as ``scipy.stats.t.ppf`` does, without loading ``scipy.stats``."""
    n = np.asarray(n, float)
    half = special.stdtrit(np.maximum(n - 1, 1), 0.975) / np.sqrt(n)
    return np.where(n > 1, half, np.nan)


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average; the first ``window - 1`` points average what exists so far.

    Args:
        values: 1-D series.
        window: Number of points averaged (1 returns the input as floats).

    Returns:
        An array of the same length.
    """
    x = np.asarray(values, dtype=float)
    if window <= 1 or x.size == 0:
        return x
    csum = np.cumsum(np.insert(x, 0, 0.0))
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(idx - window, 0)
    return (csum[idx] - csum[lo]) / (idx - lo)


def curve_columns(episodes: pd.DataFrame, keys: Sequence[str] = DEFAULT_KEYS) -> list[str]:
    """The columns of ``episodes`` that :func:`learning_curve` reads (select them before
    filtering rows: a copy of a few columns instead of every one)."""
    return [*present_keys(episodes, keys), "seed", "episode", "return", "success"]


def learning_curve(
    episodes: pd.DataFrame, keys: Sequence[str] = DEFAULT_KEYS, window: int = 1
) -> pd.DataFrame:
    """Mean return and success per configuration and episode, with a 95% CI across seeds.

    Each seed's series is smoothed first (trailing moving average of ``window`` episodes), so the
    interval is the exact t-interval of the smoothed curve.

    Args:
        episodes: The engine's per-episode frame.
        keys: Configuration key columns.
        window: Moving-average window in episodes (1: no smoothing).

    Returns:
        Keys, ``episode``, ``n_seeds``, ``mean_return``, ``return_lo``, ``return_hi``,
        ``success_rate``, ``success_lo``, ``success_hi`` and ``window``. The bounds are NaN with
        fewer than two seeds.
    """
    keys = present_keys(episodes, keys)
    run_keys = [*keys, "seed"]
    cols = curve_columns(episodes, keys)
    df = episodes[cols].take(_runs_in_episode_order(episodes, run_keys)[1])
    df["success"] = df["success"].astype(float)
    if window > 1:
        by_run = df.groupby(run_keys, sort=False, dropna=False)
        for col in ("return", "success"):
            df[col] = by_run[col].transform(lambda s: moving_average(s.to_numpy(), window))
    else:  # what moving_average returns for a window of 1
        df["return"] = df["return"].astype(float)
    grouped = df.groupby([*keys, "episode"], sort=True, dropna=False)
    curve = grouped.agg(
        n_seeds=("seed", "size"),
        mean_return=("return", "mean"),
        sd_return=("return", "std"),
        success_rate=("success", "mean"),
        sd_success=("success", "std"),
    )
    half = t_half_width(curve["n_seeds"].to_numpy())
    for name, mean, sd in (
        ("return", "mean_return", "sd_return"),
        ("success", "success_rate", "sd_success"),
    ):
        curve[f"{name}_lo"] = curve[mean] - half * curve[sd]
        curve[f"{name}_hi"] = curve[mean] + half * curve[sd]
    curve["window"] = int(window)
    return curve.drop(columns=["sd_return", "sd_success"]).reset_index()


def experiment_rows(df: pd.DataFrame, experiment: str) -> pd.DataFrame:
    """The rows of ``experiment`` (all of ``df`` where it has no ``experiment`` column)."""
    return df[df["experiment"] == experiment] if "experiment" in df else df


def matches(df: pd.DataFrame, config: Mapping[str, object]) -> pd.Series:
    """Rows whose key columns equal ``config`` (floats compared with a tolerance)."""
    mask = pd.Series(True, index=df.index)
    for key, value in ((k, v) for k, v in config.items() if k in df):
        numeric = isinstance(value, (int, float, np.number)) and df[key].dtype.kind in "iuf"
        mask &= np.isclose(df[key].astype(float), value) if numeric else df[key] == value
    return mask


def pick_best_medium_worst(
    summary: pd.DataFrame,
    experiment: str = "drift",
    keys: Sequence[str] = DEFAULT_KEYS,
    medium: Mapping[str, float] | None = None,
) -> dict[str, dict]:
    """Best, a medium and the worst configuration of an experiment, by mean return.

    Best has the highest ``mean_return`` and worst the lowest. Medium is the configuration
    matching ``medium`` (default ρ = ω = 0.6, the paper's choice) if the experiment has it,
    otherwise the one closest to the median of the mean returns among the rest (ties: first).

    Args:
        summary: Output of :func:`summary_table`.
        experiment: Experiment to choose from.
        keys: Configuration keys to report.
        medium: Key values preferred for the medium configuration (``{}``: median rule only).

    Returns:
        ``{"best": {...}, "medium": {...}, "worst": {...}}``, each the key values (without
        ``experiment``) of that configuration.

    Raises:
        ValueError: If the experiment has no rows.
    """
    df = experiment_rows(summary, experiment).reset_index(drop=True)
    if df.empty:
        raise ValueError(f"no configurations of experiment {experiment!r}")
    medium = {"rho": 0.6, "omega": 0.6} if medium is None else medium
    best, worst = int(df["mean_return"].idxmax()), int(df["mean_return"].idxmin())
    usable = bool(medium) and all(k in df for k in medium)
    preferred = matches(df, medium) if usable else pd.Series(False, index=df.index)
    if preferred.any():
        mid = int(preferred.idxmax())
    else:
        rest = df.drop(index=[best, worst]) if len(df) > 2 else df
        mid = int((rest["mean_return"] - df["mean_return"].median()).abs().idxmin())
    cols = [k for k in keys if k in df and k != "experiment"]
    plain = df[cols].astype(object)  # numpy scalars -> Python values
    return {
        role: plain.loc[i].to_dict()
        for role, i in (("best", best), ("medium", mid), ("worst", worst))
    }
