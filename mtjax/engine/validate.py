"""Checks of every user-supplied value, run before anything is compiled.

Each failure raises :class:`ConfigError` naming the key, the value and what is allowed, so that
the command line can print one clear line and the notebook API gets the same message.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from mtjax.core.errors import ConfigError, NumericalError
from mtjax.core.teachers import TeacherProfiles
from mtjax.engine.grid import AXES, PLUGIN_GROUPS, get_axis, plugin_axes
from mtjax.engine.rollout import RunParams


@dataclass(frozen=True)
class Range:
    """A closed or half-open numeric range; ``integer`` also demands whole numbers."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    integer: bool = False
    infinite: bool = False  # +inf is allowed (e.g. no budget)

    def describe(self) -> str:
        kind = "a whole number" if self.integer else "a finite number"
        kind = "a number (inf allowed)" if self.infinite else kind
        if self.lo == -math.inf and self.hi == math.inf:
            return kind
        if self.hi == math.inf:
            return f"{kind} {'>' if self.lo_open else '>='} {self.lo:g}"
        left = "(" if self.lo_open else "["
        return f"{kind} in {left}{self.lo:g}, {self.hi:g}]"

    def check(self, key: str, value) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
            raise ConfigError(key, value, f"{self.describe()}; got a {type(value).__name__}")
        v = float(value)
        bad_int = self.integer and not float(v).is_integer()
        below = v <= self.lo if self.lo_open else v < self.lo
        finite = math.isfinite(v) or (self.infinite and v == math.inf)
        if not finite or bad_int or below or v > self.hi:
            raise ConfigError(key, value, self.describe())


PROBABILITY = Range(0.0, 1.0)
POSITIVE_INT = Range(1, integer=True)
FINITE = Range()

# Axis name -> (config key shown to the user, allowed range).
AXIS_RULES: dict[str, tuple[str, Range]] = {
    "rho": ("advice.rho", PROBABILITY),
    "omega": ("advice.omega", PROBABILITY),
    "sigma": ("advice.sigma", Range(0.0)),
    "drift_interval": ("env.drift_interval", POSITIVE_INT),
    "alpha": ("agent.alpha", Range(0.0, 1.0, lo_open=True)),
    "gamma": ("agent.gamma", PROBABILITY),
    "eps_start": ("agent.eps_start", PROBABILITY),
    "eps_final": ("agent.eps_final", PROBABILITY),
    "eps_decay": ("agent.eps_decay", Range(0.0, 1.0, lo_open=True)),
    "r_goal": ("env.reward.goal", FINITE),
    "r_step": ("env.reward.step", FINITE),
    "r_timeout": ("env.reward.timeout", FINITE),
    "temperature": ("selection.temperature", Range(0.0, lo_open=True)),
    "ucb_c": ("selection.ucb_c", Range(0.0)),
    "risk_lambda": ("selection.risk_lambda", Range(0.0)),
    "budget": ("advice.budget", Range(0.0, infinite=True)),
    "threshold": ("advice.threshold", FINITE),
    "ask_threshold": ("advice.ask_threshold", FINITE),
}
assert set(AXIS_RULES) == set(AXES), "every sweep axis needs a validation rule"


def axis_rule(name: str, base: RunParams | None = None) -> tuple[str, Range] | None:
    """(config key, allowed range) of axis ``name``: a built-in axis, or a number of the base's
    selection or advice rule (its declared ``ranges``, else any finite number); None if unknown.
    """
    if name in AXIS_RULES:
        return AXIS_RULES[name]
    for group in PLUGIN_GROUPS if base is not None else ():
        params = getattr(base, group)
        if isinstance(params.extra, Mapping) and name in params.extra:
            bounds = {k: (lo, hi) for k, lo, hi in params.rule.ranges}
            return f"{group}.extra.{name}", Range(*bounds[name]) if name in bounds else FINITE
    return None


def check_axes(axes: Mapping[str, Sequence[float]], base: RunParams | None = None) -> None:
    """Every axis name is known and every value is in its range; no axis is empty."""
    for name, values in axes.items():
        found = axis_rule(name, base)
        if found is None:
            known = sorted(AXIS_RULES) + ([] if base is None else plugin_axes(base))
            raise ConfigError(name, list(values), f"a sweep axis, one of {known}")
        key, rule = found
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence | np.ndarray):
            raise ConfigError(key, values, "a list of numbers")
        if len(values) == 0:
            raise ConfigError(key, list(values), "a non-empty list of numbers")
        for v in values:
            rule.check(key, v)


def check_cell(key: str, cell, height: int, width: int) -> None:
    """A (row, col) pair inside the grid."""
    arr = np.asarray(cell)
    inside = arr.shape == (2,) and 0 <= arr[0] < height and 0 <= arr[1] < width
    if not inside:
        allowed = f"a [row, col] cell with 0 <= row < {height} and 0 <= col < {width}"
        raise ConfigError(key, arr.tolist(), allowed)


def check_run_params(params: RunParams) -> None:
    """The grid, episode counts, goals, start and every numeric leaf of one run's params."""
    env = params.env
    for key, value in (("env.height", env.height), ("env.width", env.width)):
        POSITIVE_INT.check(key, value)
    if env.height * env.width < 2:
        raise ConfigError("env.height × env.width", env.height * env.width, "at least 2 cells")
    POSITIVE_INT.check("env.max_steps", env.max_steps)
    POSITIVE_INT.check("runs.episodes", params.n_episodes)
    goals = np.asarray(params.goals)
    for i, goal in enumerate(goals):
        check_cell(f"env.goals[{i}]", goal, env.height, env.width)
    if not env.random_start:
        check_cell("env.start", env.start, env.height, env.width)
        if any((np.asarray(env.start) == g).all() for g in goals):
            raise ConfigError("env.start", np.asarray(env.start).tolist(), "a cell that is no goal")
    for name in [*AXIS_RULES, *plugin_axes(params)]:
        key, rule = axis_rule(name, params)
        rule.check(key, np.asarray(get_axis(params, name)).item())


def check_teachers(profiles: TeacherProfiles, height: int, width: int) -> None:
    """Teacher profiles are complete, of one length, inside the grid, with finite rewards."""
    n = profiles.goal.shape[0]
    if n < 1:
        raise ConfigError("teachers.profiles", [], "at least one teacher")
    fields = {
        "start": profiles.start,
        "eps_start": profiles.eps_start,
        "reward.goal": profiles.reward.goal,
        "reward.step": profiles.reward.step,
        "reward.timeout": profiles.reward.timeout,
    }
    for name, value in fields.items():
        if np.shape(value)[0] != n:
            raise ConfigError(
                f"teachers.{name}", np.shape(value)[0], f"{n} values, one per teacher"
            )
    host = {name: np.asarray(value) for name, value in fields.items()}  # no program per index
    goal = np.asarray(profiles.goal)
    for i in range(n):
        check_cell(f"teachers[{i}].goal", goal[i], height, width)
        if not profiles.random_start:
            check_cell(f"teachers[{i}].start", host["start"][i], height, width)
        PROBABILITY.check(f"teachers[{i}].eps_start", float(host["eps_start"][i]))
        for part in ("goal", "step", "timeout"):
            FINITE.check(f"teachers[{i}].reward.{part}", float(host[f"reward.{part}"][i]))


def check_counts(**counts: int | None) -> None:
    """Whole numbers >= 1 (None is allowed and means the default)."""
    for key, value in counts.items():
        if value is not None:
            POSITIVE_INT.check(key, value)


def check_shard(shards: int, shard: int) -> None:
    """``runs.shards`` is a whole number >= 1 and ``runs.shard`` one of ``0 … shards - 1``."""
    check_counts(**{"runs.shards": shards})
    if (
        isinstance(shard, bool)
        or not isinstance(shard, (int, np.integer))
        or not 0 <= shard < shards
    ):
        raise ConfigError("runs.shard", shard, f"a whole number in [0, {shards}) (runs.shards)")


def check_finite(finite: np.ndarray, configs, label: str = "") -> None:
    """Raises :class:`NumericalError` naming every configuration with a non-finite run.

    Args:
      finite: (n_configs, n_seeds) bool, as in ``GridResult.finite``.
      configs: the grid's configurations (a DataFrame, one row each).
      label: the experiment's name, for the message.
    """
    bad = ~np.asarray(finite)
    if not bad.any():
        return
    lines = []
    for c in np.flatnonzero(bad.any(axis=1)):
        values = ", ".join(f"{k}={v}" for k, v in configs.iloc[c].items()) or "the base config"
        lines.append(f"  {values}: seeds {np.flatnonzero(bad[c]).tolist()}")
    where = f" in {label}" if label else ""
    raise NumericalError(
        f"non-finite Q-values or teacher scores{where}; no results were written for:\n"
        + "\n".join(lines)
        + "\n(check the reward magnitudes, alpha and gamma of these configurations)"
    )
