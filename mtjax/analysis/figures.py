"""The paper's figures from the tidy tables, one function per figure, each writing a PNG.

Figures are built on :class:`matplotlib.figure.Figure` directly, so no pyplot state and no GUI
backend is involved. Colours are the Okabe-Ito palette (colour-blind safe) and ``cividis`` for
the heatmap. Each function takes frames from :mod:`mtjax.analysis.tables` and an output
path, and returns the path written; given ``path=None`` it writes nothing and returns the
:class:`~matplotlib.figure.Figure`, whose artists hold the data drawn (the tests read them back).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib import patheffects
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from mtjax.analysis.tables import (
    DEFAULT_KEYS,
    config_labels,
    experiment_rows,
    matches,
    moving_average,
    t_half_width,
    teacher_columns,
)

DPI = 150
OKABE_ITO = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442")
ROLE_COLOURS = {"best": "#009E73", "medium": "#E69F00", "worst": "#D55E00"}
SYMBOLS = {"rho": "ρ", "omega": "ω"}
MAX_DRIFT_LINES = 30


def _default_names(n: int) -> list[str]:
    return [f"T{i}" for i in range(n)]


def _figure(ncols: int = 1, nrows: int = 1, size: tuple[float, float] = (7.0, 4.5)):
    fig = Figure(figsize=size, layout="constrained")
    return fig, fig.subplots(nrows, ncols, squeeze=False).ravel()


def _save(fig: Figure, path: str | Path | None) -> Path | Figure:
    """Writes ``fig`` to ``path`` and returns the path; with no path, returns ``fig`` itself."""
    if path is None:
        return fig
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def _config_text(config: Mapping[str, object]) -> str:
    return ", ".join(f"{SYMBOLS[k]}={v:g}" for k, v in config.items() if k in SYMBOLS)


def _mark_drifts(ax, stop: int, tau: int | None) -> None:
    """Drift events before ``stop`` as light lines when few, else as ticks along the top edge."""
    events = np.arange(tau, stop, tau) if tau and tau > 0 else np.array([])
    label = f"drift event (every {tau} episodes)"
    if 0 < events.size <= MAX_DRIFT_LINES:
        for i, x in enumerate(events):
            ax.axvline(x, color="grey", lw=0.8, alpha=0.5, ls=":", label=None if i else label)
    elif events.size:
        ax.vlines(events, 0.96, 1.0, transform=ax.get_xaxis_transform(), color="grey", lw=0.6)
        ax.plot([], [], color="grey", lw=0.6, label=label + ", ticks at top")


def _curve(curves: pd.DataFrame, mask: pd.Series | None = None) -> pd.DataFrame:
    """One configuration's curve, by episode (averaged if several rows share an episode)."""
    cols = ["mean_return", "return_lo", "return_hi", "success_rate", "success_lo", "success_hi"]
    rows = curves if mask is None else curves[mask]
    return rows.groupby("episode")[cols].mean().sort_index()


def _smoothing(curves: pd.DataFrame, window: int) -> str:
    """How a plotted curve was smoothed, for titles."""
    own = int(curves["window"].max()) if "window" in curves and len(curves) else 1
    w = window if window > 1 else own
    return f"{w}-episode moving average" if w > 1 else "per episode"


def _line(
    ax, curve: pd.DataFrame, name: str, window: int, colour: str, label: str, **kw
) -> np.ndarray:
    """Draws the seed mean of ``name`` ("return" or "success", in %) and returns it; with its
    95% CI band only when it is drawn as given (``window <= 1``), since smoothing the bounds
    would not give a CI."""
    mean = "mean_return" if name == "return" else "success_rate"
    scale = 100.0 if name == "success" else 1.0
    x, y = curve.index.to_numpy(), moving_average(curve[mean].to_numpy(), window) * scale
    ax.plot(x, y, color=colour, lw=1.4, label=label, **kw)
    if window <= 1:
        lo, hi = curve[f"{name}_lo"] * scale, curve[f"{name}_hi"] * scale
        ax.fill_between(x, lo, hi, color=colour, alpha=0.2, lw=0)
    return y


def _keep_lines_in_view(ax, lines: Sequence[np.ndarray], factor: float = 3.0) -> bool:
    """Limits the y axis to the plotted means (with a margin) where confidence bands would
    stretch it over ``factor`` times their spread, as with two seeds (t = 12.7). Returns
    whether it did, so the figure can say that the bands are cut off."""
    values = np.concatenate([np.asarray(y, float).ravel() for y in lines]) if lines else []
    values = values[np.isfinite(values)] if len(values) else values
    if not len(values):
        return False
    lo, hi = values.min(), values.max()
    pad = max(0.15 * (hi - lo), 0.5)
    bottom, top = ax.get_ylim()
    if top - bottom <= factor * (hi - lo + 2 * pad):
        return False
    ax.set_ylim(lo - pad, hi + pad)
    return True


def selection_distribution(
    data: pd.DataFrame,
    path: str | Path | None,
    experiment: str = "bias",
    profiles: Mapping[str, Sequence[float]] | None = None,
    names: Sequence[str] | None = None,
) -> Path | Figure:
    """Bar chart of each teacher's selection share (% of advised steps) in one experiment.

    The bars are labelled on the axis with the teachers' names (``names``, e.g. ``T0 goal
    (0, 0)``); reward parameters, when given, go in a legend below the axes, so nothing covers
    the bars or their percentages.

    Args:
        data: Run table or summary table (both carry the ``advised_T*`` totals).
        path: PNG to write (None: return the Figure instead).
        experiment: Experiment to show.
        profiles: Optional reward parameters per teacher, shown in the legend.
        names: The teachers' display names (default ``T0``, ``T1``, ...).

    Returns:
        The path written.
    """
    df = experiment_rows(data, experiment)
    counts = df[teacher_columns(df)].sum().to_numpy(dtype=float)
    total = counts.sum()
    shares = 100 * counts / total if total > 0 else np.zeros_like(counts)
    names = list(names) if names and len(names) == counts.size else _default_names(counts.size)
    n_runs = int(df["n_runs"].sum()) if "n_runs" in df else len(df)
    fig, (ax,) = _figure()
    colours = [OKABE_ITO[i % len(OKABE_ITO)] for i in range(counts.size)]
    bars = ax.bar(range(counts.size), shares, color=colours, edgecolor="black", lw=0.6)
    ax.bar_label(bars, labels=[f"{s:.2f}%" for s in shares], padding=2, fontsize=9)
    ax.set_xticks(range(counts.size), names, fontsize=8)
    params = {k: v for k, v in (profiles or {}).items() if len(v) == counts.size}
    if params:  # below the axis labels: constrained layout makes room, nothing covers the bars
        for i, bar in enumerate(bars):
            bar.set_label(", ".join([names[i], *(f"{k}={v[i]:g}" for k, v in params.items())]))
        where = {"loc": "upper center", "bbox_to_anchor": (0.5, -0.16), "ncols": 2}
        ax.legend(fontsize=8, frameon=False, **where)
    ax.set_ylim(0, max(shares.max(), 1.0) * 1.15)
    ax.set_xlabel("teacher")
    ax.set_ylabel("selection share (% of advised steps)")
    ax.set_title(
        f"Teacher selection, {experiment} experiment\n{n_runs} runs, {total:,.0f} advised steps"
    )
    return _save(fig, path)


def baseline_curve(
    curves: pd.DataFrame,
    path: str | Path | None,
    drift_interval: int | None = 10,
    window: int = 20,
    experiment: str = "baseline",
) -> Path | Figure:
    """Learning curve of Q-learning without teachers under drift: return and success rate.

    Args:
        curves: Output of :func:`mtjax.analysis.tables.learning_curve`.
        path: PNG to write (None: return the Figure instead).
        drift_interval: τ, for marking drift events (``None``: no marks).
        window: Moving average applied to the seed mean here; with ``1`` the curves are drawn
            as given, with their 95% CI across seeds (smooth them in ``learning_curve`` then).
        experiment: Experiment holding the baseline runs.

    Returns:
        The path written.
    """
    rows = experiment_rows(curves, experiment)
    curve = _curve(rows)
    n_seeds = int(rows["n_seeds"].max()) if len(rows) else 0
    label = f"mean of {n_seeds} seeds" + (", 95% CI" if window <= 1 else "")
    fig, axes = _figure(nrows=2, size=(8.0, 6.0))
    ylabels = {"return": "mean return per episode", "success": "success rate (%)"}
    for ax, (name, ylabel) in zip(axes, ylabels.items(), strict=True):
        _line(ax, curve, name, window, OKABE_ITO[0], label)
        _mark_drifts(ax, int(curve.index.max()) + 1 if len(curve) else 0, drift_interval)
        ax.set_ylabel(ylabel)
    handles = axes[0].get_legend_handles_labels()[0]  # below the panels: clear of the ticks
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
    axes[1].set_xlabel("episode")
    axes[0].set_title(f"Q-learning without teachers under drift ({_smoothing(rows, window)})")
    return _save(fig, path)


def heatmap(
    summary: pd.DataFrame, path: str | Path | None, experiment: str = "drift"
) -> Path | Figure:
    """ρ × ω heatmap of mean return with annotated cells and the zero-return contour.

    Args:
        summary: Output of :func:`mtjax.analysis.tables.summary_table`; rows sharing (ρ, ω)
            are averaged.
        path: PNG to write (None: return the Figure instead).
        experiment: Experiment to show.

    Returns:
        The path written.

    Raises:
        ValueError: If the experiment has no (ρ, ω) rows.
    """
    rows = experiment_rows(summary, experiment)
    grid = rows.pivot_table(index="rho", columns="omega", values="mean_return")
    z = grid.to_numpy(dtype=float)
    if not np.isfinite(z).any():
        raise ValueError(f"no mean returns of experiment {experiment!r}")
    fig, (ax,) = _figure(size=(6.5, 5.6))
    image = ax.imshow(z, origin="lower", cmap="cividis", aspect="auto")
    lo, hi = np.nanmin(z), np.nanmax(z)
    text = {"ha": "center", "va": "center", "fontsize": 8, "zorder": 3}
    for (i, j), v in np.ndenumerate(z):
        if np.isfinite(v):
            dark = v < (lo + hi) / 2
            halo = [patheffects.withStroke(linewidth=1.5, foreground="black" if dark else "white")]
            colour = "white" if dark else "black"
            ax.text(j, i, f"{v:.2f}", color=colour, path_effects=halo, **text)
    if min(z.shape) >= 2 and lo < 0 < hi:
        ax.contour(np.ma.masked_invalid(z), levels=[0.0], colors="black", linewidths=2)
        zero = Line2D([], [], color="black", lw=2, label="zero return (success boundary)")
        fig.legend(handles=[zero], loc="outside lower center", fontsize=8)
    ax.set_xticks(range(z.shape[1]), [f"{v:g}" for v in grid.columns])
    ax.set_yticks(range(z.shape[0]), [f"{v:g}" for v in grid.index])
    ax.set_xlabel("advice accuracy ω")
    ax.set_ylabel("teacher availability ρ")
    ax.set_title(f"Mean return per episode, {experiment} experiment")
    fig.colorbar(image, ax=ax, label="mean return per episode (mean over runs)")
    return _save(fig, path)


def trajectories(
    curves: pd.DataFrame,
    path: str | Path | None,
    configs: Mapping[str, Mapping[str, object]],
    drift_interval: int | None = 10,
    window: int = 20,
    zoom: int = 50,
    experiment: str = "drift",
    baseline: str = "baseline",
) -> Path | Figure:
    """Learning curves of chosen configurations against the baseline, whole run and a zoom.

    Args:
        curves: Output of :func:`mtjax.analysis.tables.learning_curve` (unsmoothed).
        path: PNG to write (None: return the Figure instead).
        configs: Role to key values, e.g. from :func:`mtjax.analysis.tables.pick_best_medium_worst`.
        drift_interval: τ, for marking drift events in the zoom (``None``: no marks).
        window: Moving-average window of the whole-run panel.
        zoom: Number of first episodes shown as given (with CI and drift events) on the right.
        experiment: Experiment of the configurations.
        baseline: Experiment drawn dashed as the reference.

    Returns:
        The path written.
    """
    exp, base = experiment_rows(curves, experiment), experiment_rows(curves, baseline)
    lines = [
        (f"{role} ({_config_text(c)})", _curve(exp, matches(exp, c)), ROLE_COLOURS.get(role), "-")
        for role, c in configs.items()
    ]
    if len(base):
        lines.append(("baseline (no teachers)", _curve(base), "black", "--"))
    zoom = min(zoom, int(curves["episode"].max()) + 1 if len(curves) else 0)
    fig, (whole, first) = _figure(ncols=2, size=(12.0, 4.6))
    means = []
    for k, (label, curve, colour, ls) in enumerate(lines):
        colour = colour or OKABE_ITO[k % len(OKABE_ITO)]
        _line(whole, curve, "return", window, colour, label, ls=ls)
        means.append(_line(first, curve[curve.index < zoom], "return", 1, colour, label, ls=ls))
    _mark_drifts(first, zoom, drift_interval)
    cut = ", bands cut off" if _keep_lines_in_view(first, means) else ""
    whole.set_title(f"Whole run ({_smoothing(exp, window)})")
    first.set_title(f"First {zoom} episodes ({_smoothing(exp, 1)}, 95% CI{cut})")
    for ax in (whole, first):
        ax.set_xlabel("episode")
        ax.set_ylabel("mean return per episode")
    handles = first.get_legend_handles_labels()[0]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
    fig.suptitle(f"Learning under drift: {experiment} configurations vs baseline")
    return _save(fig, path)


def sigma_sweep(
    summary: pd.DataFrame,
    path: str | Path | None,
    experiment: str = "uncertainty",
    keys: Sequence[str] = DEFAULT_KEYS,
) -> Path | Figure:
    """Mean return and success rate against goal-perception noise σ, ± 1 SD across runs.

    Args:
        summary: Output of :func:`mtjax.analysis.tables.summary_table`.
        path: PNG to write (None: return the Figure instead).
        experiment: Experiment sweeping σ.
        keys: Configuration keys; one line per combination of the keys other than σ.

    Returns:
        The path written.
    """
    df = experiment_rows(summary, experiment).sort_values("sigma")
    groups = config_labels(df, [k for k in keys if k != "sigma"])
    fig, (ret, succ) = _figure(ncols=2, size=(11.0, 4.4))
    panels = (
        (ret, "mean_return", "std_return", 1.0, (-np.inf, np.inf)),
        (succ, "success_rate", "std_success", 100.0, (0.0, 100.0)),  # a rate stays in [0, 100]
    )
    for k, (label, g) in enumerate(df.groupby(groups, sort=True)):
        name = "mean ± 1 SD across runs" + ("" if label == "all" else f" ({label})")
        for ax, mean, std, scale, (floor, ceiling) in panels:
            style = {"color": OKABE_ITO[k % len(OKABE_ITO)], "marker": "o", "capsize": 3}
            y, sd = scale * g[mean].to_numpy(float), scale * g[std].fillna(0).to_numpy(float)
            yerr = [y - np.maximum(y - sd, floor), np.minimum(y + sd, ceiling) - y]
            ax.errorbar(g["sigma"], y, yerr=yerr, label=name, **style)
    ret.set_ylabel("mean return per episode")
    succ.set_ylabel("success rate (%)")
    for ax, what in ((ret, "Mean return"), (succ, "Success rate")):
        ax.set_xlabel("goal-perception noise σ (grid cells)")
        ax.set_title(f"{what} vs σ, {experiment} experiment")
        ax.legend(fontsize=8)
    return _save(fig, path)


MAX_SWEEP_LINES = 6
GRID_AXES = ("rho", "omega", "sigma")  # the configuration keys one job's program sweeps


def _ci_half(std: pd.Series, n: pd.Series) -> np.ndarray:
    """Half-width of the 95% t-interval of a mean over ``n`` runs (NaN below two runs)."""
    return t_half_width(n.to_numpy(float)) * std.to_numpy(float)


def _sweep_lines(rows: pd.DataFrame, others: Sequence[str]) -> tuple[pd.Series, bool]:
    """The line each row belongs to, and whether to join its points.

    In a grid of jobs a line is a configuration at fixed values of the other swept keys, and
    its points are joined. Where that leaves every line one point (an optimiser's trials, each
    with its own values), a line is a configuration alone, drawn as unjoined points: joining
    them would suggest a curve where the other keys change too.
    """
    labels = config_labels(rows, GRID_AXES)  # what varies inside a job
    if "experiment" in rows and rows["experiment"].nunique() > 1:
        labels = rows["experiment"].astype(str) + ": " + labels
    if not others:
        return labels, True
    detailed = labels.str.cat([f"{k}=" + rows[k].astype(str) for k in others], sep=", ")
    if detailed.value_counts().max() > 1:
        return detailed, True
    return labels, False


def _keep_lines(rows: pd.DataFrame, lines: pd.Series) -> dict[str, tuple[str, str]]:
    """Line -> (legend label, colour): every line when few, else the best, a medium and the
    worst by mean return over the sweep, in the trajectories figure's role colours."""
    names = list(dict.fromkeys(lines))
    if len(names) <= MAX_SWEEP_LINES:
        return {n: (n, OKABE_ITO[k % len(OKABE_ITO)]) for k, n in enumerate(names)}
    score = rows.groupby(lines)["mean_return"].mean().sort_values()
    worst, best = score.index[0], score.index[-1]
    medium = (score.iloc[1:-1] - score.median()).abs().idxmin()
    roles = {"best": best, "medium": medium, "worst": worst}
    return {line: (f"{role} ({line})", ROLE_COLOURS[role]) for role, line in roles.items()}


def sweep_curves(summary: pd.DataFrame, path: str | Path, key: str) -> Path:
    """Mean return and success rate against one swept key of a multirun, 95% CI over runs.

    One line per configuration (and per value of the other swept keys, in a grid of jobs), or
    the best, a medium and the worst of them when there are more than six; an optimiser's
    trials, where every job has its own values, are unjoined points with error bars. Numeric
    keys are drawn on a numeric axis, others as categories in order of appearance.

    Args:
        summary: ``sweep_summary.csv`` (``summary.csv`` rows with a column per override).
        path: PNG to write.
        key: The swept override key (a column of ``summary``).

    Returns:
        The path written.
    """
    rows = summary[summary[key].notna()].reset_index(drop=True)
    numeric = pd.api.types.is_numeric_dtype(rows[key])
    values = list(dict.fromkeys(rows[key]))
    x = rows[key].astype(float) if numeric else rows[key].map({v: i for i, v in enumerate(values)})
    overrides = [c for c in summary.columns[: summary.columns.get_loc("experiment")]]
    others = [k for k in overrides if k not in ("job", key) and rows[k].nunique() > 1]
    lines, join = _sweep_lines(rows, others)
    keep = _keep_lines(rows, lines)
    fig, (ret, succ) = _figure(ncols=2, size=(11.0, 4.6))
    panels = (
        (ret, "mean_return", "std_return", 1.0, (-np.inf, np.inf)),
        (succ, "success_rate", "std_success", 100.0, (0.0, 100.0)),  # a rate stays in [0, 100]
    )
    for line, (label, colour) in keep.items():
        g = rows[lines == line].assign(_x=x[lines == line]).sort_values("_x")
        for ax, mean, std, scale, (lo, hi) in panels:
            y = scale * g[mean].to_numpy(float)
            half = scale * _ci_half(g[std], g["n_runs"])
            low, high = np.clip(y - half, lo, hi), np.clip(y + half, lo, hi)
            if join and len(g) > 1:
                ax.plot(g["_x"], y, color=colour, marker="o", lw=1.4, label=label)
                ax.fill_between(g["_x"], low, high, color=colour, alpha=0.2, lw=0)
            else:
                bars = np.nan_to_num(np.stack([y - low, high - y]))
                style = {"color": colour, "marker": "o", "ls": "none", "capsize": 3, "alpha": 0.8}
                ax.errorbar(g["_x"], y, yerr=bars, label=label, **style)
    returns = [rows.loc[lines == line, "mean_return"].to_numpy(float) for line in keep]
    cut = _keep_lines_in_view(ret, returns)
    titles = (("Mean return", "mean return per episode"), ("Success rate", "success rate (%)"))
    for ax, (title, ylabel) in zip((ret, succ), titles, strict=True):
        ax.set_title(f"{title} against {key}")
        ax.set_xlabel(key)
        ax.set_ylabel(ylabel)
        if not numeric:
            ax.set_xticks(range(len(values)), [str(v) for v in values])
            ax.set_xlim(-0.5, len(values) - 0.5)
        elif len(values) <= 12 and all(float(v).is_integer() for v in values):
            ax.set_xticks(sorted(float(v) for v in values))  # a grid of whole values
    fig.legend(
        *ret.get_legend_handles_labels(),
        loc="outside lower center",
        ncols=min(3, len(keep)),
        fontsize=8,
    )
    n_jobs = rows["job"].nunique()
    bands = f"95% CI over runs{' (intervals cut off)' if cut else ''}"
    fig.suptitle(f"{n_jobs} jobs of a sweep over {key}: mean over runs, {bands}")
    return _save(fig, path)
