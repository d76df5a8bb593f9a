"""The reproduction audit: claims file, verdict rule, measured quantities, consistency bounds."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from mtjax.analysis.measures import (
    GROUP_FIELDS,
    QUANTITIES,
    Measured,
    eta_sq,
    groups_of,
    measure,
    select_group,
    threshold,
)
from mtjax.analysis.stats import anova, cohens_d, cramers_v_gof
from mtjax.analysis.tables import selection_diversity
from mtjax.audit import consistency as cs
from mtjax.audit.claims import (
    NOT_COMPARABLE,
    NOT_REPRODUCED,
    REPRODUCED,
    Claim,
    load_claims,
    measure_claims,
    verdict,
)
from mtjax.audit.consistency_report import episodes_of, pair_rows
from mtjax.audit.report import audit_markdown

LEVELS = (0.2, 0.4, 0.6, 0.8, 1.0)
SETUP, CLAIMS = load_claims()
BY_ID = {c.id: c for c in CLAIMS}


def _rows(experiment, config, seeds, rng, mean, success, advised):
    rows = []
    for seed in range(seeds):
        counts = rng.multinomial(500, advised)
        row = {"experiment": experiment, **config, "seed": seed}
        row |= {"mean_return": mean + rng.normal(), "success_rate": success}
        row["recovery_episodes"] = 2.5 + rng.normal()
        row |= {f"advised_T{i}": c for i, c in enumerate(counts)}
        rows.append(row)
    return rows


def fake_runs(seeds: int = 4, seed: int = 0) -> pd.DataFrame:
    """A made-up run table with every experiment the claims read."""
    rng = np.random.default_rng(seed)
    rows = []
    base = {"sigma": 0.0, "drift_interval": 10}
    for rho in LEVELS:
        for omega in LEVELS:
            cfg = {"rho": rho, "omega": omega, **base}
            rows += _rows("drift", cfg, seeds, rng, -20 + 30 * rho * omega, rho * omega, [0.2] * 5)
            lead = [0.02, 0.03, 0.03, 0.02, 0.9] if rho > 0.2 else [0.9, 0.03, 0.03, 0.02, 0.02]
            rows += _rows("bias", cfg, seeds, rng, 5.0, 0.9, lead)
    rows += _rows(
        "baseline", {"rho": 0.0, "omega": 0.0, **base}, seeds, rng, -15.5, 0.16, [0.2] * 5
    )
    for sigma in (0.0, 1.0, 3.0):
        cfg = {"rho": 0.8, "omega": 0.8, "sigma": sigma, "drift_interval": 10}
        rows += _rows("uncertainty", cfg, seeds, rng, 1 - sigma, 0.7, [0.6, 0.1, 0.1, 0.1, 0.1])
    return pd.DataFrame(rows)


def _claim(kind="value", claimed=10.0, **kw) -> Claim:
    return Claim("x", "made up", kind, claimed, {"quantity": "mean_return"}, "nowhere", **kw)


def _m(low, high, value=None):
    return Measured((low + high) / 2 if value is None else value, low, high, 10)


# --- the claims file -------------------------------------------------------------------------


def test_claims_file_parses_with_unique_ids_and_known_quantities():
    ids = [c.id for c in CLAIMS]
    assert len(ids) == len(set(ids)) >= 30
    assert all(c.measure["quantity"] in QUANTITIES for c in CLAIMS)
    assert all(c.where and c.text for c in CLAIMS)
    for c in CLAIMS:
        assert c.pair is None or BY_ID[c.pair].kind == "value"
        assert all(i in BY_ID for i in c.compares)


def test_claims_cover_the_brief():
    values = {c.id: c.claimed for c in CLAIMS}
    assert values["baseline_return"] == -15.83 and values["share_t4"] == 93.16
    assert values["cramers_v"] == 0.867 and values["recovery_medium"] == (4, 5)
    assert SETUP["reward"] == {"goal": 10.0, "step": -0.1, "timeout": -10.0}


def test_every_claim_maps_to_a_finite_measured_quantity():
    table = measure_claims(
        fake_runs(), CLAIMS, {"profiles": {"goal": [100, 10, 10, 10, 5]}}, n_resamples=99
    )
    assert len(table) == len(CLAIMS)
    finite = np.isfinite(table["value"].to_numpy(float)) | np.isinf(table["value"])
    assert finite.all(), table.loc[~finite, "id"].tolist()
    assert (table["verdict"] != NOT_COMPARABLE).all()


# --- the verdict rule ------------------------------------------------------------------------


def test_value_inside_or_outside_the_ci():
    assert verdict(_claim(claimed=10.0), _m(9.0, 11.0))[0] == REPRODUCED
    assert verdict(_claim(claimed=10.0), _m(10.2, 11.0)) == (NOT_REPRODUCED, "CI above the claim")
    assert verdict(_claim(claimed=10.0), _m(8.0, 9.9)) == (NOT_REPRODUCED, "CI below the claim")


def test_value_uses_the_printed_rounding_interval():
    # 18.1 stands for [18.05, 18.15]: a CI starting at 18.12 meets it, one at 18.16 does not.
    assert verdict(_claim(claimed=18.1), _m(18.12, 19.0))[0] == REPRODUCED
    assert verdict(_claim(claimed=18.1), _m(18.16, 19.0))[0] == NOT_REPRODUCED
    assert verdict(_claim(claimed=159), _m(158.6, 158.9))[0] == REPRODUCED  # 159 -> [158.5, 159.5]


def test_inequality_both_sides_and_straddling():
    gt = _claim("inequality", 2.0, op=">")
    assert verdict(gt, _m(2.1, 5.0))[0] == REPRODUCED
    assert verdict(gt, _m(1.5, 2.5)) == (NOT_REPRODUCED, "CI straddles the bound")
    assert verdict(gt, _m(0.5, 1.9)) == (NOT_REPRODUCED, "CI wholly on the other side")
    lt = _claim("inequality", 0.0, op="<")
    assert verdict(lt, _m(-0.9, -0.1))[0] == REPRODUCED
    assert verdict(lt, _m(0.1, 0.9))[0] == NOT_REPRODUCED


def test_range_threshold_and_not_comparable():
    rng = _claim("range", (2, 3))
    assert verdict(rng, _m(3.3, 3.6))[0] == REPRODUCED  # widened to [1.5, 3.5]
    assert verdict(rng, _m(3.6, 4.0))[0] == NOT_REPRODUCED
    thr = _claim("threshold", 0.6)
    assert verdict(thr, _m(0.6, np.inf))[0] == REPRODUCED
    assert verdict(thr, _m(0.8, 0.8))[0] == NOT_REPRODUCED
    assert verdict(_claim(comparable=False, why="undefined"), _m(9, 11)) == (
        NOT_COMPARABLE,
        "undefined",
    )
    missing = Measured(np.nan, np.nan, np.nan, 0, "no such runs in this output")
    assert verdict(_claim(), missing)[0] == NOT_COMPARABLE
    assert verdict(_claim(), Measured(10.0, np.nan, np.nan, 1))[0] == NOT_COMPARABLE


# --- measured quantities ---------------------------------------------------------------------


def test_eta_sq_equals_the_type2_anova_of_a_balanced_design():
    drift = fake_runs()[lambda d: d["experiment"] == "drift"]
    ref = anova(drift)
    group = select_group(drift, "drift")
    assert eta_sq(group, "omega") == pytest.approx(ref["omega"]["eta_sq"], rel=1e-9)
    assert eta_sq(group, "rho") == pytest.approx(ref["rho"]["eta_sq"], rel=1e-9)


def test_threshold_is_the_lowest_level_from_which_on_returns_clear_zero():
    # Mean return -20 + 30 rho omega: at omega = 1 it is >= 0 from rho = 0.8 (4 > 0, 0.6 -> -2).
    group = select_group(fake_runs(seeds=3), "drift")
    assert threshold(group, "rho", "omega") == pytest.approx(0.8)
    assert threshold(group, "rho", "omega", boundary=100.0) == np.inf


def test_shares_and_led_configurations_of_the_bias_experiment():
    runs = fake_runs()
    share = measure(runs, {"quantity": "share", "experiment": "bias", "teachers": [4]}, seed=1)
    # 20 configurations at 0.9, 5 at 0.02, equal advised steps: (18 + 0.1) / 25
    assert share.value == pytest.approx(0.724, abs=0.005)
    assert share.low <= share.value <= share.high
    led = measure(runs, {"quantity": "configs_led", "experiment": "bias", "teacher": 4})
    assert led.value == 20  # rho = 0.2 (5 configurations) is led by T0


def test_bootstrap_is_seeded_and_missing_runs_are_flagged():
    runs = fake_runs()
    spec = {"quantity": "mean_return", "experiment": "baseline"}
    assert measure(runs, spec, seed=3) == measure(runs, spec, seed=3)
    missing = measure(runs, {"quantity": "mean_return", "experiment": "nope"})
    assert missing.why_missing and np.isnan(missing.value)


# --- the vectorised bootstrap against a plain per-resample loop -----------------------------


def _reference(quantity: str, groups: list, context: dict, **kw) -> float:
    """Each quantity on one resample, written plainly on pooled 1-D arrays (no resample axis)."""

    def pooled(group, col="mean_return"):
        return np.concatenate([s.cols[col] for s in group]) if group else np.array([])

    def mean(group, col="mean_return"):
        v = pooled(group, col)
        return float(np.nanmean(v)) if np.isfinite(v).any() else np.nan

    def counts(group):
        return np.sum([s.cols["advised"].sum(axis=0) for s in group], axis=0)

    def eta(group, factor):
        y = pooled(group)
        levels = np.concatenate([np.full(len(s), s.key[factor]) for s in group])
        ss_total = ((y - y.mean()) ** 2).sum()
        ss = sum((levels == v).sum() * (y[levels == v].mean() - y.mean()) ** 2 for v in set(levels))
        return ss / ss_total if ss_total > 0 else np.nan

    g = groups[0]
    if quantity in ("mean_return", "success_rate", "recovery_episodes"):
        return mean(g, quantity)
    if quantity == "below_threshold_return":
        lv = kw["level"] - 1e-9
        return mean([s for s in g if s.key["rho"] < lv or s.key["omega"] < lv])
    if quantity == "threshold":
        top = max(s.key[kw["other"]] for s in g)
        means = {s.key[kw["factor"]]: mean([s]) for s in g if np.isclose(s.key[kw["other"]], top)}
        level = np.inf
        for value in sorted(means, reverse=True):
            if means[value] < kw["boundary"]:
                break
            level = value
        return level
    if quantity == "eta_sq":
        return eta(g, kw["factor"])
    if quantity == "eta_sq_difference":
        return eta(g, kw["factor"]) - eta(g, kw["other"])
    c = counts(g) if quantity in ("share", "cramers_v", "diversity", "pearson") else None
    if quantity == "share":
        return c[kw["teachers"]].sum() / c.sum() if c.sum() > 0 else np.nan
    if quantity == "configs_led":
        led = [np.argmax(t) == kw["teacher"] for s in g if (t := s.cols["advised"].sum(0)).sum()]
        return float(sum(led))
    if quantity == "cramers_v":
        return cramers_v_gof(c)["cramers_v"] if c.sum() > 0 else np.nan
    if quantity == "diversity":
        return selection_diversity(c / c.sum())
    if quantity == "pearson":
        x = np.asarray(context["profiles"][kw["parameter"]], dtype=float)
        if c.sum() <= 0 or np.ptp(c) == 0:
            return np.nan
        return sps.pearsonr(x, c / c.sum())[0]
    if quantity == "cohens_d":
        return cohens_d(pooled(g), pooled(groups[1]))["d"]
    a, b = mean(g), mean(groups[1])
    if quantity == "improvement":
        return (a - b) / abs(b) if b != 0 else np.nan
    assert quantity == "difference"
    return a - b


def _reference_ci(runs, spec, context, n_resamples, seed):
    """The CI by scipy's bootstrap calling :func:`_reference` once per resample."""
    groups = groups_of(runs, spec)
    kw = {k: v for k, v in spec.items() if k not in GROUP_FIELDS}
    strata = [s for g in groups for s in g]
    cuts = np.cumsum([0, *map(len, groups)])

    def statistic(*idx):
        taken = [s.take(i) for s, i in zip(strata, idx, strict=True)]
        parts = [taken[a:b] for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
        return _reference(spec["quantity"], parts, context, **kw)

    res = sps.bootstrap(
        [np.arange(len(s)) for s in strata],
        statistic,
        vectorized=False,
        n_resamples=n_resamples,
        method="percentile",
        random_state=np.random.default_rng(seed),
    )
    value = _reference(spec["quantity"], groups, context, **kw)
    return value, res.confidence_interval.low, res.confidence_interval.high


def edge_runs() -> pd.DataFrame:
    """:func:`fake_runs` with missing recoveries, a configuration without advice and ties."""
    runs = fake_runs(seeds=3, seed=5)
    drift = runs["experiment"] == "drift"
    for level in (0.6, 1.0):  # one run of the claims' configurations recovers never
        at = runs.index[drift & (runs["rho"] == level) & (runs["omega"] == level)]
        runs.loc[at[0], "recovery_episodes"] = np.nan
    advised = [f"advised_T{i}" for i in range(5)]
    bias = runs["experiment"] == "bias"
    runs.loc[bias & (runs["rho"] == 0.4) & (runs["omega"] == 0.4), advised] = 0
    tie = bias & (runs["rho"] == 0.6) & (runs["omega"] == 0.2)
    runs.loc[tie, advised] = [7, 0, 0, 0, 7]
    return runs


EXTRA_SPECS = [  # boundaries near a configuration's mean: some resamples fail, some reach inf
    {"quantity": "threshold", "experiment": "drift", "factor": "rho", "other": "omega",
     "boundary": 3.9},
    {"quantity": "threshold", "experiment": "drift", "factor": "rho", "other": "omega",
     "boundary": 100.0},
    {"quantity": "configs_led", "experiment": "bias", "teacher": 0},
]  # fmt: skip


@pytest.mark.parametrize("spec", [c.measure for c in CLAIMS] + EXTRA_SPECS)
def test_vectorised_bootstrap_equals_the_per_resample_loop(spec):
    runs, context = edge_runs(), {"profiles": {"goal": [100, 10, 10, 10, 5]}}
    got = measure(runs, spec, context, n_resamples=99, seed=4)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        want = _reference_ci(runs, spec, context, n_resamples=99, seed=4)
    assert type(got.value) is float
    np.testing.assert_allclose(
        [got.value, got.low, got.high], want, rtol=1e-9, atol=1e-12, equal_nan=True
    )


def _take(groups: list, idx: list) -> list:
    return [
        [s.take(i) for s, i in zip(g, ix, strict=True)] for g, ix in zip(groups, idx, strict=True)
    ]


def test_every_quantity_takes_a_resample_axis():
    """Stacked resamples give, row by row, what each resample gives alone."""
    runs, context = edge_runs(), {"profiles": {"goal": [100, 10, 10, 10, 5]}}
    rng = np.random.default_rng(1)
    for spec in [c.measure for c in CLAIMS] + EXTRA_SPECS:
        groups = groups_of(runs, spec)
        fn = QUANTITIES[spec["quantity"]]
        kw = {k: v for k, v in spec.items() if k not in GROUP_FIELDS}
        idx = [[rng.integers(0, len(s), (6, len(s))) for s in g] for g in groups]
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            rows = fn(_take(groups, idx), context, **kw)
            for b in range(6):
                alone = fn(_take(groups, [[i[b] for i in ix] for ix in idx]), context, **kw)
                assert type(alone) is float
                np.testing.assert_allclose(rows[b], alone, rtol=1e-12, equal_nan=True)
        assert rows.shape == (6,)


# --- internal consistency --------------------------------------------------------------------


def test_standard_profile_episode_returns():
    ep = episodes_of(SETUP)
    assert (ep.fail, ep.success_min, ep.success_max) == pytest.approx((-19.9, 0.1, 10.0))


def test_medium_pair_is_impossible_and_baseline_pair_is_not():
    rows = {r["claim"].id: r for r in pair_rows(SETUP, CLAIMS)}
    # 10 * 0.5235 - 19.9 * 0.4765 = -4.247 < 0.445
    assert rows["medium_return"]["high"] == pytest.approx(-4.247, abs=1e-3)
    assert not rows["medium_return"]["possible"]
    assert rows["baseline_return"]["possible"]
    assert rows["baseline_return"]["low"] == pytest.approx(0.1 * 0.1805 - 19.9 * 0.8195)
    assert not rows["optimal_return"]["possible"] and not rows["sigma3_return"]["possible"]
    assert rows["poor_return"]["possible"] and rows["sigma1_return"]["possible"]


def test_largest_sd_by_hand():
    ep = cs.Episodes(-19.9, 0.1, 10.0)
    assert cs.max_sd(-19.9, 0.0, ep) == pytest.approx(0.0)
    # half the mass at (1, 10), half at (0, -19.9): SD = 29.9 / 2
    assert cs.max_sd(-4.95, 0.5, ep) == pytest.approx(14.95)
    assert np.isnan(cs.max_sd(0.45, 0.523, ep))
    poor = cs.largest_sd((-14.855, -14.845), (0.1805, 0.1815), ep, 50)
    assert 10.9 < poor < 11.225  # so 11.23 cannot be an SD


def test_gains_from_printed_returns():
    lo, hi = cs.ratio_range(cs.interval(9.23, 0.01), cs.interval(-15.83, 0.01))
    assert hi < 158.5  # "159%" cannot come from 9.23 vs -15.83
    lo, hi = cs.ratio_range(cs.interval(2.11, 0.01), cs.interval(-0.85, 0.01))
    assert lo < 348 < hi


def test_cramers_v_implied_by_the_shares():
    lo, hi = cs.cramers_v_range([(0.93155, 0.93165), (0.01485, 0.01495)], (0.05345, 0.05355), 3)
    assert 0.913 < lo <= hi < 0.917


def test_best_mean_return_at_full_success_is_the_mean_shortest_path_return():
    weights = cs.goal_weights(5, 10, 1000)
    best = cs.optimal_returns((10, 10), SETUP["drift_goals"], weights, 10.0, -0.1)
    # corners: mean distance 900 / 99; centre (5, 5): 500 / 99
    mean_d = (4 * 900 / 99 + 500 / 99) / 5
    assert cs.best_mean_return(1.0, best, -19.9) == pytest.approx(10 - 0.1 * (mean_d - 1))
    assert cs.best_mean_return(0.0, best, -19.9) == pytest.approx(-19.9)


def test_audit_markdown_has_one_row_per_claim(tmp_path: Path):
    text = audit_markdown(tmp_path, fake_runs(seeds=2), n_resamples=99)
    assert text.startswith("## Claims vs measured")
    assert "**Verdict rule.**" in text and "## Internal consistency" in text
    assert sum(line.startswith("| `") for line in text.splitlines()) >= 2 * len(CLAIMS)
    assert "| medium | 0.45 @ 52.3% |" in text
