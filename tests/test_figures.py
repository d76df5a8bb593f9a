"""Each figure draws the data it is given (read back from its artists)."""

import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from mtjax.analysis import figures
from mtjax.analysis.tables import (
    learning_curve,
    pick_best_medium_worst,
    run_table,
    summary_table,
)

N_SEEDS, N_EPISODES = 3, 30


def _block(rng, experiment, rho, omega, sigma, p_success, teacher_weights):
    n = N_SEEDS * N_EPISODES
    success = rng.random(n) < p_success
    advised = rng.integers(0, 20, n) * (rho > 0)
    frame = pd.DataFrame(
        {
            "experiment": experiment,
            "rho": rho,
            "omega": omega,
            "sigma": sigma,
            "drift_interval": 10,
            "seed": np.repeat(np.arange(N_SEEDS), N_EPISODES),
            "episode": np.tile(np.arange(N_EPISODES), N_SEEDS),
            "return": np.where(success, 8.0, -19.9) + rng.normal(0, 0.5, n),
            "success": success,
            "length": np.where(success, 20, 100),
            "advised": advised,
        }
    )
    split = rng.multinomial(advised, teacher_weights)
    for i in range(len(teacher_weights)):
        frame[f"advised_T{i}"] = split[:, i]
    return frame


@pytest.fixture(scope="module")
def tables():
    rng = np.random.default_rng(0)
    uniform, skewed = np.full(5, 0.2), np.array([0.02, 0.02, 0.02, 0.02, 0.92])
    grid = [(r, o) for r in (0.2, 0.6, 1.0) for o in (0.2, 0.6, 1.0)]
    frames = [_block(rng, "drift", r, o, 0.0, r * o, uniform) for r, o in grid]
    frames += [_block(rng, "bias", r, o, 0.0, 0.5, skewed) for r, o in grid]
    frames.append(_block(rng, "baseline", 0.0, 0.0, 0.0, 0.15, uniform))
    frames += [_block(rng, "uncertainty", 0.8, 0.8, s, 0.6 - 0.1 * s, uniform) for s in (0, 1, 2)]
    episodes = pd.concat(frames, ignore_index=True)
    runs = run_table(episodes)
    return runs, summary_table(runs), learning_curve(episodes)


def _of(frame: pd.DataFrame, experiment: str) -> pd.DataFrame:
    return frame[frame["experiment"] == experiment]


def _trailing_mean(values, window: int) -> np.ndarray:
    """By hand: the mean of the last ``window`` values, fewer at the start."""
    return pd.Series(values, dtype=float).rolling(window, min_periods=1).mean().to_numpy()


def test_selection_bars_are_the_teachers_shares_of_advised_steps(tables):
    runs, summary, _ = tables
    names = ["T0 high reward", "T1 low penalty", "T2 balanced", "T3 high penalty", "T4 cons."]
    profiles = {"r_goal": [100, 10, 10, 10, 5]}
    for frame in (summary, runs):  # the same totals from either table
        fig = figures.selection_distribution(frame, None, "bias", profiles, names)
        ax = fig.axes[0]
        counts = _of(runs, "bias")[[f"advised_T{i}" for i in range(5)]].sum().to_numpy()
        heights = [bar.get_height() for bar in ax.patches]
        np.testing.assert_allclose(heights, 100 * counts / counts.sum())
        assert heights[4] > 80  # T4 takes 92% of the bias advice by construction
        assert [t.get_text() for t in ax.get_xticklabels()] == names
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert legend[0] == "T0 high reward, r_goal=100" and legend[4].endswith("r_goal=5")
    default = figures.selection_distribution(summary, None, "drift").axes[0]
    assert [t.get_text() for t in default.get_xticklabels()] == [f"T{i}" for i in range(5)]


def test_heatmap_cells_are_the_summary_mean_returns(tables):
    summary = tables[1]
    fig = figures.heatmap(summary, None, "drift")
    ax = fig.axes[0]
    drift = _of(summary, "drift")
    rhos, omegas = sorted(drift["rho"].unique()), sorted(drift["omega"].unique())
    want = np.array(
        [
            [
                drift.loc[(drift["rho"] == r) & (drift["omega"] == o), "mean_return"].item()
                for o in omegas
            ]
            for r in rhos
        ]
    )  # rows ρ (bottom to top), columns ω
    np.testing.assert_array_equal(ax.images[0].get_array(), want)
    assert [t.get_text() for t in ax.texts] == [f"{v:.2f}" for v in want.ravel()]
    assert [t.get_text() for t in ax.get_xticklabels()] == [f"{o:g}" for o in omegas]
    assert [t.get_text() for t in ax.get_yticklabels()] == [f"{r:g}" for r in rhos]
    with pytest.raises(ValueError, match="nowhere"):
        figures.heatmap(summary, None, experiment="nowhere")


def test_baseline_curve_draws_the_learning_curve_and_the_drift_events(tables):
    curves = tables[2]
    base = _of(curves, "baseline").sort_values("episode")
    as_given = figures.baseline_curve(curves, None, 10, window=1, experiment="baseline")
    ret, succ = as_given.axes[:2]
    np.testing.assert_array_equal(ret.lines[0].get_xdata(), base["episode"])
    np.testing.assert_allclose(ret.lines[0].get_ydata(), base["mean_return"])
    np.testing.assert_allclose(succ.lines[0].get_ydata(), 100 * base["success_rate"])
    assert [line.get_xdata()[0] for line in ret.lines[1:]] == [10, 20]  # drifts in 30 episodes
    band = ret.collections[0].get_paths()[0].vertices[:, 1]  # the 95% CI, drawn as given only
    assert np.isclose(band.min(), base["return_lo"].min())
    assert np.isclose(band.max(), base["return_hi"].max())
    smooth = figures.baseline_curve(curves, None, 10, window=5, experiment="baseline").axes[0]
    np.testing.assert_allclose(smooth.lines[0].get_ydata(), _trailing_mean(base["mean_return"], 5))
    assert not smooth.collections  # no CI band for a smoothed mean


def test_trajectories_draw_each_chosen_configuration_and_the_baseline(tables):
    _, summary, curves = tables
    configs = pick_best_medium_worst(summary, "drift")
    fig = figures.trajectories(curves, None, configs, 10, window=5, zoom=25, experiment="drift")
    whole, first = fig.axes[:2]
    drift = _of(curves, "drift")
    for k, config in enumerate(configs.values()):
        mask = np.logical_and.reduce([np.isclose(drift[c], v) for c, v in config.items()])
        mean = drift[mask].sort_values("episode")["mean_return"].to_numpy()
        np.testing.assert_allclose(whole.lines[k].get_ydata(), _trailing_mean(mean, 5))
        np.testing.assert_allclose(first.lines[k].get_ydata(), mean[:25])
    base = _of(curves, "baseline").sort_values("episode")["mean_return"].to_numpy()
    assert whole.lines[3].get_linestyle() == "--"
    np.testing.assert_allclose(whole.lines[3].get_ydata(), _trailing_mean(base, 5))
    labels = [line.get_label() for line in whole.lines]
    assert labels[0].startswith("best (ρ=") and labels[3] == "baseline (no teachers)"


def test_sigma_sweep_draws_mean_and_spread_against_sigma(tables):
    summary = tables[1]
    ret, succ = figures.sigma_sweep(summary, None, "uncertainty").axes[:2]
    rows = _of(summary, "uncertainty").sort_values("sigma")
    (ret_bars,), (succ_bars,) = ret.containers, succ.containers
    xy = lambda bars: np.asarray(bars.lines[0].get_xydata(), float)  # noqa: E731
    np.testing.assert_array_equal(xy(ret_bars)[:, 0], rows["sigma"])
    np.testing.assert_allclose(xy(ret_bars)[:, 1], rows["mean_return"])
    np.testing.assert_allclose(xy(succ_bars)[:, 1], 100 * rows["success_rate"])
    tops = [seg[1, 1] for seg in ret_bars.lines[2][0].get_segments()]  # the error bars
    np.testing.assert_allclose(tops, rows["mean_return"] + rows["std_return"])


def test_a_path_writes_the_figure_as_a_png(tables, tmp_path):
    path = figures.heatmap(tables[1], tmp_path / "a" / "heat.png", "drift")
    assert path == tmp_path / "a" / "heat.png"
    image = imread(path)
    assert image.shape[:2] == (round(5.6 * figures.DPI), round(6.5 * figures.DPI))
