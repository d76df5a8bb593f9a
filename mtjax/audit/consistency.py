"""Internal consistency: which of the paper's numbers cannot hold together under its own setup.

Every bound is computed from the paper's reward profile and episode limit (the claims file's
``setup``). With ``max_steps = M`` and profile ``(r_goal, r_step, r_timeout)``, an episode that
reaches the goal after ``d`` moves (1 <= d <= M) returns ``r_goal + (d - 1) r_step`` and one that
times out returns ``F = (M - 1) r_step + r_timeout``. So every episode (and every run, and every
configuration) with success rate ``s`` has a mean return in
``[s S_min + (1 - s) F, s S_max + (1 - s) F]``, ``S_min`` / ``S_max`` the extreme success returns.
A printed number stands for its rounding interval throughout.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence

import numpy as np
from scipy import stats as sps


@dataclasses.dataclass(frozen=True)
class Episodes:
    """Extreme episode returns of a reward profile and episode limit."""

    fail: float  # F, the return of a timed-out episode
    success_min: float  # S_min
    success_max: float  # S_max

    @classmethod
    def of(cls, goal: float, step: float, timeout: float, max_steps: int) -> Episodes:
        """Returns of ``d = 1 .. max_steps`` successful moves and of a time-out."""
        success = [goal + (d - 1) * step for d in (1, max_steps)]
        return cls((max_steps - 1) * step + timeout, min(success), max(success))


def printed_unit(value: float) -> float:
    """Unit of the last digit of a number as written: 1 for 66, 0.1 for 85.0, 0.01 for 9.23."""
    if isinstance(value, (int, np.integer)):
        return 1.0
    text = repr(float(value))
    return 10.0 ** -len(text.split(".")[1]) if "." in text and "e" not in text else 1.0


def printed(value: float) -> str:
    """A number as the paper prints it (85.0 stays 85.0, 66 stays 66)."""
    unit = printed_unit(value)
    return f"{value:.{max(0, round(-np.log10(unit)))}f}"


def interval(value: float, unit: float) -> tuple[float, float]:
    """The rounding interval of a printed number with last-digit ``unit``."""
    return value - unit / 2, value + unit / 2


def mean_return_bounds(s: tuple[float, float], ep: Episodes) -> tuple[float, float]:
    """Bounds of the mean return at a success rate anywhere in ``s`` (fractions)."""
    s_lo, s_hi = max(s[0], 0.0), min(s[1], 1.0)
    return s_lo * ep.success_min + (1 - s_lo) * ep.fail, s_hi * ep.success_max + (
        1 - s_hi
    ) * ep.fail


def meets(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether two closed intervals intersect."""
    return a[0] <= b[1] and b[0] <= a[1]


def max_sd(mean: float, s: float, ep: Episodes) -> float:
    """The largest population SD of returns with mean ``mean`` and success rate ``s``.

    Each run (or episode) is a point (success rate, mean return) in the triangle with vertices
    (0, F), (1, S_min), (1, S_max). The square of the return is convex, so the variance is
    largest with all mass on the vertices; the two means fix the three weights. NaN where no
    weights fit (the pair itself is impossible).
    """
    p_max = (mean - (1 - s) * ep.fail - s * ep.success_min) / (ep.success_max - ep.success_min)
    weights = np.array([1 - s, s - p_max, p_max])
    if (weights < -1e-12).any():
        return float("nan")
    values = np.array([ep.fail, ep.success_min, ep.success_max])
    return float(np.sqrt(max(weights @ values**2 - mean**2, 0.0)))


def spread_readings(spread: float, n: int) -> dict[str, float]:
    """The SD of per-run values that a printed "±" implies under each reading, for n runs."""
    return {
        "SD": spread,
        "SE (SD/√n)": spread * np.sqrt(n),
        "95% CI half-width": spread * np.sqrt(n) / sps.t.ppf(0.975, n - 1),
    }


def largest_sd(
    mean: tuple[float, float], s: tuple[float, float], ep: Episodes, n: int, grid: int = 21
) -> float:
    """The largest sample SD (ddof=1) of ``n`` values over the rounding box of (mean, s)."""
    sds = [max_sd(m, x, ep) for m in np.linspace(*mean, grid) for x in np.linspace(*s, grid)]
    sds = [v for v in sds if np.isfinite(v)]
    return max(sds) * np.sqrt(n / (n - 1)) if sds else float("nan")


def ratio_range(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    """Range of ``(x - y) / |y| × 100`` over ``x`` in ``a`` and ``y`` in ``b`` (0 not in b)."""
    values = [(x - y) / abs(y) * 100 for x, y in itertools.product(a, b)]
    return min(values), max(values)


def optimal_returns(
    grid: Sequence[int], goals: Sequence[Sequence[int]], weights: Sequence[float], goal: float, step
) -> tuple[np.ndarray, np.ndarray]:
    """Shortest-path return from every start, with its probability, sorted best first.

    Moves are deterministic on an open grid, so the shortest path has Manhattan length ``d``
    and returns ``goal + (d - 1) step``. Starts are uniform over the cells but the goal; goal
    ``i`` is current with probability ``weights[i]``.

    Returns:
        ``(returns, probabilities)``, both sorted by return, highest first.
    """
    h, w = grid
    cells = np.array([(r, c) for r in range(h) for c in range(w)])
    values, probs = [], []
    for g, p in zip(goals, weights, strict=True):
        d = np.abs(cells - np.asarray(g)).sum(axis=1)
        d = d[d > 0]
        values.append(goal + (d - 1) * step)
        probs.append(np.full(d.size, p / d.size))
    values, probs = np.concatenate(values), np.concatenate(probs)
    order = np.argsort(-values, kind="stable")
    return values[order], probs[order]


def best_mean_return(s: float, best: tuple[np.ndarray, np.ndarray], fail: float) -> float:
    """Largest expected mean return at success rate ``s`` under the random start and goal.

    The best a learner can do is to succeed, by a shortest path, from the (start, goal) pairs
    with the highest such returns, a probability mass ``s`` of them, and time out elsewhere.
    """
    values, probs = best
    before = np.concatenate([[0.0], np.cumsum(probs)[:-1]])
    taken = np.clip(s - before, 0.0, probs)
    return float(taken @ values + (1 - s) * fail)


def goal_weights(n_goals: int, drift_interval: int, episodes: int) -> np.ndarray:
    """How often each drift goal is current: goal of episode e is ``(e // τ) mod n``."""
    goal = (np.arange(episodes) // drift_interval) % n_goals
    return np.bincount(goal, minlength=n_goals) / episodes


def cramers_v_range(
    shares: Sequence[tuple[float, float]], lumped: tuple[float, float], n_lumped: int
) -> tuple[float, float]:
    """Range of the goodness-of-fit Cramér's V of shares with one lumped joint share.

    ``V² = (k Σ p² − 1) / (k − 1)`` with ``k`` categories; the lumped share of ``n_lumped``
    teachers contributes least to Σ p² split evenly and most held by one teacher.

    Args:
        shares: Rounding intervals of the individually printed shares (fractions).
        lumped: Rounding interval of the joint share of the remaining teachers.
        n_lumped: How many teachers the joint share covers.
    """
    k = len(shares) + n_lumped
    lo_sq = sum(a**2 for a, _ in shares) + lumped[0] ** 2 / n_lumped
    hi_sq = sum(b**2 for _, b in shares) + lumped[1] ** 2
    v = lambda q: np.sqrt(max(k * q - 1, 0.0) / (k - 1))  # noqa: E731
    return float(v(lo_sq)), float(v(hi_sq))
