"""The paper's statistics on the run table, as one JSON-serialisable dict.

Per experiment: two-way ANOVA of per-run mean return on (ρ, ω) with η², Tukey HSD across
configurations, Cohen's d of the best configuration against the baseline, χ² and Cramér's V of
the teacher selection counts, and Pearson correlations of teacher reward parameters with the
selection shares. Every part is ``None`` where the data cannot support it; NaN and infinities
become ``None`` so that the result can go straight to ``json.dump``.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
import statsmodels.formula.api as smf
from numpy.polynomial import chebyshev
from scipy import fft, optimize, special
from scipy import stats as sps
from scipy.stats.contingency import association
from statsmodels.stats.anova import anova_lm

from mtjax.analysis.info import ExperimentInfo, infer_experiments, reference
from mtjax.analysis.tables import DEFAULT_KEYS, config_labels, teacher_columns

ANOVA_TERMS = {"C(rho)": "rho", "C(omega)": "omega", "C(rho):C(omega)": "rho:omega"}


def study_stats(
    runs: pd.DataFrame,
    experiments: Iterable[ExperimentInfo] | None = None,
    keys: Sequence[str] = DEFAULT_KEYS,
) -> dict:
    """All statistics of a study, keyed by experiment name.

    Args:
        runs: Output of :func:`mtjax.analysis.tables.run_table`.
        experiments: What is known about each experiment, in study order (default: read off
            the columns by :func:`mtjax.analysis.info.infer_experiments`). An experiment's
            Cohen's d compares it with its :func:`mtjax.analysis.info.reference` baseline; its
            Pearson correlations use its teachers' rewards where they steer the selection.
        keys: Configuration key columns.

    Returns:
        ``{experiment: {"n_runs", "n_configs", "anova", "tukey", "cohens_d", "selection",
        "pearson"}}`` with plain Python values (see the per-part functions).
    """
    infos = list(infer_experiments(runs) if experiments is None else experiments)
    by_name = {i.name: i for i in infos}
    out = {}
    for name, exp in runs.groupby("experiment", sort=True):
        info = by_name.get(str(name)) or infer_experiments(exp)[0]
        base = reference(info, infos)
        exp = exp.assign(config=config_labels(exp, keys).to_numpy())
        selection = selection_stats(exp)
        out[str(name)] = {
            "n_runs": len(exp),
            "n_configs": int(exp["config"].nunique()),
            "anova": anova(exp),
            "tukey": tukey(exp),
            "cohens_d": None if base is None else best_vs_baseline(exp, _of(runs, base), keys),
            "selection": selection,
            "pearson": pearson(selection, info.selection_rewards),
        }
    return jsonable(out)


def _of(runs: pd.DataFrame, info: ExperimentInfo) -> np.ndarray:
    """Per-run mean returns of one experiment."""
    return runs.loc[runs["experiment"] == info.name, "mean_return"].to_numpy()


def anova(exp: pd.DataFrame) -> dict | None:
    """Two-way ANOVA (type 2) of ``mean_return`` on C(rho) × C(omega) with interaction.

    Args:
        exp: Runs of one experiment.

    Returns:
        ``{"rho"|"omega"|"rho:omega": {"F", "p", "df", "ss", "eta_sq"}, "residual": {"df",
        "ss"}}`` with ``eta_sq = SS_factor / SS_total``; ``None`` unless both factors have two
        or more levels and some residual degrees of freedom remain.
    """
    if not {"rho", "omega"} <= set(exp) or min(exp["rho"].nunique(), exp["omega"].nunique()) < 2:
        return None
    n_cells = len(exp.groupby(["rho", "omega"]))
    if len(exp) <= n_cells:
        return None
    data = exp[["mean_return", "rho", "omega"]].astype(float)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        model = smf.ols("mean_return ~ C(rho) * C(omega)", data=data).fit()
        table = anova_lm(model, typ=2)
    ss_total = float(((data["mean_return"] - data["mean_return"].mean()) ** 2).sum())
    result = {
        name: {
            "F": table.at[term, "F"],
            "p": table.at[term, "PR(>F)"],
            "df": table.at[term, "df"],
            "ss": table.at[term, "sum_sq"],
            "eta_sq": table.at[term, "sum_sq"] / ss_total if ss_total > 0 else np.nan,
        }
        for term, name in ANOVA_TERMS.items()
    }
    result["residual"] = {"df": table.at["Residual", "df"], "ss": table.at["Residual", "sum_sq"]}
    return result


def tukey(exp: pd.DataFrame, alpha: float = 0.05) -> list[dict] | None:
    """Tukey HSD (Tukey-Kramer) of ``mean_return`` across the configurations of one experiment.

    The same test as statsmodels' ``pairwise_tukeyhsd``: pooled within-configuration variance
    with ``N - k`` degrees of freedom, pair standard errors ``sqrt(var (1/n_i + 1/n_j) / 2)``,
    ``p_adj = 1 - F(|meandiff| / se)`` and bounds ``meandiff ± q_crit se`` with
    ``F(q_crit) = 1 - alpha``, ``F`` the studentized range CDF of ``k`` means. ``F`` is
    evaluated by :func:`studentized_range_cdf` (fixed Gauss-Legendre rules, all pairs at once)
    instead of scipy's adaptive integration one pair at a time, which statsmodels uses: p
    values and bounds agree with statsmodels' to about 1e-12 (tested to 1e-10).

    Args:
        exp: Runs of one experiment with a ``config`` label column.
        alpha: Family-wise error rate.

    Returns:
        One record ``{group1, group2, meandiff, p_adj, lower, upper, reject}`` per pair of
        configurations with two or more runs each (configurations in sorted order, pairs
        ``group1 < group2``, ``meandiff = mean(group2) - mean(group1)``); ``None`` with fewer
        than two such.
    """
    sizes = exp["config"].value_counts()
    data = exp[exp["config"].isin(sizes.index[sizes >= 2])]
    if data["config"].nunique() < 2:
        return None
    y = data["mean_return"].to_numpy(float)
    groups, label = np.unique(data["config"].to_numpy(), return_inverse=True)
    k, nobs = len(groups), np.bincount(label)
    means = np.bincount(label, weights=y) / nobs
    df = int((nobs - 1).sum())
    i, j = np.triu_indices(k, 1)
    with np.errstate(all="ignore"):
        var = np.var(y - means[label], ddof=k)
        meandiff = means[j] - means[i]
        se = np.sqrt(var * ((1.0 / nobs[j] + 1.0 / nobs[i]) / 2.0))
        q = np.abs(meandiff) / se
    q_crit = studentized_range_ppf(1 - alpha, k, df)
    p_adj = studentized_range_sf(q, k, df)
    half = se * q_crit
    return [
        {
            "group1": groups[a],
            "group2": groups[b],
            "meandiff": meandiff[n],
            "p_adj": p_adj[n],
            "lower": meandiff[n] - half[n],
            "upper": meandiff[n] + half[n],
            "reject": bool(q[n] > q_crit),
        }
        for n, (a, b) in enumerate(zip(i, j, strict=True))
    ]


def _legendre(a: float, b: float, panels: int, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of a composite Gauss-Legendre rule on [a, b]."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    edges = np.linspace(a, b, panels + 1)
    half, mid = np.diff(edges)[:, None] / 2, (edges[:-1] + edges[1:])[:, None] / 2
    return (mid + half * x).ravel(), (half * w).ravel()


Z_RULE = _legendre(-8.5, 8.5, 34, 10)  # the minimum of the k means, in SDs
S_TAIL = 40.0  # the scale rule ends where its density is e^-40 of its mode


def _scale_rule(df: float) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and probability weights for S = sqrt(χ²_df / df), as a rule in t = log S.

    The density of t is proportional to ``exp(df (t - e^(2t) / 2))``; the rule covers the
    interval where that is within e^-40 of its mode (t = 0), panels about one SD wide.
    """
    log_rel = lambda t: df * (t - np.expm1(2 * t) / 2) + S_TAIL  # noqa: E731
    lo = optimize.brentq(log_rel, -S_TAIL / df - 1.0, 0.0, xtol=1e-12)
    hi = optimize.brentq(log_rel, 0.0, np.sqrt(S_TAIL / df) + 1e-3, xtol=1e-12)
    panels = int(np.clip(np.ceil((hi - lo) * np.sqrt(2 * df)), 1, 400))
    t, w = _legendre(lo, hi, panels, 8)
    w = w * np.exp(df * (t - np.expm1(2 * t) / 2))
    return np.exp(t), w / w.sum()


def range_quadrature(w: np.ndarray, k: int) -> np.ndarray:
    """``W(w) = k ∫ φ(z) (Φ(z + w) − Φ(z))^(k−1) dz``, the CDF of the range of ``k`` standard
    normals (z: their minimum), by the fixed rule :data:`Z_RULE` on [−8.5, 8.5]."""
    z, wz = Z_RULE
    phi = np.exp(-z * z / 2) / np.sqrt(2 * np.pi) * wz
    d = special.ndtr(z + np.asarray(w, dtype=float)[..., None]) - special.ndtr(z)
    return k * (np.power(d, k - 1) @ phi)


RANGE_DEGREE = 256  # of the series below: its last coefficients are ~1e-15 or less for k ≤ 2000


@functools.cache
def range_series(k: int) -> tuple[chebyshev.Chebyshev, float]:
    """:func:`range_quadrature` for ``k`` means as a Chebyshev series on [0, top], and top.

    Beyond ``top`` the range's survival function is below its Bonferroni bound
    ``k (k − 1) P(Z > w / √2) = 1e-17``, so ``W = 1`` there in double precision. The series
    interpolates the quadrature at the ``RANGE_DEGREE + 1`` Chebyshev points of the second kind
    (ends included; coefficients by a type-I DCT). Between them it stayed within 3e-15 of the
    quadrature for 2 ≤ k ≤ 100, 2e-14 for k ≤ 500 and 7e-14 for k ≤ 2000.
    """
    top = float(np.sqrt(2.0) * sps.norm.isf(1e-17 / (k * (k - 1))))
    x = np.cos(np.pi * np.arange(RANGE_DEGREE + 1) / RANGE_DEGREE)  # 1 down to -1
    coef = fft.dct(range_quadrature(top * (x + 1) / 2, k), type=1) / RANGE_DEGREE
    coef[[0, -1]] /= 2
    return chebyshev.Chebyshev(coef, domain=[0.0, top]), top


def studentized_range_cdf(q: np.ndarray, k: int, df: float) -> np.ndarray:
    """CDF of the studentized range of ``k`` normal means with ``df`` error degrees of freedom.

    ``F(q) = E[W(q S)]`` with ``S = sqrt(χ²_df / df)`` and ``W`` the CDF of the range of ``k``
    standard normals. ``W`` is a quadrature (:func:`range_quadrature`, a fixed composite
    Gauss-Legendre rule of 34 panels of 10 nodes) interpolated once per ``k`` by a Chebyshev
    series (:func:`range_series`); the expectation over ``S`` is a fixed rule in log S
    (:func:`_scale_rule`), for all ``q`` at once. Against ``scipy.stats.studentized_range.cdf``
    (adaptive ``nquad``, tolerance 1e-11) the quadrature stayed within 2e-12 for 2 ≤ k ≤ 30,
    k ≤ df ≤ 2000, q ≤ 9 (rules twice as fine moved it by less than 2e-13), and the series
    within 2e-15 of the quadrature alone for 2 ≤ k ≤ 150 (2e-14 for k ≤ 500), 1 ≤ df ≤ 5000,
    q ≤ 40: the 300 pairs of 25 configurations take ~20 ms instead of ~1.1 s.

    Args:
        q: Values of the statistic (>= 0), any shape.
        k: Number of means (>= 2).
        df: Error degrees of freedom (> 0).

    Returns:
        ``F(q)`` clipped to [0, 1], NaN where ``q`` is NaN.
    """
    q = np.asarray(q, dtype=float)
    s, ws = _scale_rule(float(df))
    series, top = range_series(int(k))
    flat = q.ravel()
    out = np.empty(flat.shape)
    for start in range(0, flat.size, 2048):  # (2048, n_s) arrays of w at a time
        w = flat[start : start + 2048, None] * s[None, :]
        with np.errstate(invalid="ignore"):
            inside = w < top
        out[start : start + 2048] = np.where(inside, series(np.where(inside, w, 0.0)), 1.0) @ ws
    out = np.where(np.isnan(flat), np.nan, out)
    return np.clip(out, 0.0, 1.0).reshape(q.shape)


def studentized_range_sf(q: np.ndarray, k: int, df: float) -> np.ndarray:
    """``1 − F(q)`` of :func:`studentized_range_cdf`, as scipy's ``studentized_range.sf``.

    Where the Bonferroni bound ``k (k − 1) P(|t_df| > q / √2)`` on the survival function is
    below 1e-17, ``1 − F`` rounds to 0 in double precision and is set to 0 without integrating.
    """
    q = np.asarray(q, dtype=float)
    bound = k * (k - 1) * sps.t.sf(q / np.sqrt(2.0), df)
    need = ~(bound < 1e-17) & np.isfinite(q)
    out = np.where(np.isnan(q), np.nan, 0.0)
    out[need] = 1.0 - studentized_range_cdf(q[need], k, df)
    return out


def studentized_range_ppf(p: float, k: int, df: float) -> float:
    """The ``q`` with ``F(q) = p`` (Brent's method, xtol 1e-14 as scipy's generic ``ppf``)."""
    # F(q) >= 1 - k (k - 1) P(|t| > q / √2): this q has F >= p, so it brackets the root
    right = np.sqrt(2.0) * sps.t.isf((1 - p) / (k * (k - 1)), df) + 1.0
    f = lambda x: float(studentized_range_cdf(np.array([x]), k, df)[0]) - p  # noqa: E731
    return optimize.brentq(f, 0.0, right, xtol=1e-14)


def cohens_d(a: np.ndarray, b: np.ndarray) -> dict | None:
    """Cohen's d with the pooled SD, and Welch's t-test, of ``a`` against ``b``.

    Args:
        a: First sample (e.g. per-run mean returns of the best configuration).
        b: Second sample (e.g. the baseline runs).

    Returns:
        ``{"d", "t", "p", "n1", "n2", "mean1", "mean2"}``, or ``None`` if a sample has fewer
        than two values.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size < 2 or b.size < 2:
        return None
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        t, p = sps.ttest_ind(a, b, equal_var=False)
    return {
        "d": pooled_d(a, b),
        "t": t,
        "p": p,
        "n1": a.size,
        "n2": b.size,
        "mean1": a.mean(),
        "mean2": b.mean(),
    }


def pooled_d(a: np.ndarray, b: np.ndarray) -> np.ndarray | float:
    """Cohen's d of ``a`` against ``b`` with the pooled SD, along the last axis.

    Args:
        a: (..., n1) samples, e.g. one row per bootstrap resample.
        b: (..., n2) samples, broadcast against ``a``'s leading axes.

    Returns:
        ``(mean(a) - mean(b)) / pooled SD`` per leading index (a float for 1-D samples); NaN
        where the pooled SD is not positive or a sample has fewer than two values.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n1, n2 = a.shape[-1], b.shape[-1]
    if n1 < 2 or n2 < 2:
        return float("nan")
    with np.errstate(all="ignore"):
        pooled = np.sqrt(
            ((n1 - 1) * a.var(axis=-1, ddof=1) + (n2 - 1) * b.var(axis=-1, ddof=1)) / (n1 + n2 - 2)
        )
        d = np.where(pooled > 0, (a.mean(axis=-1) - b.mean(axis=-1)) / pooled, np.nan)
    return float(d) if d.ndim == 0 else d


def best_vs_baseline(exp: pd.DataFrame, baseline: np.ndarray, keys: Sequence[str]) -> dict | None:
    """Cohen's d of the experiment's best configuration (highest mean return) vs the baseline.

    Args:
        exp: Runs of one experiment with a ``config`` label column.
        baseline: Per-run mean returns of the baseline experiment.
        keys: Configuration key columns, reported for the chosen configuration.

    Returns:
        :func:`cohens_d`'s dict plus ``"config"`` (label and key values), or ``None``.
    """
    best = exp.groupby("config")["mean_return"].mean().idxmax()
    chosen = exp[exp["config"] == best]
    result = cohens_d(chosen["mean_return"].to_numpy(), baseline)
    if result is None:
        return None
    config = {k: chosen[k].iat[0] for k in keys if k in chosen and k != "experiment"}
    return {"config": {"label": best, **config}, **result}


def cramers_v_gof(counts: np.ndarray) -> dict:
    """χ² goodness of fit of counts against uniform, with Cramér's V = sqrt(χ² / (N (k − 1))).

    Args:
        counts: Non-negative counts of ``k >= 2`` categories with a positive total ``N``; a
            (..., k) array gives one test per leading index (e.g. per bootstrap resample).

    Returns:
        ``{"chi2", "p", "dof", "cramers_v"}``: V is 0 for uniform counts, 1 for a single category.
    """
    counts = np.asarray(counts, dtype=float)
    k = counts.shape[-1]
    chi2, p = sps.chisquare(counts, axis=-1)
    v = np.sqrt(chi2 / (counts.sum(axis=-1) * (k - 1)))
    return {"chi2": chi2, "p": p, "dof": k - 1, "cramers_v": v}


def contingency(table: np.ndarray) -> dict | None:
    """χ² test of independence of a configuration × teacher table, with its Cramér's V.

    Args:
        table: Integer counts, rows configurations, columns teachers.

    Returns:
        ``{"chi2", "p", "dof", "cramers_v", "n_configs"}`` on the rows and columns with positive
        totals, or ``None`` if fewer than two of either remain.
    """
    table = np.asarray(table, dtype=np.int64)
    table = table[table.sum(axis=1) > 0][:, table.sum(axis=0) > 0]
    if min(table.shape) < 2:
        return None
    chi2, p, dof, _ = sps.chi2_contingency(table, correction=False)
    v = association(table, method="cramer", correction=False)
    return {"chi2": chi2, "p": p, "dof": dof, "cramers_v": v, "n_configs": table.shape[0]}


def selection_stats(exp: pd.DataFrame) -> dict | None:
    """Teacher selection counts, shares and their χ² / Cramér's V.

    Args:
        exp: Runs of one experiment with ``advised_T*`` counts and a ``config`` label column.

    Returns:
        ``{"counts", "shares", "gof", "contingency", "configs_dominated_by"}`` where ``gof`` is
        :func:`cramers_v_gof` against uniform selection, ``contingency`` is
        :func:`contingency` of configuration × teacher, and ``configs_dominated_by`` maps each
        teacher to the number of configurations in which it has the largest share (ties: lowest
        index); ``None`` without teachers or advised steps.
    """
    cols = teacher_columns(exp)
    if len(cols) < 2 or exp[cols].to_numpy().sum() <= 0:
        return None
    by_config = exp.groupby("config")[cols].sum()
    counts = by_config.sum().to_numpy()
    advised = by_config[by_config.sum(axis=1) > 0].to_numpy()
    winners = np.bincount(advised.argmax(axis=1), minlength=len(cols))
    names = [c.removeprefix("advised_") for c in cols]
    return {
        "counts": dict(zip(names, counts, strict=True)),
        "shares": dict(zip(names, counts / counts.sum(), strict=True)),
        "gof": cramers_v_gof(counts),
        "contingency": contingency(by_config.to_numpy()),
        "configs_dominated_by": dict(zip(names, winners, strict=True)),
    }


def pearson(selection: dict | None, profiles: Mapping[str, Sequence[float]] | None) -> dict | None:
    """Pearson r of each teacher reward parameter with the teachers' selection shares.

    Args:
        selection: Output of :func:`selection_stats`.
        profiles: Parameter name to one value per teacher.

    Returns:
        ``{parameter: {"r", "p", "n"}}`` for the parameters with one value per teacher (r and p
        are ``None`` where undefined, e.g. constant values); ``None`` without selection or
        profiles.
    """
    if selection is None or not profiles:
        return None
    shares = np.fromiter(selection["shares"].values(), dtype=float)
    out = {}
    for name, values in profiles.items():
        x = np.asarray(values, dtype=float)
        if x.size != shares.size:
            continue
        ok = np.isfinite(x) & np.isfinite(shares)
        r = p = np.nan
        if ok.sum() >= 3 and np.ptp(x[ok]) > 0 and np.ptp(shares[ok]) > 0:
            r, p = sps.pearsonr(x[ok], shares[ok])
        out[name] = {"r": r, "p": p, "n": int(ok.sum())}
    return out


def jsonable(value: object) -> object:
    """Plain-Python copy of nested dicts/lists of numpy scalars; NaN and ±inf become ``None``.

    Args:
        value: A nested structure of dicts, lists, tuples, arrays and scalars.

    Returns:
        The same structure built from dict, list, str, bool, int, float and None only.
    """
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [jsonable(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value
