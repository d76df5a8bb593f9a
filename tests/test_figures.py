"""Each figure writes a PNG of the expected size that is not blank; the config picker's rule."""

import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from mtjax.analysis import figures
from mtjax.analysis.tables import learning_curve, run_table, summary_table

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


def _check_png(path, size_inches):
    image = imread(path)
    width, height = size_inches
    assert image.shape[:2] == (round(height * figures.DPI), round(width * figures.DPI))
    assert np.ptp(image[..., :3]) > 0.5  # dark text on a light background, not one colour
    assert (np.abs(np.diff(image[..., :3], axis=0)) > 0).mean() > 0.01  # a real drawing


def test_selection_distribution(tables, tmp_path):
    runs, summary, _ = tables
    profiles = {"r_goal": [100, 10, 10, 10, 5]}
    path = figures.selection_distribution(summary, tmp_path / "sel.png", profiles=profiles)
    _check_png(path, (7.0, 4.5))
    _check_png(figures.selection_distribution(runs, tmp_path / "sel_runs.png"), (7.0, 4.5))


def test_baseline_curve(tables, tmp_path):
    _check_png(figures.baseline_curve(tables[2], tmp_path / "a" / "base.png", 10, 5), (8.0, 6.0))


def test_heatmap(tables, tmp_path):
    _check_png(figures.heatmap(tables[1], tmp_path / "heat.png"), (6.5, 5.6))
    with pytest.raises(ValueError, match="nowhere"):
        figures.heatmap(tables[1], tmp_path / "none.png", experiment="nowhere")


def test_trajectories(tables, tmp_path):
    configs = figures.pick_best_medium_worst(tables[1])
    path = figures.trajectories(tables[2], tmp_path / "traj.png", configs, 10, window=5, zoom=25)
    _check_png(path, (12.0, 4.6))


def test_sigma_sweep(tables, tmp_path):
    _check_png(figures.sigma_sweep(tables[1], tmp_path / "sigma.png"), (11.0, 4.4))


def test_pick_best_medium_worst_rule():
    summary = pd.DataFrame(
        {
            "experiment": "drift",
            "rho": [0.2, 0.4, 0.6, 0.4, 0.8, 1.0, 1.0],
            "omega": [0.2, 0.4, 0.6, 0.6, 0.8, 0.4, 1.0],
            "mean_return": [-15.0, -5.0, -10.0, 1.0, 4.0, -2.0, 9.0],  # median −2
        }
    )
    picked = figures.pick_best_medium_worst(summary)
    assert picked["best"] == {"rho": 1.0, "omega": 1.0}
    assert picked["worst"] == {"rho": 0.2, "omega": 0.2}
    assert picked["medium"] == {"rho": 0.6, "omega": 0.6}  # the preferred configuration
    assert type(picked["best"]["rho"]) is float
    median_rule = figures.pick_best_medium_worst(summary, medium={})
    assert median_rule["medium"] == {"rho": 1.0, "omega": 0.4}
    one = figures.pick_best_medium_worst(summary.iloc[[3]])
    assert one["best"] == one["medium"] == one["worst"] == {"rho": 0.4, "omega": 0.6}
    with pytest.raises(ValueError):
        figures.pick_best_medium_worst(summary, experiment="bias")
