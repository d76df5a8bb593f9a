"""The internal-consistency section of the audit: every check computed from the claims file."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from mtjax.analysis.measures import select_group
from mtjax.audit import consistency as cs

DRIFT_EXPERIMENTS = frozenset({"baseline", "drift", "uncertainty"})  # random starts, drift goals


def episodes_of(setup: Mapping) -> cs.Episodes:
    """Extreme episode returns of the paper's reward profile and episode limit."""
    r = setup["reward"]
    return cs.Episodes.of(r["goal"], r["step"], r["timeout"], setup["max_steps"])


def _best(setup: Mapping) -> tuple[np.ndarray, np.ndarray]:
    goals = setup["drift_goals"]
    weights = cs.goal_weights(len(goals), setup["drift_interval"], setup["episodes_per_run"])
    return cs.optimal_returns(
        setup["grid"], goals, weights, setup["reward"]["goal"], setup["reward"]["step"]
    )


def _f(x: float, digits: int = 2) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def _yes(ok: bool) -> str:
    return "consistent" if ok else "**impossible**"


def pair_rows(setup: Mapping, claims: Sequence, runs: pd.DataFrame | None = None) -> list[dict]:
    """One record per printed (mean return, success rate) pair: bounds and verdicts."""
    by_id = {c.id: c for c in claims}
    ep, best = episodes_of(setup), _best(setup)
    rows = []
    for c in claims:
        if not c.pair:
            continue
        s_claim = by_id[c.pair]
        ret = cs.interval(c.claimed, c.unit)
        s = tuple(v / s_claim.scale for v in cs.interval(s_claim.claimed, s_claim.unit))
        lo, hi = cs.mean_return_bounds(s, ep)
        tight = np.nan
        if c.measure["experiment"] in DRIFT_EXPERIMENTS:
            tight = cs.best_mean_return(min(s[1], 1.0), best, ep.fail)
        rows.append(
            {
                "claim": c,
                "success": s_claim,
                "low": lo,
                "high": hi,
                "tight": tight,
                "possible": cs.meets(ret, (lo, hi)),
                "achievable": not ret[0] > tight,
                "measured": _measured_pair(runs, c, ep) if runs is not None else "",
            }
        )
    return rows


def _measured_pair(runs: pd.DataFrame, claim, ep: cs.Episodes) -> str:
    group = select_group(runs, claim.measure["experiment"], claim.measure.get("where"))
    if not group:
        return "–"
    ret = np.concatenate([g.cols["mean_return"] for g in group]).mean()
    s = np.concatenate([g.cols["success_rate"] for g in group]).mean()
    lo, hi = cs.mean_return_bounds((s, s), ep)
    inside = lo - 1e-6 <= ret <= hi + 1e-6
    return f"{ret:.2f} at {100 * s:.1f}%: {'within' if inside else '**outside**'}"


def pairs_section(setup: Mapping, claims: Sequence, runs: pd.DataFrame | None) -> str:
    """Markdown: each printed (return, success) pair against the bounds of its success rate."""
    ep = episodes_of(setup)
    lines = [
        "### Mean return vs success rate",
        f"Under the paper's profile (goal {setup['reward']['goal']:g}, step "
        f"{setup['reward']['step']:g}, time-out {setup['reward']['timeout']:g}, "
        f"{setup['max_steps']} steps) a successful episode returns between "
        f"{ep.success_min:.2f} (goal on the last step) and {ep.success_max:.2f} (one move), and a "
        f"timed-out one returns exactly {ep.fail:.2f}. A success rate s therefore bounds the "
        f"mean return to [{ep.success_min:.2f}·s {ep.fail:+.2f}·(1−s), "
        f"{ep.success_max:.2f}·s {ep.fail:+.2f}·(1−s)], assuming both numbers are over the "
        "same episodes. *Best achievable* sharpens the upper bound for the drift experiments: "
        "succeed by a shortest path from the best starts (uniform over the cells but the goal, "
        "goals in the drift cycle), time out elsewhere; it holds in expectation over starts.",
        "",
        "| configuration | paper: return @ success | bounds on the mean return | "
        "best achievable | verdict | measured here |",
        "|---|---|---|---|---|---|",
    ]
    for r in pair_rows(setup, claims, runs):
        c, s = r["claim"], r["success"]
        verdict = _yes(r["possible"])
        if r["possible"] and not r["achievable"]:
            verdict = "**impossible** (above the best achievable)"
        lines.append(
            f"| {c.id.removesuffix('_return')} | "
            f"{cs.printed(c.claimed)} @ {cs.printed(s.claimed)}% | "
            f"[{_f(r['low'])}, {_f(r['high'])}] | {_f(r['tight'])} | {verdict} | "
            f"{r['measured']} |"
        )
    return "\n".join(lines)


def spread_section(setup: Mapping, claims: Sequence) -> str:
    """Markdown: what each printed "±" implies under each reading, against the largest SD."""
    by_id = {c.id: c for c in claims}
    ep, n = episodes_of(setup), setup["runs_per_config"]
    readings = list(cs.spread_readings(1.0, n))
    lines = [
        "### What the ± values can be",
        f"For each printed mean ± x with its success rate, the largest SD that per-run means "
        f"(or episode returns) can have: every run is a point (success rate, mean return) in "
        f"the triangle (0, {ep.fail:.2f}), (1, {ep.success_min:.2f}), (1, "
        f"{ep.success_max:.2f}); the variance is largest with all mass on its corners "
        f"(sample SD, n = {n}, over the rounding box of the pair). The printed x implies an SD "
        "under each reading; the reading is possible if that SD fits.",
        "",
        f"| configuration | ± | largest SD | {' | '.join(readings)} |",
        f"|---|---|---|{'---|' * len(readings)}",
    ]
    for c in claims:
        if c.spread is None or not c.pair:
            continue
        s_claim = by_id[c.pair]
        ret = cs.interval(c.claimed, c.unit)
        s = tuple(v / s_claim.scale for v in cs.interval(s_claim.claimed, s_claim.unit))
        top = cs.largest_sd(ret, s, ep, n)
        low_spread = cs.interval(c.spread, cs.printed_unit(c.spread))[0]
        cells = []
        for _, sd in cs.spread_readings(low_spread, n).items():
            ok = np.isfinite(top) and sd <= top
            cells.append(f"SD {sd:.2f}: {'possible' if ok else '**impossible**'}")
        top_text = _f(top) if np.isfinite(top) else "– (pair impossible)"
        name = c.id.removesuffix("_return")
        lines.append(f"| {name} | {c.spread:g} | {top_text} | {' | '.join(cells)} |")
    return "\n".join(lines)


def ratio_section(claims: Sequence) -> str:
    """Markdown: each printed percentage gain against the two printed returns it compares."""
    by_id = {c.id: c for c in claims}
    lines = [
        "### Percentage gains from the printed returns",
        "A gain read as (R − R_ref) / |R_ref| × 100%, over the rounding intervals of both "
        "printed returns.",
        "",
        "| claim | R | R_ref | gain the returns allow | paper | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for c in claims:
        if len(c.compares) != 2:
            continue
        a, b = (by_id[i] for i in c.compares)
        lo, hi = cs.ratio_range(cs.interval(a.claimed, a.unit), cs.interval(b.claimed, b.unit))
        ok = cs.meets((lo, hi), cs.interval(c.claimed, c.unit))
        lines.append(
            f"| `{c.id}` | {a.claimed:g} | {b.claimed:g} | [{lo:.2f}%, {hi:.2f}%] | "
            f"{c.claimed:g}% | {_yes(ok)} |"
        )
    return "\n".join(lines)


def share_section(setup: Mapping, claims: Sequence) -> str:
    """Markdown: the printed selection shares add up, and the Cramér's V they imply."""
    shares = [c for c in claims if c.kind == "share"]
    if not shares:
        return ""
    boxes = [tuple(v / c.scale for v in cs.interval(c.claimed, c.unit)) for c in shares]
    total = (100 * sum(b[0] for b in boxes), 100 * sum(b[1] for b in boxes))
    names = ", ".join(f"{c.claimed:g}%" for c in shares)
    lines = [
        "### Selection shares",
        f"The printed shares ({names}) sum to [{total[0]:.3f}%, {total[1]:.3f}%]: "
        f"{_yes(cs.meets(total, (100.0, 100.0)))} with 100%.",
    ]
    single = [b for c, b in zip(shares, boxes, strict=True) if len(c.measure["teachers"]) == 1]
    lumped = [
        (b, len(c.measure["teachers"]))
        for c, b in zip(shares, boxes, strict=True)
        if len(c.measure["teachers"]) > 1
    ]
    v_claim = next((c for c in claims if c.measure["quantity"] == "cramers_v"), None)
    covered = sum(len(c.measure["teachers"]) for c in shares)
    if v_claim is not None and len(lumped) == 1 and covered == setup["teachers"]:
        lo, hi = cs.cramers_v_range(single, *lumped[0])
        ok = cs.meets((lo, hi), cs.interval(v_claim.claimed, v_claim.unit))
        lines.append(
            f"Read as goodness of fit against uniform selection of {setup['teachers']} teachers, "
            f"V² = (k Σp² − 1)/(k − 1); these shares allow V in [{lo:.3f}, {hi:.3f}] (the joint "
            f"share split evenly or held by one teacher), against the printed "
            f"{v_claim.claimed:g}: {_yes(ok)}. Read as the χ² of a configuration × teacher "
            "table, V measures how selection differs between configurations and the shares "
            "do not bound it; it is 0 when every configuration has the same shares, however "
            "lopsided."
        )
    return "\n\n".join(lines)


def effect_size_section(setup: Mapping, claims: Sequence) -> str:
    """Markdown: the smallest Cohen's d that the printed means and ± (read as SD) allow."""
    by_id = {c.id: c for c in claims}
    d_claim = next((c for c in claims if c.measure["quantity"] == "cohens_d"), None)
    if d_claim is None or "optimal_return" not in by_id or "baseline_return" not in by_id:
        return ""
    best, base = by_id["optimal_return"], by_id["baseline_return"]
    s_base = by_id[base.pair]
    ep, n = episodes_of(setup), setup["runs_per_config"]
    s = tuple(v / s_base.scale for v in cs.interval(s_base.claimed, s_base.unit))
    sd_base = cs.largest_sd(cs.interval(base.claimed, base.unit), s, ep, n)
    sd_best = cs.interval(best.spread, cs.printed_unit(best.spread))[1]
    gap = cs.interval(best.claimed, best.unit)[0] - cs.interval(base.claimed, base.unit)[1]
    d_min = gap / np.sqrt((sd_best**2 + sd_base**2) / 2)
    return "\n".join(
        [
            "### Effect size",
            f"With the optimal configuration's ± read as SD ({best.spread:g}) and the baseline's "
            f"SD at most {sd_base:.2f} (computed as for the ± table), the pooled-SD Cohen's d of "
            f"{best.claimed:g} vs {base.claimed:g} is at least {d_min:.2f}: "
            f"{_yes(d_min > d_claim.claimed)} with d > {d_claim.claimed:g}.",
        ]
    )


def totals_section(setup: Mapping) -> str:
    """Markdown: the counts the paper prints against the products of its setup."""
    lines = [
        "### Design counts",
        "",
        "| count | paper | setup product | verdict |",
        "|---|---|---|---|",
    ]
    for t in setup.get("totals", []):
        product = int(np.prod([setup[k] for k in t["product"]]))
        formula = " × ".join(f"{setup[k]:,}" for k in t["product"])
        lines.append(
            f"| {t['text']} | {t['claimed']:,} | {formula} = {product:,} | "
            f"{_yes(product == t['claimed'])} |"
        )
    return "\n".join(lines)


def consistency_markdown(setup: Mapping, claims: Sequence, runs: pd.DataFrame | None) -> str:
    """The internal-consistency section of the audit.

    Args:
        setup: The claims file's ``setup`` (the paper's profile, limits and design).
        claims: The claims (:func:`mtjax.audit.claims.load_claims`).
        runs: The run table, to check this run's own pairs against the same bounds (optional).

    Returns:
        Markdown starting with a level-2 heading.
    """
    parts = [
        "## Internal consistency of the paper's numbers",
        "Which printed numbers cannot hold together under the paper's own reward structure; "
        "every bound below is computed from the setup in the claims file.",
        pairs_section(setup, claims, runs),
        spread_section(setup, claims),
        ratio_section(claims),
        share_section(setup, claims),
        effect_size_section(setup, claims),
        totals_section(setup),
    ]
    return "\n\n".join(p for p in parts if p)
