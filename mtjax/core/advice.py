"""The stochastic advice mechanism: availability ρ, accuracy ω, goal-perception noise σ.

What a consulted teacher advises is a plug-in value, an :class:`Advice`: ``prepare`` summarises
one teacher row once per (teacher, state) before a run, and ``advise`` turns the selected
teacher's summary in the student's state, the student's own row and choice, and the uniforms it
declares into an :class:`Advised` action. The spec's rule (:data:`OMEGA`: right with probability
ω, else the teacher's worst action) is one instance; the engine draws the consultation coin
(availability ρ) itself, so every rule is consulted with probability ρ, and it stops all advice
once the run's budget ``B`` of advised steps is spent.

The advising strategies of SPEC.md (:data:`STRATEGIES`) are instances too. Each decides whether
the selected teacher *offers* advice at a step, from the teacher's importance
``I(s) = max_a Q_T*[s, a] − min_a Q_T*[s, a]``, the student's own choice ``a_S`` and its row:

  always: every step (the paper's mechanism; with a budget, early advising).
  importance: ``I(s) ≥ t``.
  mistake: ``I(s) ≥ t`` and ``a_S`` is not among the teacher's best actions.
  ask_uncertain: the student asks where ``max Q_S[s] − min Q_S[s] < t_S``.
  ask_important: the student asks as above; the teacher answers where ``I(s) ≥ t``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from mtjax.core.qlearning import row_max
from mtjax.core.types import Array, mechanism_repr, pytree_dataclass, static_field


class AdviceInputs(NamedTuple):
    """What an advice rule may read at a step."""

    teacher: Any  # ``prepare`` of the selected teacher's row in the student's state
    student_row: Array  # (n_actions,) float32 the student's Q-values in its state
    own_action: Array  # () int32 the action the student's ε-greedy rule takes


class Advised(NamedTuple):
    """A rule's answer at a step."""

    action: Array  # () int32 the advised action
    offered: Array  # () bool whether the teacher offers advice at all
    wrong: Array  # () bool the advice is the deliberately wrong action
    asked: Array | None = None  # () bool advice was offered or asked for (default: offered)


class Advice(NamedTuple):
    """An advice rule: what a consulted teacher tells the student.

    Attributes:
      prepare: ``(q_row) -> summary``: a pytree of arrays summarising one teacher row
        ((n_actions,) float32), computed once per teacher and state before a run, so a step
        reads the summary instead of the row.
      advise: ``(params, inputs, u, random_ties) -> Advised``, where ``params`` is the run's
        :class:`AdviceParams`, ``inputs`` an :class:`AdviceInputs`, ``u`` the ``(uniforms,)``
        float32 uniforms of this step and ``random_ties`` the run's (static) tie rule.
      uniforms: how many uniforms per step ``advise`` reads; the engine draws only those.
      name: shown in errors and reports.
      ranges: ``(key, low, high)`` allowed values of the rule's own numbers in ``extra``.
    """

    prepare: Callable[[Array], Any]
    advise: Callable[[Any, AdviceInputs, Array, bool], Advised]
    uniforms: int = 0
    name: str = "custom"
    ranges: tuple[tuple[str, float, float], ...] = ()

    __repr__ = mechanism_repr


def perceived_goal(goal: Array, sigma: Array, z: Array) -> Array:
    """``g + σ z``: the goal as the teacher sees it, in continuous (row, col) coordinates."""
    return goal.astype(jnp.float32) + sigma * z


def advise(q_s: Array, u_right: Array, u_tie: Array, omega: Array, random_ties: bool) -> Array:
    """The teacher's advice in one state: ``argmax`` with probability ω, else ``argmin``.

    Args:
      q_s: (n_actions,) the teacher's values in the student's state.
      u_right: () uniform; the advice is right when ``u_right < omega``.
      u_tie: () uniform breaking ties of the chosen ``argmax`` or ``argmin``.
      omega: () accuracy.
      random_ties: static tie rule, shared with the student's greedy choice.

    Returns:
      () int32 advised action.
    """
    return advise_extremes(extremes(q_s), u_right, u_tie, omega, random_ties)


def extremes(q_s: Array) -> Array:
    """() int32 packing of the tied ``argmax`` and ``argmin`` actions of one teacher row.

    Everything :func:`advise` needs from the row, precomputed once per (teacher, state) so that a
    student's step reads one integer instead of a row of values: bits 0–2 hold the number of
    tied maxima, bits 3–10 those actions in ascending order, two bits each; bits 11–21 the same
    for the minima. Rows of at most four actions.
    """
    return _ties(q_s == row_max(q_s)) | (_ties(q_s == -row_max(-q_s)) << 11)


def _ties(flags: Array) -> Array:
    count, packed = jnp.int32(0), jnp.int32(0)
    for i in range(flags.shape[-1]):
        hit = flags[..., i]
        packed = packed | jnp.where(hit, jnp.int32(i) << (3 + 2 * count), 0)
        count = count + hit.astype(jnp.int32)
    return packed | count


def _pick_tie(ties: Array, u_tie: Array, random_ties: bool) -> Array:
    """The tied action ``greedy`` would take: the ``floor(u · count)``-th, or the first."""
    k = jnp.floor(u_tie * (ties & 7)).astype(jnp.int32) if random_ties else jnp.int32(0)
    return (ties >> (3 + 2 * k)) & 3


def advise_extremes(
    packed: Array, u_right: Array, u_tie: Array, omega: Array, random_ties: bool
) -> Array:
    """:func:`advise` from the row's :func:`extremes`: the same action for the same uniforms."""
    best = _pick_tie(packed & 0x7FF, u_tie, random_ties)
    worst = _pick_tie(packed >> 11, u_tie, random_ties)
    return jnp.where(u_right < omega, best, worst)


def _omega(params: AdviceParams, x: AdviceInputs, u: Array, random_ties: bool) -> Advised:
    action = advise_extremes(x.teacher, u[0], u[1], params.omega, random_ties)
    return Advised(action, offered=jnp.bool_(True), wrong=u[0] >= params.omega)


# The spec's advice: argmax with probability ω, else argmin (ties by the run's rule). It reads a
# teacher's row as its packed extremes, one int32, because a step then gathers one word instead
# of a row of four floats and finds no reduction to run (docs/PERFORMANCE.md).
OMEGA = Advice(prepare=extremes, advise=_omega, uniforms=2, name="always")


def importance(q_s: Array) -> Array:
    """() float32 ``I(s) = max_a q_s[a] − min_a q_s[a]``, written out over the small axis."""
    return row_max(q_s) + row_max(-q_s)


def is_best(packed: Array, action: Array) -> Array:
    """() bool whether ``action`` is one of the tied maxima of a row's :func:`extremes`."""
    count = packed & 7
    hits = [(k < count) & (((packed >> (3 + 2 * k)) & 3) == action) for k in range(4)]
    return hits[0] | hits[1] | hits[2] | hits[3]


def _summary(q_s: Array) -> tuple[Array, Array]:
    return extremes(q_s), importance(q_s)


def strategy(name: str, offers: Callable[[AdviceParams, Array, Array, AdviceInputs], tuple]):
    """An :class:`Advice` that advises as :data:`OMEGA` where ``offers`` says so.

    Args:
      name: the strategy's name.
      offers: ``(params, packed, importance, inputs) -> (offered, asked)``, () bools: whether
        the teacher offers advice, and whether advice was offered or asked for.
    """

    def advise(params: AdviceParams, x: AdviceInputs, u: Array, random_ties: bool) -> Advised:
        packed, i_s = x.teacher
        action = advise_extremes(packed, u[0], u[1], params.omega, random_ties)
        offered, asked = offers(params, packed, i_s, x)
        return Advised(action, offered, u[0] >= params.omega, asked)

    return Advice(prepare=_summary, advise=advise, uniforms=2, name=name)


def _important(params, packed, i_s, x):
    offered = i_s >= params.threshold
    return offered, offered


def _mistake(params, packed, i_s, x):
    offered = (i_s >= params.threshold) & ~is_best(packed, x.own_action)
    return offered, offered


def _uncertain(params, x) -> Array:
    return importance(x.student_row) < params.ask_threshold


def _ask_uncertain(params, packed, i_s, x):
    asked = _uncertain(params, x)
    return asked, asked


def _ask_important(params, packed, i_s, x):
    asked = _uncertain(params, x)
    return asked & (i_s >= params.threshold), asked


# Default thresholds, from the study's own trained agents (docs/SPEC_READINGS.md, "Advising
# strategies"): t is about the median importance I(s) over the states of the five drift
# specialists (1,000 training episodes: quartiles 1.1, 3.0, 5.1), so an importance teacher
# speaks in the more important half of its states; t_S is about the median Q-range of a student
# after 1,000 drift episodes alone (quartiles 0.66, 0.85, 1.06), so a trained student asks in
# about half of its states and an untrained one (all zeros) everywhere.
THRESHOLD = 3.0
ASK_THRESHOLD = 0.8

STRATEGIES: dict[str, Advice] = {
    "always": OMEGA,
    "importance": strategy("importance", _important),
    "mistake": strategy("mistake", _mistake),
    "ask_uncertain": strategy("ask_uncertain", _ask_uncertain),
    "ask_important": strategy("ask_important", _ask_important),
}


@pytree_dataclass
class AdviceParams:
    """How often a teacher is consulted, how often it is right, how well it sees the goal."""

    rho: Array  # () float32 probability that the selected teacher is consulted
    omega: Array  # () float32 probability that consulted advice is right
    sigma: Array  # () float32 std of the perceived goal's offset, in cells
    # the strategies' numbers: not folded into run keys, so runs that differ only in them share
    # their random numbers (paired comparisons of budgets and thresholds)
    budget: Array = np.float32(np.inf)  # () float32 B, advised steps a run may take
    threshold: Array = np.float32(THRESHOLD)  # () float32 t, teacher importance
    ask_threshold: Array = np.float32(ASK_THRESHOLD)  # () float32 t_S, student uncertainty
    sigma_per_episode: bool = static_field(False)  # True: one offset per episode, not per step
    # False where no run of a compiled batch has a finite budget: the executor sets it so the
    # step loop skips the budget check (a few percent of a step) when nothing can run out
    budgeted: bool = static_field(True)
    rule: Advice = static_field(OMEGA)  # what a consulted teacher advises
    extra: Any = ()  # a user rule's own numbers: a dict of () float32 leaves (sweep axes)


def advice_params(
    rho: float = 0.8,
    omega: float = 0.8,
    sigma: float = 0.0,
    *,
    sigma_per_episode: bool = False,
    strategy: str = "always",
    budget: float = float("inf"),
    threshold: float = THRESHOLD,
    ask_threshold: float = ASK_THRESHOLD,
    rule: Advice | None = None,
    extra: Mapping[str, float] | None = None,
) -> AdviceParams:
    """Builds :class:`AdviceParams` of float32 scalars.

    Args:
      rho: availability, the probability that the selected teacher is consulted.
      omega: accuracy of :data:`OMEGA` advice.
      sigma: std of the perceived goal's offset, in cells.
      sigma_per_episode: one offset per episode instead of one per step.
      strategy: one of :data:`STRATEGIES` (default the paper's ``always``).
      budget: advised steps a run may take (``inf``: no budget).
      threshold: t, the teacher importance ``importance``, ``mistake`` and ``ask_important``
        need.
      ask_threshold: t_S, the student's Q-range under which ``ask_*`` students ask.
      rule: an :class:`Advice` of one's own (overrides ``strategy``).
      extra: the numbers of a user's rule (each a sweepable axis of that name).
    """
    if rule is None and strategy not in STRATEGIES:
        raise ValueError(f"advice.strategy={strategy!r} is not one of {list(STRATEGIES)}")
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return AdviceParams(
        rho=f(rho),
        omega=f(omega),
        sigma=f(sigma),
        budget=f(budget),
        threshold=f(threshold),
        ask_threshold=f(ask_threshold),
        sigma_per_episode=sigma_per_episode,
        rule=rule or STRATEGIES[strategy],
        extra={k: f(v) for k, v in extra.items()} if extra else (),
    )
