"""Study statistics on hand-built run tables whose answers follow from their construction."""

import json
import warnings

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps
from statsmodels.stats.multicomp import pairwise_tukeyhsd

from mtjax.analysis.info import ExperimentInfo, infer_experiments, reference
from mtjax.analysis.stats import (
    cohens_d,
    contingency,
    cramers_v_gof,
    jsonable,
    pearson,
    range_quadrature,
    range_series,
    studentized_range_cdf,
    studentized_range_ppf,
    studentized_range_sf,
    study_stats,
    tukey,
)

OFFSETS = np.array([-0.3, -0.1, 0.1, 0.3])  # the same per-seed noise in every cell


def _runs(experiment, rho, omega, mean_return, counts, n_seeds=4):
    """Runs of one configuration; ``counts`` are each run's advised steps per teacher."""
    frame = pd.DataFrame(
        {
            "experiment": experiment,
            "rho": rho,
            "omega": omega,
            "sigma": 0.0,
            "drift_interval": 10,
            "seed": np.arange(n_seeds),
            "mean_return": mean_return,
            "success_rate": 0.5,
        }
    )
    for i, c in enumerate(counts):
        frame[f"advised_T{i}"] = c
    return frame


@pytest.fixture(scope="module")
def runs() -> pd.DataFrame:
    """Drift: ω adds 10, ρ nothing, no interaction; bias: T4 takes every advised step."""
    grid = [(rho, omega) for rho in (0.2, 1.0) for omega in (0.2, 1.0)]
    frames = [
        _runs("drift", r, o, 10.0 * (o == 1.0) + OFFSETS, [10, 10, 10, 10, 10]) for r, o in grid
    ]
    frames += [_runs("bias", r, o, OFFSETS, [0, 0, 0, 0, 7]) for r, o in grid]
    frames.append(_runs("baseline", 0.0, 0.0, -15.0 + OFFSETS, [0, 0, 0, 0, 0]))
    return pd.concat(frames, ignore_index=True)


PROFILES = {"r_goal": [100, 10, 10, 10, 5], "r_step": [-0.1, -0.01, -0.1, -1.0, -0.05]}
NAMES = tuple(f"T{i}" for i in range(5))
INFOS = [
    ExperimentInfo("drift", 10, NAMES, {"r_goal": [10] * 5, "r_step": [-0.1] * 5}),
    ExperimentInfo("bias", 0, NAMES, PROFILES, scored=True),  # one fixed goal, rewards steer
    ExperimentInfo("baseline", 10),
]


@pytest.fixture(scope="module")
def result(runs) -> dict:
    return study_stats(runs, INFOS)


def test_result_is_strict_json(result):
    assert set(result) == {"drift", "bias", "baseline"}
    json.dumps(result, allow_nan=False)


def test_anova_eta_sq_follows_construction(result):
    anova = result["drift"]["anova"]
    # SS_ω = 16 runs · 5² = 400, SS_residual = 4 cells · Σ offsets² = 0.8, SS_ρ = SS_ρω = 0
    assert anova["omega"]["eta_sq"] == pytest.approx(400 / 400.8)
    assert anova["rho"]["eta_sq"] < 1e-12 and anova["rho:omega"]["eta_sq"] < 1e-12
    assert anova["omega"]["p"] < 1e-10 and anova["rho"]["p"] > 0.5
    assert anova["omega"]["df"] == 1 and anova["residual"]["df"] == 12
    assert anova["residual"]["ss"] == pytest.approx(0.8)
    etas = [anova[k]["eta_sq"] for k in ("rho", "omega", "rho:omega")]
    assert all(0 <= e <= 1 for e in etas) and sum(etas) <= 1 + 1e-12


def test_tukey_rejects_omega_pairs_only(result):
    records = result["drift"]["tukey"]
    assert len(records) == 6  # 4 configurations → 6 pairs
    for rec in records:
        omega_differs = rec["group1"].split(",")[1] != rec["group2"].split(",")[1]
        assert rec["reject"] == omega_differs
        assert abs(rec["meandiff"]) == pytest.approx(10.0 if omega_differs else 0.0, abs=1e-9)
        assert rec["lower"] <= rec["meandiff"] <= rec["upper"]


def _tukey_data(sizes, means, sds, seed=0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    frames = [
        pd.DataFrame({"config": f"c{g:02d}", "mean_return": rng.normal(m, sd, n)})
        for g, (n, m, sd) in enumerate(zip(sizes, means, sds, strict=True))
    ]
    return pd.concat(frames, ignore_index=True).sample(frac=1.0, random_state=seed)


@pytest.mark.parametrize(
    "sizes, means, sds",
    [
        ((3, 5, 8, 4, 6, 5), (0.0, 0.0, 0.6, 1.5, 9.0, 0.3), (1.0, 0.5, 1.5, 1.0, 0.8, 1.2)),
        ((4, 4), (0.0, 1.0), (1.0, 1.0)),
        ((10,) * 9, np.linspace(0.0, 2.0, 9), (1.0,) * 9),
    ],
)
def test_tukey_matches_statsmodels(sizes, means, sds):
    exp = _tukey_data(sizes, means, sds)
    got = tukey(exp)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = pairwise_tukeyhsd(exp["mean_return"].to_numpy(), exp["config"].to_numpy())
    assert len(got) == len(ref.meandiffs) == len(sizes) * (len(sizes) - 1) // 2
    pairs = list(zip(*np.triu_indices(len(sizes), 1), strict=True))
    assert [(r["group1"], r["group2"]) for r in got] == [
        (ref.groupsunique[i], ref.groupsunique[j]) for i, j in pairs
    ]
    field = {k: np.array([r[k] for r in got]) for k in ("meandiff", "p_adj", "lower", "upper")}
    np.testing.assert_allclose(field["meandiff"], ref.meandiffs, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(field["p_adj"], ref.pvalues, rtol=0, atol=1e-10)
    np.testing.assert_allclose(field["lower"], ref.confint[:, 0], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(field["upper"], ref.confint[:, 1], rtol=1e-10, atol=1e-10)
    assert [r["reject"] for r in got] == list(ref.reject)


def test_studentized_range_matches_scipy():
    q = np.array([0.0, 1.0, 4.0, 6.0])
    for k, df in ((3, 6), (25, 1225)):
        want = sps.studentized_range.cdf(q, k, df)
        np.testing.assert_allclose(studentized_range_cdf(q, k, df), want, rtol=0, atol=1e-11)
    crit = studentized_range_ppf(0.95, 25, 1225)
    assert crit == pytest.approx(sps.studentized_range.ppf(0.95, 25, 1225), rel=1e-11)
    # far out the survival function is 0 (skipped), NaN stays NaN, 0 gives 1
    far = studentized_range_sf(np.array([40.0, np.nan, 0.0, np.inf]), 25, 1225)
    assert far[0] == 0.0 and np.isnan(far[1]) and far[2] == pytest.approx(1.0) and far[3] == 0
    assert sps.studentized_range.sf(40.0, 25, 1225) < 1e-11


def test_the_range_series_is_the_quadrature_between_its_points():
    rng = np.random.default_rng(0)
    for k, atol in ((2, 1e-14), (25, 1e-14), (500, 5e-14)):
        series, top = range_series(k)
        w = np.concatenate([rng.uniform(0.0, top, 400), top - np.geomspace(1e-6, 0.1, 20)])
        np.testing.assert_allclose(series(w), range_quadrature(w, k), rtol=0, atol=atol)
        # beyond top the range's survival is below 1e-17: the series meets the CDF's 1 there
        assert abs(1.0 - series(top)) < atol


def test_cohens_d_by_hand():
    out = cohens_d(np.array([1.0, 2.0, 3.0]), np.array([0.0, 1.0, 2.0]))
    assert out["d"] == pytest.approx(1.0)  # both SDs are 1
    assert out["t"] == pytest.approx(1.0 / np.sqrt(2 / 3))
    assert out["p"] == pytest.approx(2 * sps.t.sf(out["t"], df=4))  # Welch df = 4 here
    assert cohens_d(np.array([1.0]), np.array([0.0, 1.0])) is None


def test_best_config_against_baseline(result):
    d = result["drift"]["cohens_d"]
    assert d["config"]["omega"] == 1.0 and "omega=1" in d["config"]["label"]
    assert d["d"] == pytest.approx(25.0 / np.std(OFFSETS, ddof=1))  # means 10 vs −15
    assert d["p"] < 1e-6
    assert result["bias"]["cohens_d"] is None  # no drift: not comparable with the baseline
    assert result["baseline"]["cohens_d"] is None


def test_selection_one_teacher_takes_everything(result):
    sel = result["bias"]["selection"]
    assert sel["counts"] == {"T0": 0, "T1": 0, "T2": 0, "T3": 0, "T4": 112}
    assert sel["shares"]["T4"] == 1.0
    assert sel["gof"]["cramers_v"] == pytest.approx(1.0)
    assert sel["gof"]["p"] < 1e-10
    assert sel["configs_dominated_by"] == {"T0": 0, "T1": 0, "T2": 0, "T3": 0, "T4": 4}
    assert sel["contingency"] is None  # a single teacher column: no table to test


def test_selection_uniform_counts(result):
    sel = result["drift"]["selection"]
    assert sel["gof"]["cramers_v"] == pytest.approx(0.0, abs=1e-12)
    assert sel["gof"]["p"] == pytest.approx(1.0)
    assert sel["contingency"]["cramers_v"] == pytest.approx(0.0, abs=1e-12)
    assert sel["configs_dominated_by"]["T0"] == 4  # ties go to the lowest index


def test_no_advice_gives_no_selection(result):
    assert result["baseline"]["selection"] is None
    assert result["baseline"]["anova"] is None and result["baseline"]["tukey"] is None


def test_gof_and_contingency_helpers():
    assert cramers_v_gof(np.array([5, 5, 5]))["cramers_v"] == 0.0
    assert cramers_v_gof(np.array([0, 9, 0]))["cramers_v"] == pytest.approx(1.0)
    assert contingency(np.array([[8, 0], [0, 8]]))["cramers_v"] == pytest.approx(1.0)
    out = contingency(np.array([[3, 3], [3, 3], [0, 0]]))  # empty row dropped
    assert out["cramers_v"] == pytest.approx(0.0) and out["n_configs"] == 2


def test_pearson_of_a_linear_share_pattern():
    counts = np.array([10, 20, 30, 40, 50])
    selection = {"shares": {f"T{i}": s for i, s in enumerate(counts / counts.sum())}}
    profiles = {"up": [1, 2, 3, 4, 5], "down": [5, 4, 3, 2, 1], "flat": [1] * 5, "short": [1, 2]}
    out = jsonable(pearson(selection, profiles))
    assert out["up"]["r"] == pytest.approx(1.0) and out["down"]["r"] == pytest.approx(-1.0)
    assert out["flat"] == {"r": None, "p": None, "n": 5}
    assert "short" not in out
    assert pearson(None, profiles) is None and pearson(selection, None) is None


def test_pearson_only_for_profiled_experiments(result):
    assert result["drift"]["pearson"] is None
    pear = result["bias"]["pearson"]  # T4 has everything: r = corr(profile, e_4)
    expected = sps.pearsonr([100, 10, 10, 10, 5], [0, 0, 0, 0, 1])[0]
    assert pear["r_goal"]["r"] == pytest.approx(expected)


def test_tiny_and_degenerate_data_do_not_crash():
    one_config = _runs("drift", 0.8, 0.8, [1.0, 1.0], [0, 0, 0, 0, 0], n_seeds=2)
    out = study_stats(one_config)["drift"]
    assert out["anova"] is None and out["tukey"] is None and out["selection"] is None
    assert out["n_runs"] == 2 and out["n_configs"] == 1
    one_run_per_cell = pd.concat(
        [_runs("drift", r, o, [float(r + o)], [1, 0], n_seeds=1) for r in (0, 1) for o in (0, 1)]
    )
    out = study_stats(one_run_per_cell)["drift"]
    assert out["anova"] is None and out["tukey"] is None  # no residual df, no pairs of runs
    assert out["cohens_d"] is None  # no baseline
    json.dumps(out, allow_nan=False)


def test_jsonable_turns_nan_and_numpy_into_plain_values():
    out = jsonable({"a": np.float32(np.nan), "b": np.int64(3), "c": (np.True_, np.inf)})
    assert out == {"a": None, "b": 3, "c": [True, None]}
    assert type(out["b"]) is int


def test_the_baseline_is_the_first_teacherless_experiment_of_the_same_drift():
    drift, bias, base = INFOS
    late = ExperimentInfo("baseline-late", 10)
    static = ExperimentInfo("static-alone", 0)
    assert reference(drift, [drift, bias, base, late]) == base
    assert reference(late, [drift, base, late]) == base  # a second baseline is compared too
    assert reference(base, INFOS) is None and reference(bias, INFOS) is None
    assert reference(bias, [*INFOS, static]) == static
    assert reference(drift, [drift, ExperimentInfo("tau5", 5)]) is None


def test_facts_are_read_off_the_columns_without_infos(runs, result):
    got = {i.name: i for i in infer_experiments(runs)}
    assert got["baseline"].is_baseline and not got["drift"].is_baseline
    assert got["drift"].teachers == NAMES and got["drift"].drifts
    bias = runs["experiment"] == "bias"
    inferred = study_stats(runs.assign(drift_interval=np.where(bias, 0, 10)))
    assert inferred["drift"]["cohens_d"] == result["drift"]["cohens_d"]
    assert inferred["bias"]["cohens_d"] is None and inferred["bias"]["pearson"] is None


def test_experiment_info_round_trips_through_json():
    info = INFOS[1]
    assert ExperimentInfo.from_dict(json.loads(json.dumps(info.to_dict()))) == ExperimentInfo(
        "bias", 0, NAMES, {k: list(v) for k, v in PROFILES.items()}, scored=True
    )
