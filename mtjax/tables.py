"""Tidy tables from per-episode results: one row per run, per configuration, per episode.

Input is the engine's ``episodes`` frame: one row per run and episode, with the configuration
keys, ``seed``, ``episode``, ``return``, ``success``, ``length``, ``advised`` and
``advised_T0`` ... ``advised_T{n-1}``. A run is identified by the keys plus ``seed``. Success
rates stay fractions in [0, 1] here; figures turn them into percentages.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence

import numpy as np
import pandas as pd
from scipy import stats as sps

DEFAULT_KEYS: tuple[str, ...] = ("experiment", "rho", "omega", "sigma", "drift_interval")
NO_DRIFT: frozenset[str] = frozenset({"bias"})  # experiments with a single fixed goal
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
    parts = [df[k].map(lambda v, k=k: f"{k}={_fmt(v)}") for k in varying]
    return pd.concat(parts, axis=1).agg(",".join, axis=1)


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
    tau = int(drift_interval)
    success = np.asarray(success, dtype=bool)
    events = range(tau, len(success), tau)
    recoveries = [_first_true(success[d : d + tau], default=tau) for d in events]
    return float(np.mean(recoveries)) if recoveries else float("nan")


def _first_true(flags: np.ndarray, default: int) -> int:
    hits = np.flatnonzero(flags)
    return int(hits[0]) if hits.size else default


def run_table(
    episodes: pd.DataFrame,
    keys: Sequence[str] = DEFAULT_KEYS,
    no_drift: Collection[str] = NO_DRIFT,
) -> pd.DataFrame:
    """One row per run with its mean metrics, teacher shares and recovery after drift.

    Args:
        episodes: The engine's per-episode frame.
        keys: Configuration key columns.
        no_drift: Experiments without drift; their ``recovery_episodes`` is NaN. Every other
            experiment drifts every ``drift_interval`` episodes (NaN if that column is absent).

    Returns:
        Keys, ``seed``, ``n_episodes``, ``mean_return``, ``success_rate``, ``mean_length``,
        ``steps``, ``advised``, ``advised_share``, ``advised_T*`` (totals), ``share_T*`` (each
        teacher's advised steps over the run's advised steps, NaN without advice) and
        ``recovery_episodes``.
    """
    run_keys = [*present_keys(episodes, keys), "seed"]
    ordered = episodes.sort_values([*run_keys, "episode"], kind="stable")
    grouped = ordered.groupby(run_keys, sort=True, dropna=False)
    counts = ["advised", *teacher_columns(episodes)]
    runs = grouped.agg(
        n_episodes=("episode", "size"),
        mean_return=("return", "mean"),
        success_rate=("success", "mean"),
        mean_length=("length", "mean"),
        steps=("length", "sum"),
    ).join(grouped[counts].sum())
    runs["advised_share"] = runs["advised"] / runs["steps"].where(runs["steps"] > 0)
    runs = _add_shares(runs)
    runs["recovery_episodes"] = [_run_recovery(run, no_drift) for _, run in grouped]
    return runs.reset_index()


def _run_recovery(run: pd.DataFrame, no_drift: Collection[str]) -> float:
    """Recovery of one run (rows sorted by episode); NaN for no-drift experiments."""
    experiment = run["experiment"].iat[0] if "experiment" in run else None
    if "drift_interval" not in run or experiment in no_drift:
        return float("nan")
    return recovery_episodes(run["success"].to_numpy(), run["drift_interval"].iat[0])


def _add_shares(frame: pd.DataFrame) -> pd.DataFrame:
    """Add ``share_T*`` = each teacher's advised steps over all advised steps of the row."""
    cols = teacher_columns(frame)
    total = frame[cols].sum(axis=1)
    shares = frame[cols].div(total.where(total > 0), axis=0)
    shares.columns = [SHARE_PREFIX + c[len(ADVISED_PREFIX) :] for c in cols]
    return frame.join(shares)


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
    counts = ["steps", "advised", *teacher_columns(runs)]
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
    summary = _add_shares(summary)
    share_cols = teacher_columns(summary, SHARE_PREFIX)
    summary["selection_diversity"] = [
        selection_diversity(r) for r in summary[share_cols].to_numpy()
    ]
    return summary.reset_index()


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
    cols = [*run_keys, "episode", "return", "success"]
    df = episodes[cols].sort_values([*run_keys, "episode"], kind="stable")
    df["success"] = df["success"].astype(float)
    by_run = df.groupby(run_keys, sort=False, dropna=False)
    for col in ("return", "success"):
        df[col] = by_run[col].transform(lambda s: moving_average(s.to_numpy(), window))
    grouped = df.groupby([*keys, "episode"], sort=True, dropna=False)
    curve = grouped.agg(
        n_seeds=("seed", "size"),
        mean_return=("return", "mean"),
        sd_return=("return", "std"),
        success_rate=("success", "mean"),
        sd_success=("success", "std"),
    )
    n = curve["n_seeds"].to_numpy()
    half = sps.t.ppf(0.975, np.maximum(n - 1, 1)) / np.sqrt(n)
    half = np.where(n > 1, half, np.nan)
    for name, mean, sd in (
        ("return", "mean_return", "sd_return"),
        ("success", "success_rate", "sd_success"),
    ):
        curve[f"{name}_lo"] = curve[mean] - half * curve[sd]
        curve[f"{name}_hi"] = curve[mean] + half * curve[sd]
    curve["window"] = int(window)
    return curve.drop(columns=["sd_return", "sd_success"]).reset_index()
