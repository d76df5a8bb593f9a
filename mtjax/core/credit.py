"""How a teacher is credited: the running scores a selection rule reads, and the credit rule.

A credit rule is a :class:`Credit`: a pure function of one step's :class:`CreditInputs` that
says how much the selected teacher is credited and whether the step is booked at all. The
scores live in a *ledger*, one row per teacher of ``(C_i, n_i, Σ r², advised)``, so that booking
a step is one write of one row (:func:`book`); :func:`credit` is the same booking seen as
:class:`Scores`. The advised counts run over the whole run: their sum is the advice budget
spent.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

from mtjax.core.rows import add_row
from mtjax.core.types import Array, mechanism_repr

LEDGER_WORDS = 4  # C_i, n_i, Σ r², advised steps


class Scores(NamedTuple):
    total: Array  # (n_teachers,) float32 sum of credited rewards, C_i
    count: Array  # (n_teachers,) float32 number of credited steps, n_i
    sq_total: Array  # (n_teachers,) float32 sum of squared credited rewards
    advised: Array  # (n_teachers,) float32 advised steps so far in the run


class CreditInputs(NamedTuple):
    """What a credit rule may read after a step on which a teacher was selected."""

    r_teacher: Array  # () float32 the transition's reward under the teacher's own profile
    r_student: Array  # () float32 the transition's reward under the student's profile
    advised: Array  # () bool whether the teacher's advice was taken


class Credit(NamedTuple):
    """A credit rule.

    Attributes:
      amount: ``(inputs) -> (amount, booked)``: () float32 credited to the selected teacher and
        () bool whether the step counts at all (a step not booked changes no score).
      name: shown in errors and reports.
    """

    amount: Callable[[CreditInputs], tuple[Array, Array]]
    name: str = "custom"

    __repr__ = mechanism_repr


def _on_advised(x: CreditInputs) -> tuple[Array, Array]:
    return x.r_teacher, x.advised


def _on_selected(x: CreditInputs) -> tuple[Array, Array]:
    return x.r_teacher, jnp.bool_(True)


ADVISED = Credit(_on_advised, "advised")  # the spec: C_T* += R_T* after a step T* advised
SELECTED = Credit(_on_selected, "selected")  # the option: every step T* was selected


def init_scores(n_teachers: int) -> Scores:
    """All-zero scores at the start of a run."""
    zeros = jnp.zeros((n_teachers,), jnp.float32)
    return Scores(total=zeros, count=zeros, sq_total=zeros, advised=zeros)


def ledger_of(scores: Scores) -> Array:
    """(n_teachers, LEDGER_WORDS) float32 ledger rows of ``scores``."""
    return jnp.stack(scores, axis=-1)


def scores_of(ledger: Array) -> Scores:
    """The :class:`Scores` of a ledger."""
    return Scores(*(ledger[..., i] for i in range(LEDGER_WORDS)))


def spent(ledger: Array) -> Array:
    """() float32 advised steps of the run so far, all teachers (the budget spent)."""
    total = ledger[0, 3]
    for i in range(1, ledger.shape[0]):  # written out: no reduction call per step on CPU
        total = total + ledger[i, 3]
    return total


def book(
    ledger: Array, teacher: Array, amount: Array, booked: Array, tallies: tuple[Array, ...]
) -> Array:
    """Credits ``amount`` to ``teacher`` where ``booked``, and counts the step in its tallies.

    ``tallies`` are () bools for the ledger's columns from the fourth on: first whether the step
    was advised, then any further counts the ledger keeps (the engine keeps its per-episode
    counters there, so counting a step costs no more than booking it).

    One write of one row at the teacher's index (:func:`mtjax.core.rows.add_row`) rather than a
    select over all teachers: the amount is then computed once, not once per teacher (XLA on CPU
    recomputes a fused chain per element of each consumer).
    """
    touched = booked
    for flag in tallies:
        touched = touched | flag
    index = jnp.where(touched, teacher, ledger.shape[0])  # out of range: dropped
    zero = jnp.float32(0.0)
    credited = [jnp.where(booked, x, zero) for x in (amount, jnp.float32(1.0), amount * amount)]
    row = jnp.stack([*credited, *(flag.astype(jnp.float32) for flag in tallies)])
    return add_row(ledger, (index,), row)


def credit(
    scores: Scores, teacher: Array, reward: Array, apply: Array, advised: Array | bool = False
) -> Scores:
    """Adds ``reward`` to ``teacher``'s scores where ``apply``, and counts an advised step
    where ``advised`` (:func:`book`)."""
    return scores_of(book(ledger_of(scores), teacher, reward, apply, (jnp.asarray(advised),)))
