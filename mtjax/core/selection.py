"""Teacher selection: which teacher the student asks at a step.

A rule is a static string; every rule reads the same :class:`Scores` (running sums of the reward
credited to each teacher) or, for ``"goal"``, the teachers' goals. Adding a rule is one branch in
:func:`score_values` or :func:`select`.

Rules:
  goal: ``argmin_i |g_i − g̃|₁`` to the perceived goal, ties to the lowest index.
  cumulative: ``argmax_i C_i``, the sum of credited rewards.
  mean: ``argmax_i C_i / n_i``, the mean credited reward per consultation (0 before any).
  ucb: mean plus ``c · sqrt(log(1 + N) / n_i)``; a teacher never credited goes first.
  risk: mean minus ``λ ·`` the standard deviation of the credited rewards.
  softmax: draws ``i`` with probability ∝ ``exp(mean_i / temperature)``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from mtjax.core.qlearning import greedy
from mtjax.core.types import Array, pytree_dataclass, static_field

RULES = ("goal", "cumulative", "mean", "ucb", "risk", "softmax")


@pytree_dataclass
class SelectionParams:
    """The selection rule (static) and the numeric knobs of the score-based rules (leaves)."""

    temperature: Array  # () float32, softmax
    ucb_c: Array  # () float32, ucb
    risk_lambda: Array  # () float32, risk
    rule: str = static_field("goal")
    random_ties: bool = static_field(False)  # score rules: False gives ties to the lowest index
    credit_selected: bool = static_field(False)  # True: credit every selected step, not advised


def selection_params(
    rule: str = "goal",
    *,
    random_ties: bool = False,
    credit_selected: bool = False,
    temperature: float = 1.0,
    ucb_c: float = 1.0,
    risk_lambda: float = 1.0,
) -> SelectionParams:
    """Builds :class:`SelectionParams`; ``rule`` is one of :data:`RULES`."""
    if rule not in RULES:
        raise ValueError(f"selection.rule={rule!r} is not one of {RULES}")
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return SelectionParams(
        temperature=f(temperature),
        ucb_c=f(ucb_c),
        risk_lambda=f(risk_lambda),
        rule=rule,
        random_ties=random_ties,
        credit_selected=credit_selected,
    )


class Scores(NamedTuple):
    total: Array  # (n_teachers,) float32 sum of credited rewards, C_i
    count: Array  # (n_teachers,) float32 number of credited steps, n_i
    sq_total: Array  # (n_teachers,) float32 sum of squared credited rewards


def init_scores(n_teachers: int) -> Scores:
    """All-zero scores at the start of a run."""
    zeros = jnp.zeros((n_teachers,), jnp.float32)
    return Scores(total=zeros, count=zeros, sq_total=zeros)


def credit(scores: Scores, teacher: Array, reward: Array, apply: Array) -> Scores:
    """Adds ``reward`` to ``teacher``'s scores where ``apply`` is True.

    A scatter at the teacher's index rather than a select over all teachers: the reward is
    then computed once, not once per teacher (XLA on CPU recomputes a fused chain per element).
    """
    index = jnp.where(apply, teacher, scores.total.shape[0])  # out of range: dropped
    add = lambda x, v: x.at[index].add(v, mode="drop")  # noqa: E731
    return Scores(
        total=add(scores.total, reward),
        count=add(scores.count, jnp.float32(1.0)),
        sq_total=add(scores.sq_total, reward * reward),
    )


def _mean(scores: Scores) -> Array:
    return scores.total / jnp.maximum(scores.count, 1.0)


def score_values(scores: Scores, params: SelectionParams) -> Array:
    """(n_teachers,) values that a score rule maximises."""
    mean = _mean(scores)
    if params.rule == "cumulative":
        return scores.total
    if params.rule in ("mean", "softmax"):
        return mean
    if params.rule == "ucb":
        bonus = params.ucb_c * jnp.sqrt(
            jnp.log1p(jnp.sum(scores.count)) / jnp.maximum(scores.count, 1.0)
        )
        return jnp.where(scores.count > 0, mean + bonus, jnp.inf)
    if params.rule == "risk":
        var = jnp.maximum(scores.sq_total / jnp.maximum(scores.count, 1.0) - mean**2, 0.0)
        return mean - params.risk_lambda * jnp.sqrt(var)
    raise ValueError(f"selection.rule={params.rule!r} has no score; rules: {RULES}")


def select(
    params: SelectionParams, scores: Scores, goal_seen: Array, teacher_goals: Array, u: Array
) -> Array:
    """Index of the teacher selected at this step.

    Args:
      params: the rule.
      scores: running credit of each teacher.
      goal_seen: (2,) float32 perceived goal (used by ``"goal"``).
      teacher_goals: (n_teachers, 2) int32 goals the teachers were trained on.
      u: () uniform for random tie-breaking or the softmax draw.

    Returns:
      () int32 teacher index.
    """
    if params.rule == "goal":
        gap = jnp.abs(teacher_goals.astype(jnp.float32) - goal_seen)
        dist = gap[..., 0] + gap[..., 1]  # |·|₁ written out: no reduction call per step
        return greedy(-dist, u, random_ties=False)  # the first nearest, as argmin gives
    values = score_values(scores, params)
    if params.rule == "softmax":
        logits = (values - jnp.max(values)) / params.temperature
        cdf = jnp.cumsum(jnp.exp(logits))
        idx = jnp.sum(cdf < u * cdf[-1])
        return jnp.minimum(idx, values.shape[0] - 1).astype(jnp.int32)
    return greedy(values, u, params.random_ties)
