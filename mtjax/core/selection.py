"""Teacher selection: which teacher the student asks at a step, as a plug-in value.

A rule is a :class:`Selection`: a pure function of one step's :class:`SelectionInputs` (the
teachers' running :class:`Scores`, the perceived goal, the teachers' goals) and the uniforms it
declares, in the spirit of optax's ``GradientTransformation``. The built-in rules below are
instances of it; a user's rule is a peer of them, passed in ``selection_params(rule=...)``, with
its own numbers in ``SelectionParams.extra`` (leaves: swept with ``vmap``, folded into run keys).

Rules (:data:`RULES`):
  goal: ``argmin_i |g_i − g̃|₁`` to the perceived goal, ties to the lowest index.
  cumulative: ``argmax_i C_i``, the sum of credited rewards.
  mean: ``argmax_i C_i / n_i``, the mean credited reward per consultation (0 before any).
  ucb: mean plus ``c · sqrt(log(1 + N) / n_i)``; a teacher never credited goes first.
  risk: mean minus ``λ ·`` the standard deviation of the credited rewards.
  softmax: draws ``i`` with probability ∝ ``exp(mean_i / temperature)``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax.numpy as jnp

from mtjax.core.credit import ADVISED, SELECTED, Credit, Scores
from mtjax.core.qlearning import greedy
from mtjax.core.types import Array, mechanism_repr, pytree_dataclass, static_field


class SelectionInputs(NamedTuple):
    """What a rule may read at a step."""

    scores: Scores  # (n_teachers,) each: the running credit of every teacher
    goal_seen: Array  # (2,) float32 the perceived goal, (row, col)
    teacher_goals: Array  # (n_teachers, 2) int32 the goals the teachers were trained on


class Selection(NamedTuple):
    """A teacher-selection rule: a pure function and what it reads.

    Attributes:
      select: ``(params, inputs, u) -> () int32`` teacher index, where ``params`` is the run's
        :class:`SelectionParams` (its knobs and ``extra``), ``inputs`` a :class:`SelectionInputs`
        and ``u`` the ``(uniforms,)`` float32 uniforms of this step.
      uniforms: how many uniforms per step ``select`` reads; the engine draws only those.
      reads_scores: False when the choice does not depend on the scores; with no uniforms and
        the goal seen exactly, the engine then selects once per episode instead of every step.
      reads_goal: whether it reads the perceived goal; only then are σ's offsets drawn.
      name: shown in errors and reports.
      ranges: ``extra`` key -> (low, high) allowed values of the rule's own numbers.
    """

    select: Callable[[Any, SelectionInputs, Array], Array]
    uniforms: int = 0
    reads_scores: bool = True
    reads_goal: bool = False
    name: str = "custom"
    ranges: tuple[tuple[str, float, float], ...] = ()

    __repr__ = mechanism_repr


def _goal(params: SelectionParams, x: SelectionInputs, u: Array) -> Array:
    gap = jnp.abs(x.teacher_goals.astype(jnp.float32) - x.goal_seen)
    dist = gap[..., 0] + gap[..., 1]  # |·|₁ written out: no reduction call per step
    return greedy(-dist, jnp.float32(0), random_ties=False)  # the first nearest, as argmin


def _mean(scores: Scores) -> Array:
    return scores.total / jnp.maximum(scores.count, 1.0)


def _cumulative_values(params: SelectionParams, scores: Scores) -> Array:
    return scores.total


def _mean_values(params: SelectionParams, scores: Scores) -> Array:
    return _mean(scores)


def _ucb_values(params: SelectionParams, scores: Scores) -> Array:
    bonus = params.ucb_c * jnp.sqrt(
        jnp.log1p(jnp.sum(scores.count)) / jnp.maximum(scores.count, 1.0)
    )
    return jnp.where(scores.count > 0, _mean(scores) + bonus, jnp.inf)


def _risk_values(params: SelectionParams, scores: Scores) -> Array:
    mean = _mean(scores)
    var = jnp.maximum(scores.sq_total / jnp.maximum(scores.count, 1.0) - mean**2, 0.0)
    return mean - params.risk_lambda * jnp.sqrt(var)


@functools.cache  # one value per (name, values, ties): equal rules compile once
def argmax_rule(
    name: str, values: Callable[[Any, Scores], Array], *, random_ties: bool = False
) -> Selection:
    """A rule that takes the teacher of the largest score value.

    Args:
      name: the rule's name.
      values: ``(params, scores) -> (n_teachers,)`` the values maximised.
      random_ties: break ties uniformly (one uniform per step) instead of by lowest index.
    """

    def select(params: SelectionParams, x: SelectionInputs, u: Array) -> Array:
        tie = u[0] if random_ties else jnp.float32(0)
        return greedy(values(params, x.scores), tie, random_ties)

    return Selection(select, uniforms=int(random_ties), name=name)


def _softmax(params: SelectionParams, x: SelectionInputs, u: Array) -> Array:
    values = _mean(x.scores)
    logits = (values - jnp.max(values)) / params.temperature
    cdf = jnp.cumsum(jnp.exp(logits))
    idx = jnp.sum(cdf < u[0] * cdf[-1])
    return jnp.minimum(idx, values.shape[0] - 1).astype(jnp.int32)


GOAL = Selection(_goal, reads_scores=False, reads_goal=True, name="goal")
SOFTMAX = Selection(_softmax, uniforms=1, name="softmax")


@pytree_dataclass
class SelectionParams:
    """The selection rule and credit rule (static) and their numbers (leaves)."""

    temperature: Array  # () float32, softmax
    ucb_c: Array  # () float32, ucb
    risk_lambda: Array  # () float32, risk
    rule: Selection = static_field(GOAL)
    credit: Credit = static_field(ADVISED)
    extra: Any = ()  # a user rule's own numbers: a dict of () float32 leaves (sweep axes)

    @property
    def random_ties(self) -> bool:
        """Whether a built-in argmax rule breaks ties uniformly (it then reads a uniform)."""
        return self.rule.name in _SCORE_VALUES and self.rule.uniforms > 0

    @property
    def credit_selected(self) -> bool:
        """Whether every selected step is credited, not only advised ones."""
        return self.credit == SELECTED


_SCORE_VALUES = {
    "cumulative": _cumulative_values,
    "mean": _mean_values,
    "ucb": _ucb_values,
    "risk": _risk_values,
}


def builtin_rule(name: str, random_ties: bool = False) -> Selection:
    """The built-in rule ``name`` of :data:`RULES`; ``random_ties`` for the argmax rules."""
    if name == "goal":
        return GOAL
    if name == "softmax":
        return SOFTMAX
    return argmax_rule(name, _SCORE_VALUES[name], random_ties=random_ties)


RULES = ("goal", "cumulative", "mean", "ucb", "risk", "softmax")
CREDITS = {"advised": ADVISED, "selected": SELECTED}


def selection_params(
    rule: str | Selection = "goal",
    *,
    random_ties: bool = False,
    credit_selected: bool = False,
    credit: Credit | None = None,
    temperature: float = 1.0,
    ucb_c: float = 1.0,
    risk_lambda: float = 1.0,
    extra: Mapping[str, float] | None = None,
) -> SelectionParams:
    """Builds :class:`SelectionParams`.

    Args:
      rule: one of :data:`RULES`, or a :class:`Selection` of one's own.
      random_ties: the built-in argmax rules break ties uniformly instead of by lowest index.
      credit_selected: credit every step a teacher was selected, not only advised steps.
      credit: a :class:`mtjax.core.credit.Credit` of one's own (overrides ``credit_selected``).
      temperature, ucb_c, risk_lambda: the knobs of softmax, ucb and risk.
      extra: the numbers of a user's rule (each a sweepable axis of that name).
    """
    if isinstance(rule, str):
        if rule not in RULES:
            raise ValueError(f"selection.rule={rule!r} is not one of {RULES}")
        rule = builtin_rule(rule, random_ties)
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return SelectionParams(
        temperature=f(temperature),
        ucb_c=f(ucb_c),
        risk_lambda=f(risk_lambda),
        rule=rule,
        credit=credit or (SELECTED if credit_selected else ADVISED),
        extra={k: f(v) for k, v in extra.items()} if extra else (),
    )


def select(
    params: SelectionParams, scores: Scores, goal_seen: Array, teacher_goals: Array, u: Array
) -> Array:
    """Index of the teacher ``params.rule`` selects at this step.

    Args:
      params: the rule and its numbers.
      scores: running credit of each teacher.
      goal_seen: (2,) float32 perceived goal (used by ``"goal"``).
      teacher_goals: (n_teachers, 2) int32 goals the teachers were trained on.
      u: () or (uniforms,) float32 uniforms for random tie-breaking or a draw.

    Returns:
      () int32 teacher index.
    """
    u = jnp.reshape(jnp.asarray(u, jnp.float32), (-1,))
    return params.rule.select(params, SelectionInputs(scores, goal_seen, teacher_goals), u)
