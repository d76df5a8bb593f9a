"""Run, summary and curve tables on synthetic episodes whose answers are worked out by hand."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from mtjax.analysis.tables import (
    _run_stretches,
    config_labels,
    learning_curve,
    moving_average,
    pick_best_medium_worst,
    recovery_episodes,
    run_table,
    selection_diversity,
    summary_table,
    teacher_columns,
)

TAU, N_EPISODES, N_TEACHERS = 10, 30, 5
OFFSETS = np.array([-0.3, -0.1, 0.1, 0.3])  # per-seed shift of the return
# Success pattern per seed and its recovery over the drifts at episodes 10 and 20:
SUCCESS = {
    0: ({0, 12, 13, *range(20, 30)}, (2 + 0) / 2),  # first successes 12 and 20
    1: ({25}, (10 + 5) / 2),  # phase 1 has none: censored at τ = 10
    2: (set(), 10.0),  # never succeeds
    3: (set(range(30)), 0.0),  # always succeeds
}


def _run(experiment: str, rho: float, omega: float, seed: int, advice: int) -> pd.DataFrame:
    """One run: return alternates ±1 around 10·[ω = 1] + offset, advice goes to one teacher."""
    episode = np.arange(N_EPISODES)
    success = np.isin(episode, list(SUCCESS[seed][0]))
    frame = pd.DataFrame(
        {
            "experiment": experiment,
            "rho": rho,
            "omega": omega,
            "sigma": 0.0,
            "drift_interval": 0 if experiment == "bias" else TAU,  # bias: one fixed goal
            "seed": seed,
            "episode": episode,
            "return": 10.0 * (omega == 1.0) + OFFSETS[seed] + np.where(episode % 2, 1.0, -1.0),
            "success": success,
            "length": np.where(success, 20, 100),
            "advised": advice,
        }
    )
    # drift: the phase's teacher (T0, T1, T2) takes the advice; bias: T4 takes it all
    teacher = np.full(N_EPISODES, 4) if experiment == "bias" else (episode // TAU) % 5
    for i in range(N_TEACHERS):
        frame[f"advised_T{i}"] = np.where(teacher == i, advice, 0)
    return frame


@pytest.fixture(scope="module")
def episodes() -> pd.DataFrame:
    runs = [
        _run("drift", rho, omega, seed, advice=2 if rho == 1.0 else 1)
        for rho in (0.2, 1.0)
        for omega in (0.2, 1.0)
        for seed in range(4)
    ]
    runs += [_run("baseline", 0.0, 0.0, seed, advice=0) for seed in range(4)]
    runs += [_run("bias", 1.0, 1.0, seed, advice=3) for seed in range(4)]
    return pd.concat(runs, ignore_index=True).sample(frac=1.0, random_state=0)  # any row order


@pytest.fixture(scope="module")
def runs(episodes) -> pd.DataFrame:
    return run_table(episodes)


@pytest.mark.parametrize(
    ("flags", "tau", "expected"),
    [
        ([1, 0, 0, 1, 0, 0], 3, 0.0),  # drift at 3 succeeds at once
        ([0, 0, 0, 0, 0, 1], 3, 2.0),  # first success two episodes after the drift
        ([1, 1, 1, 0, 0, 0, 0, 1, 0], 3, (3 + 1) / 2),  # events 3 (censored at 3) and 6 (1)
        ([0, 0, 0, 0, 0], 3, 3.0),  # last phase cut short by the end of the run: censored
        ([1, 0, 0], 3, np.nan),  # no drift event within the run
        ([1, 0, 0, 1], None, np.nan),  # no drift at all
        ([1, 0, 0, 1], 0, np.nan),
    ],
)
def test_recovery_episodes_by_hand(flags, tau, expected):
    got = recovery_episodes(np.array(flags, dtype=bool), tau)
    assert got == pytest.approx(expected, nan_ok=True)


def test_teacher_columns_sorted_numerically():
    frame = pd.DataFrame(columns=["advised_T10", "advised", "advised_T2", "advised_Tx", "seed"])
    assert teacher_columns(frame) == ["advised_T2", "advised_T10"]


def test_run_table_one_row_per_run(episodes, runs):
    assert len(runs) == 6 * 4
    assert not runs.duplicated(["experiment", "rho", "omega", "seed"]).any()
    assert (runs["n_episodes"] == N_EPISODES).all()


def test_run_table_means_by_hand(runs):
    drift = runs[runs["experiment"] == "drift"]
    expected = 10.0 * (drift["omega"] == 1.0) + OFFSETS[drift["seed"]]
    np.testing.assert_allclose(drift["mean_return"], expected, atol=1e-12)
    n_success = np.array([len(SUCCESS[s][0]) for s in drift["seed"]])
    np.testing.assert_allclose(drift["success_rate"], n_success / N_EPISODES)
    np.testing.assert_allclose(drift["mean_length"], (20 * n_success + 100 * (30 - n_success)) / 30)


def test_run_table_recovery_by_hand_and_nan_without_drift(runs):
    for _, row in runs[runs["experiment"] != "bias"].iterrows():
        assert row["recovery_episodes"] == pytest.approx(SUCCESS[row["seed"]][1])
    assert runs.loc[runs["experiment"] == "bias", "recovery_episodes"].isna().all()


def test_run_table_shares(runs):
    shares = runs[teacher_columns(runs, "share_T")]
    advised = runs["advised"] > 0
    np.testing.assert_allclose(shares[advised].sum(axis=1), 1.0)
    assert shares[~advised].isna().all().all()
    assert (~advised == (runs["experiment"] == "baseline")).all()
    drift = runs["experiment"] == "drift"  # phases 0, 1, 2 → T0, T1, T2 equally
    np.testing.assert_allclose(shares[drift], np.tile([1 / 3, 1 / 3, 1 / 3, 0, 0], (16, 1)))
    always = runs[drift & (runs["seed"] == 3) & (runs["rho"] == 1.0)]  # 2 of 20 steps advised
    np.testing.assert_allclose(always["advised_share"], 0.1)


def test_summary_one_row_per_configuration(runs):
    summary = summary_table(runs)
    assert len(summary) == 6
    assert (summary["n_runs"] == 4).all()
    assert not summary.duplicated(["experiment", "rho", "omega"]).any()
    cell = summary[(summary["experiment"] == "drift") & (summary["omega"] == 1.0)]
    np.testing.assert_allclose(cell["mean_return"], 10.0, atol=1e-12)
    np.testing.assert_allclose(cell["std_return"], np.std(OFFSETS, ddof=1))
    mean_recovery = np.mean([r for _, r in SUCCESS.values()])
    np.testing.assert_allclose(cell["recovery_episodes"], mean_recovery)
    bias = summary[summary["experiment"] == "bias"].iloc[0]
    assert np.isnan(bias["recovery_episodes"])
    assert bias["share_T4"] == 1.0 and bias["selection_diversity"] == 0.0


def test_summary_shares_come_from_summed_counts():
    # run A: 1 step to T0; run B: 9 steps to T1 → 10% / 90%, not the 50/50 mean of run shares
    runs = pd.DataFrame(
        {
            "experiment": "bias",
            "seed": [0, 1],
            "mean_return": [1.0, 3.0],
            "success_rate": [0.0, 1.0],
            "mean_length": [10.0, 10.0],
            "recovery_episodes": np.nan,
            "steps": [10, 10],
            "advised": [1, 9],
            "advised_T0": [1, 0],
            "advised_T1": [0, 9],
        }
    )
    summary = summary_table(runs, keys=["experiment"])
    assert summary["share_T0"].item() == pytest.approx(0.1)
    assert summary["share_T1"].item() == pytest.approx(0.9)
    assert summary["advised_share"].item() == pytest.approx(0.5)
    assert summary["std_return"].item() == pytest.approx(np.sqrt(2.0))


def test_selection_diversity_bounds():
    assert selection_diversity(np.full(5, 0.2)) == pytest.approx(1.0)
    assert selection_diversity(np.array([0.0, 1.0, 0.0])) == 0.0
    assert np.isnan(selection_diversity(np.array([np.nan, np.nan])))


def test_extra_and_missing_keys_are_kept(episodes):
    extra = episodes.assign(variant=np.where(episodes["seed"] % 2, "a", "b"), sigma=np.nan)
    keys = ["experiment", "variant", "rho", "omega", "sigma", "drift_interval"]
    runs = run_table(extra, keys=keys)
    assert len(runs) == 24 and runs["sigma"].isna().all()  # NaN keys are not dropped
    summary = summary_table(runs, keys=keys)
    assert len(summary) == 12 and (summary["n_runs"] == 2).all()
    lean = run_table(episodes.drop(columns=["sigma", "drift_interval"]))  # absent keys skipped
    assert len(lean) == 24 and lean["recovery_episodes"].isna().all()  # no τ: no recovery


def test_moving_average_by_hand():
    np.testing.assert_allclose(moving_average(np.array([1, 3, 5, 7]), 2), [1, 2, 4, 6])
    np.testing.assert_allclose(moving_average(np.array([1, 3, 5, 7]), 1), [1, 3, 5, 7])


def test_learning_curve_mean_and_ci(episodes):
    curve = learning_curve(episodes)
    assert len(curve) == 6 * N_EPISODES and (curve["n_seeds"] == 4).all()
    cell = curve[(curve["experiment"] == "drift") & (curve["rho"] == 0.2) & (curve["omega"] == 1.0)]
    row = cell[cell["episode"] == 12].iloc[0]  # successes at 12: seeds 0 and 3
    assert row["mean_return"] == pytest.approx(10.0 - 1.0)  # offsets average to 0
    half = sps.t.ppf(0.975, 3) * np.std([1, 0, 0, 1], ddof=1) / 2
    assert row["success_rate"] == 0.5
    assert row["success_hi"] - row["success_rate"] == pytest.approx(half)
    assert (cell["return_lo"] <= cell["mean_return"]).all()


def test_learning_curve_smooths_each_seed(episodes):
    curve = learning_curve(episodes, window=2)
    cell = curve[(curve["experiment"] == "drift") & (curve["rho"] == 0.2) & (curve["omega"] == 1.0)]
    # ±1 alternation cancels over any two consecutive episodes; episode 0 averages itself
    np.testing.assert_allclose(cell["mean_return"].iloc[1:], 10.0, atol=1e-12)
    assert cell["mean_return"].iloc[0] == pytest.approx(9.0)
    np.testing.assert_allclose(
        cell["return_hi"] - cell["return_lo"], cell["return_hi"].iloc[0] - cell["return_lo"].iloc[0]
    )
    assert (curve["window"] == 2).all()


def test_learning_curve_single_seed_has_no_interval(episodes):
    curve = learning_curve(episodes[episodes["seed"] == 0])
    assert (curve["n_seeds"] == 1).all() and curve["return_lo"].isna().all()


def test_config_labels_name_varying_keys_only(runs):
    drift = runs[runs["experiment"] == "drift"]
    labels = config_labels(drift)
    assert set(labels) == {
        "rho=0.2,omega=0.2",
        "rho=0.2,omega=1",
        "rho=1,omega=0.2",
        "rho=1,omega=1",
    }
    assert set(config_labels(runs[runs["experiment"] == "bias"])) == {"all"}


def test_tables_do_not_depend_on_the_row_order(episodes):
    """Runs in episode order (the engine's layout, taken without sorting) or shuffled rows."""
    keys = ["experiment", "rho", "omega", "sigma", "drift_interval", "seed", "episode"]
    blocks = episodes.sort_values(keys, kind="stable")
    # experiments and runs out of key order, each run's episodes in order
    blocks = blocks.iloc[np.argsort(-blocks["seed"].to_numpy(), kind="stable")]
    blocks = blocks.iloc[np.argsort(blocks["experiment"] != "drift", kind="stable")]
    assert not blocks["episode"].is_monotonic_increasing
    pd.testing.assert_frame_equal(run_table(blocks), run_table(episodes))
    for window in (1, 3):
        pd.testing.assert_frame_equal(
            learning_curve(blocks, window=window), learning_curve(episodes, window=window)
        )
    by_hand = run_table(episodes.sort_values(keys)).set_index(keys[:-1])
    pd.testing.assert_frame_equal(run_table(blocks).set_index(keys[:-1]), by_hand)


def test_runs_laid_out_by_the_engine_are_read_in_place(episodes):
    """Each run's rows together, in episode order, a key NaN (no teachers): nothing is copied,
    and the table is the one of the shuffled rows."""
    keys = ["experiment", "rho", "omega", "sigma", "drift_interval", "seed", "episode"]
    blocks = episodes.sort_values(keys, kind="stable")
    blocks = blocks.assign(omega=blocks["omega"].where(blocks["experiment"] != "baseline"))
    blocks = blocks.iloc[np.argsort(-blocks["seed"].to_numpy(), kind="stable")]
    rows, starts, rank = _run_stretches(blocks, keys[:-1])
    assert rows is blocks
    assert len(starts) == len(rank) == 4 * 6
    assert sorted(rank) == list(range(len(rank)))
    pd.testing.assert_frame_equal(
        run_table(blocks), run_table(blocks.sample(frac=1.0, random_state=1))
    )


def test_recovery_of_runs_of_different_lengths_and_drift_intervals(episodes):
    one = episodes[(episodes["experiment"] == "drift") & (episodes["rho"] == 0.2)]
    one = one[(one["omega"] == 1.0) & (one["seed"] == 0) & (one["episode"] < 25)]
    short = one.assign(drift_interval=5, omega=0.5)  # τ = 5, 25 episodes
    runs = run_table(pd.concat([episodes, short]))
    got = runs.loc[runs["omega"] == 0.5, "recovery_episodes"].item()
    # successes at 0, 12, 13, 20, ...; drifts at 5, 10, 15, 20: 5 (none), 2, 5 (none), 0
    assert got == pytest.approx((5 + 2 + 5 + 0) / 4)
    assert got == recovery_episodes(np.isin(np.arange(25), list(SUCCESS[0][0])), 5)
    others = runs[runs["omega"] != 0.5].set_index(["experiment", "rho", "omega", "seed"])
    pd.testing.assert_frame_equal(others, run_table(episodes).set_index(others.index.names))


def test_pick_best_medium_worst_rule():
    summary = pd.DataFrame(
        {
            "experiment": "drift",
            "rho": [0.2, 0.4, 0.6, 0.4, 0.8, 1.0, 1.0],
            "omega": [0.2, 0.4, 0.6, 0.6, 0.8, 0.4, 1.0],
            "mean_return": [-15.0, -5.0, -10.0, 1.0, 4.0, -2.0, 9.0],  # median −2
        }
    )
    picked = pick_best_medium_worst(summary)
    assert picked["best"] == {"rho": 1.0, "omega": 1.0}
    assert picked["worst"] == {"rho": 0.2, "omega": 0.2}
    assert picked["medium"] == {"rho": 0.6, "omega": 0.6}  # the preferred configuration
    assert type(picked["best"]["rho"]) is float
    median_rule = pick_best_medium_worst(summary, medium={})
    assert median_rule["medium"] == {"rho": 1.0, "omega": 0.4}
    one = pick_best_medium_worst(summary.iloc[[3]])
    assert one["best"] == one["medium"] == one["worst"] == {"rho": 0.4, "omega": 0.6}
    with pytest.raises(ValueError):
        pick_best_medium_worst(summary, experiment="bias")
