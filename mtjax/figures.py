"""The paper's figures from the tidy tables, one function per figure, each writing a PNG.

Figures are built on :class:`matplotlib.figure.Figure` directly, so no pyplot state and no GUI
backend is involved. Colours are the Okabe-Ito palette (colour-blind safe) and ``cividis`` for
the heatmap. Each function takes frames from :mod:`mtjax.tables` and an output path, and returns
the path written.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from mtjax.tables import DEFAULT_KEYS, config_labels, moving_average, teacher_columns

DPI = 150
OKABE_ITO = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442")
ROLE_COLOURS = {"best": "#009E73", "medium": "#E69F00", "worst": "#D55E00"}
BIAS_TEACHERS = ("high reward", "low penalty", "balanced", "high penalty", "conservative")
SYMBOLS = {"rho": "ρ", "omega": "ω", "sigma": "σ", "drift_interval": "τ"}
MAX_DRIFT_LINES = 30


def teacher_names(n: int, experiment: str = "") -> list[str]:
    """Display names of ``n`` teachers: the bias profiles' names when ``n == 5`` in ``bias``."""
    if experiment == "bias" and n == len(BIAS_TEACHERS):
        return [f"T{i} {name}" for i, name in enumerate(BIAS_TEACHERS)]
    return [f"T{i}" for i in range(n)]


def _figure(ncols: int = 1, nrows: int = 1, size: tuple[float, float] = (7.0, 4.5)):
    fig = Figure(figsize=size, layout="constrained")
    return fig, fig.subplots(nrows, ncols, squeeze=False).ravel()


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def _of(df: pd.DataFrame, experiment: str) -> pd.DataFrame:
    return df[df["experiment"] == experiment] if "experiment" in df else df


def _matches(df: pd.DataFrame, config: Mapping[str, object]) -> pd.Series:
    """Rows whose key columns equal ``config`` (floats compared with a tolerance)."""
    mask = pd.Series(True, index=df.index)
    for key, value in config.items():
        if key not in df:
            continue
        if isinstance(value, (int, float, np.number)) and pd.api.types.is_numeric_dtype(df[key]):
            mask &= np.isclose(df[key].astype(float), float(value))
        else:
            mask &= df[key] == value
    return mask


def _config_text(config: Mapping[str, object]) -> str:
    parts = [f"{SYMBOLS.get(k, k)}={v:g}" for k, v in config.items() if k in ("rho", "omega")]
    return ", ".join(parts) or ", ".join(f"{SYMBOLS.get(k, k)}={v}" for k, v in config.items())


def _mark_drifts(ax, stop: int, tau: int | None) -> None:
    """Drift events before ``stop`` as light lines when few, else as ticks along the top edge."""
    if not tau or tau <= 0:
        return
    events = np.arange(tau, stop, tau)
    if events.size == 0:
        return
    label = f"drift event (every {tau} episodes)"
    if events.size <= MAX_DRIFT_LINES:
        for i, x in enumerate(events):
            ax.axvline(x, color="grey", lw=0.8, alpha=0.5, ls=":", label=None if i else label)
    else:
        ax.vlines(events, 0.96, 1.0, transform=ax.get_xaxis_transform(), color="grey", lw=0.6)
        ax.plot([], [], color="grey", lw=0.6, label=label + ", ticks at top")


def _curve(curves: pd.DataFrame, mask: pd.Series) -> pd.DataFrame:
    """One configuration's curve, by episode (averaged if several rows share an episode)."""
    cols = ["mean_return", "return_lo", "return_hi", "success_rate", "success_lo", "success_hi"]
    return curves[mask].groupby("episode")[cols].mean().sort_index()


def _band(ax, x, curve: pd.DataFrame, name: str, window: int, colour: str, label: str, **kw):
    mean = "mean_return" if name == "return" else "success_rate"
    scale = 100.0 if name == "success" else 1.0
    smooth = [
        moving_average(curve[c].to_numpy(), window) * scale
        for c in (mean, f"{name}_lo", f"{name}_hi")
    ]
    ax.plot(x, smooth[0], color=colour, lw=1.4, label=label, **kw)
    ax.fill_between(x, smooth[1], smooth[2], color=colour, alpha=0.2, lw=0)


def selection_distribution(
    data: pd.DataFrame,
    path: str | Path,
    experiment: str = "bias",
    profiles: Mapping[str, Sequence[float]] | None = None,
) -> Path:
    """Bar chart of each teacher's selection share (% of advised steps) in one experiment.

    Args:
        data: Run table or summary table (both carry the ``advised_T*`` totals).
        path: PNG to write.
        experiment: Experiment to show.
        profiles: Optional reward parameters per teacher, shown in the legend.

    Returns:
        The path written.
    """
    df = _of(data, experiment)
    counts = df[teacher_columns(df)].sum().to_numpy(dtype=float)
    total = counts.sum()
    shares = 100 * counts / total if total > 0 else np.zeros_like(counts)
    names = teacher_names(counts.size, experiment)
    n_runs = int(df["n_runs"].sum()) if "n_runs" in df else len(df)
    fig, (ax,) = _figure()
    colours = [OKABE_ITO[i % len(OKABE_ITO)] for i in range(counts.size)]
    bars = ax.bar(names, shares, color=colours, edgecolor="black", lw=0.6)
    ax.bar_label(bars, labels=[f"{s:.2f}%" for s in shares], padding=2)
    for i, bar in enumerate(bars):
        extra = ", ".join(
            f"{k}={v[i]:g}" for k, v in (profiles or {}).items() if len(v) == counts.size
        )
        bar.set_label(f"{names[i]} ({extra})" if extra else names[i])
    ax.set_ylim(0, max(shares.max(), 1.0) * 1.15)
    ax.set_xlabel("teacher")
    ax.set_ylabel("selection share (% of advised steps)")
    ax.set_title(
        f"Teacher selection, {experiment} experiment\n{n_runs} runs, {total:,.0f} advised steps"
    )
    ax.tick_params(axis="x", labelsize=8)
    ax.legend(fontsize=8, loc="upper left")
    return _save(fig, path)


def baseline_curve(
    curves: pd.DataFrame,
    path: str | Path,
    drift_interval: int | None = 10,
    window: int = 20,
    experiment: str = "baseline",
) -> Path:
    """Learning curve of Q-learning without teachers under drift: return and success rate.

    Args:
        curves: Output of :func:`mtjax.tables.learning_curve` (unsmoothed is best).
        path: PNG to write.
        drift_interval: τ, for marking drift events (``None``: no marks).
        window: Moving-average window in episodes applied to the mean and its CI bounds.
        experiment: Experiment holding the baseline runs.

    Returns:
        The path written.
    """
    rows = _of(curves, experiment)
    curve = _curve(rows, pd.Series(True, index=rows.index))
    x = curve.index.to_numpy()
    n_seeds = int(rows["n_seeds"].max()) if len(rows) else 0
    fig, axes = _figure(nrows=2, size=(8.0, 6.0))
    for ax, name, ylabel in zip(
        axes, ("return", "success"), ("mean return per episode", "success rate (%)"), strict=True
    ):
        _band(ax, x, curve, name, window, OKABE_ITO[0], f"mean of {n_seeds} seeds, 95% CI")
        _mark_drifts(ax, int(x.max()) + 1 if x.size else 0, drift_interval)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=8, loc="lower right")
    axes[1].set_xlabel("episode")
    axes[0].set_title(f"Q-learning without teachers under drift ({window}-episode moving average)")
    return _save(fig, path)


def heatmap(
    summary: pd.DataFrame, path: str | Path, experiment: str = "drift", value: str = "mean_return"
) -> Path:
    """ρ × ω heatmap of mean return with annotated cells and the zero-return contour.

    Args:
        summary: Output of :func:`mtjax.tables.summary_table`; rows sharing (ρ, ω) are averaged.
        path: PNG to write.
        experiment: Experiment to show.
        value: Column to map.

    Returns:
        The path written.
    """
    grid = _of(summary, experiment).pivot_table(index="rho", columns="omega", values=value)
    z = grid.to_numpy(dtype=float)
    fig, (ax,) = _figure(size=(6.5, 5.2))
    image = ax.imshow(z, origin="lower", cmap="cividis", aspect="auto")
    mid = np.nanmean([np.nanmin(z), np.nanmax(z)]) if np.isfinite(z).any() else 0.0
    for (i, j), v in np.ndenumerate(z):
        if np.isfinite(v):
            ax.text(
                j,
                i,
                f"{v:.2f}",
                ha="center",
                va="center",
                fontsize=8,
                color="white" if v < mid else "black",
            )
    if min(z.shape) >= 2 and np.nanmin(z) < 0 < np.nanmax(z):
        ax.contour(np.ma.masked_invalid(z), levels=[0.0], colors="black", linewidths=2)
        ax.legend(
            handles=[Line2D([], [], color="black", lw=2, label="zero return")],
            loc="upper left",
            fontsize=8,
        )
    ax.set_xticks(range(z.shape[1]), [f"{v:g}" for v in grid.columns])
    ax.set_yticks(range(z.shape[0]), [f"{v:g}" for v in grid.index])
    ax.set_xlabel("advice accuracy ω")
    ax.set_ylabel("teacher availability ρ")
    ax.set_title(f"Mean return per episode, {experiment} experiment")
    fig.colorbar(image, ax=ax, label="mean return per episode (mean over runs)")
    return _save(fig, path)


def trajectories(
    curves: pd.DataFrame,
    path: str | Path,
    configs: Mapping[str, Mapping[str, object]],
    drift_interval: int | None = 10,
    window: int = 20,
    zoom: int = 50,
    experiment: str = "drift",
    baseline: str = "baseline",
) -> Path:
    """Learning curves of chosen configurations against the baseline, whole run and a zoom.

    Args:
        curves: Output of :func:`mtjax.tables.learning_curve` (unsmoothed).
        path: PNG to write.
        configs: Role to key values, e.g. from :func:`pick_best_medium_worst`.
        drift_interval: τ, for marking drift events in the zoom (``None``: no marks).
        window: Moving-average window of the whole-run panel.
        zoom: Number of first episodes shown unsmoothed, with their drift events, on the right.
        experiment: Experiment of the configurations.
        baseline: Experiment drawn dashed as the reference.

    Returns:
        The path written.
    """
    exp = _of(curves, experiment)
    lines = [
        (
            f"{role} ({_config_text(c)})",
            _curve(exp, _matches(exp, c)),
            ROLE_COLOURS.get(role, OKABE_ITO[k]),
            "-",
        )
        for k, (role, c) in enumerate(configs.items())
    ]
    base = _of(curves, baseline)
    if len(base):
        lines.append(
            (
                "baseline (no teachers)",
                _curve(base, pd.Series(True, index=base.index)),
                "black",
                "--",
            )
        )
    fig, (whole, first) = _figure(ncols=2, size=(12.0, 4.6))
    for label, curve, colour, ls in lines:
        x = curve.index.to_numpy()
        _band(whole, x, curve, "return", window, colour, label, ls=ls)
        near = curve[curve.index < zoom]
        _band(first, near.index.to_numpy(), near, "return", 1, colour, label, ls=ls)
    _mark_drifts(first, zoom, drift_interval)
    whole.set_title(f"Whole run ({window}-episode moving average, 95% CI)")
    first.set_title(f"First {zoom} episodes (per episode, 95% CI)")
    for ax in (whole, first):
        ax.set_xlabel("episode")
        ax.set_ylabel("mean return per episode")
    whole.legend(fontsize=8, loc="lower right")
    first.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"Learning under drift: {experiment} configurations vs baseline")
    return _save(fig, path)


def sigma_sweep(
    summary: pd.DataFrame,
    path: str | Path,
    experiment: str = "uncertainty",
    keys: Sequence[str] = DEFAULT_KEYS,
) -> Path:
    """Mean return and success rate against goal-perception noise σ, ± 1 SD across runs.

    Args:
        summary: Output of :func:`mtjax.tables.summary_table`.
        path: PNG to write.
        experiment: Experiment sweeping σ.
        keys: Configuration keys; one line per combination of the keys other than σ.

    Returns:
        The path written.
    """
    df = _of(summary, experiment).sort_values("sigma")
    groups = config_labels(df, [k for k in keys if k != "sigma"])
    fig, (ret, succ) = _figure(ncols=2, size=(11.0, 4.4))
    for k, (label, g) in enumerate(df.groupby(groups, sort=True)):
        colour = OKABE_ITO[k % len(OKABE_ITO)]
        name = "mean ± 1 SD across runs" + ("" if label == "all" else f" ({label})")
        ret.errorbar(
            g["sigma"],
            g["mean_return"],
            yerr=g["std_return"],
            color=colour,
            marker="o",
            capsize=3,
            label=name,
        )
        succ.errorbar(
            g["sigma"],
            100 * g["success_rate"],
            yerr=100 * g["std_success"],
            color=colour,
            marker="s",
            capsize=3,
            label=name,
        )
    ret.set_ylabel("mean return per episode")
    succ.set_ylabel("success rate (%)")
    for ax, what in ((ret, "Mean return"), (succ, "Success rate")):
        ax.set_xlabel("goal-perception noise σ (grid cells)")
        ax.set_title(f"{what} vs σ, {experiment} experiment")
        ax.legend(fontsize=8)
    return _save(fig, path)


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
        summary: Output of :func:`mtjax.tables.summary_table`.
        experiment: Experiment to choose from.
        keys: Configuration keys to report.
        medium: Key values preferred for the medium configuration (``{}``: median rule only).

    Returns:
        ``{"best": {...}, "medium": {...}, "worst": {...}}``, each the key values (without
        ``experiment``) of that configuration.

    Raises:
        ValueError: If the experiment has no rows.
    """
    df = _of(summary, experiment).reset_index(drop=True)
    if df.empty:
        raise ValueError(f"no configurations of experiment {experiment!r}")
    medium = {"rho": 0.6, "omega": 0.6} if medium is None else medium
    best, worst = int(df["mean_return"].idxmax()), int(df["mean_return"].idxmin())
    usable = bool(medium) and all(k in df for k in medium)
    preferred = _matches(df, medium) if usable else pd.Series(False, index=df.index)
    if preferred.any():
        mid = int(preferred.idxmax())
    else:
        rest = df.drop(index=[best, worst]) if len(df) > 2 else df
        mid = int((rest["mean_return"] - df["mean_return"].median()).abs().idxmin())
    cols = [k for k in keys if k in df and k != "experiment"]
    return {
        role: {k: df.at[i, k].item() if hasattr(df.at[i, k], "item") else df.at[i, k] for k in cols}
        for role, i in (("best", best), ("medium", mid), ("worst", worst))
    }
