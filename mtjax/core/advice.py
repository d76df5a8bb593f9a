"""The stochastic advice mechanism: availability ρ, accuracy ω, goal-perception noise σ."""

from __future__ import annotations

import jax.numpy as jnp

from mtjax.core.qlearning import greedy, row_max
from mtjax.core.types import Array, pytree_dataclass, static_field


@pytree_dataclass
class AdviceParams:
    """How often a teacher is consulted, how often it is right, how well it sees the goal."""

    rho: Array  # () float32 probability that the selected teacher is consulted
    omega: Array  # () float32 probability that consulted advice is right
    sigma: Array  # () float32 std of the perceived goal's offset, in cells
    sigma_per_episode: bool = static_field(False)  # True: one offset per episode, not per step


def advice_params(
    rho: float = 0.8, omega: float = 0.8, sigma: float = 0.0, *, sigma_per_episode: bool = False
) -> AdviceParams:
    """Builds :class:`AdviceParams` of float32 scalars."""
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return AdviceParams(
        rho=f(rho), omega=f(omega), sigma=f(sigma), sigma_per_episode=sigma_per_episode
    )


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
    best = greedy(q_s, u_tie, random_ties)
    worst = greedy(-q_s, u_tie, random_ties)
    return jnp.where(u_right < omega, best, worst)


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
