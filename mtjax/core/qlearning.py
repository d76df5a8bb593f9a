"""Tabular Q-learning: the ε schedule, greedy and ε-greedy choice, the one-step update."""

from __future__ import annotations

import jax.numpy as jnp

from mtjax.core.env import N_ACTIONS
from mtjax.core.types import Array, pytree_dataclass, static_field


@pytree_dataclass
class AgentParams:
    """Q-learning hyperparameters (leaves) and the program's tie and time-out rules (static)."""

    alpha: Array  # () float32 learning rate
    gamma: Array  # () float32 discount
    eps_start: Array  # () float32 ε at episode 0
    eps_final: Array  # () float32 floor of ε
    eps_decay: Array  # () float32 per-episode decay factor
    random_ties: bool = static_field(True)  # False: lowest index wins a tie
    bootstrap_timeout: bool = static_field(False)  # True: time-out is truncation, not terminal


def agent_params(
    alpha: float = 0.1,
    gamma: float = 0.9,
    eps_start: float = 0.2,
    eps_final: float = 0.01,
    eps_decay: float = 0.995,
    *,
    random_ties: bool = True,
    bootstrap_timeout: bool = False,
) -> AgentParams:
    """Builds :class:`AgentParams`; the defaults are the study's."""
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return AgentParams(
        alpha=f(alpha),
        gamma=f(gamma),
        eps_start=f(eps_start),
        eps_final=f(eps_final),
        eps_decay=f(eps_decay),
        random_ties=random_ties,
        bootstrap_timeout=bootstrap_timeout,
    )


def epsilon(episode: Array, params: AgentParams) -> Array:
    """ε of a 0-based episode: ``max(eps_final, eps_start * eps_decay**episode)``.

    Written out rather than taken from ``optax.exponential_decay``, whose Python-side checks on
    the decay rate cannot see a traced value, so the decay could not be swept with ``vmap``.
    """
    decayed = params.eps_start * params.eps_decay ** episode.astype(jnp.float32)
    return jnp.maximum(params.eps_final, decayed)


def greedy(q_s: Array, u: Array, random_ties: bool) -> Array:
    """``argmax`` over actions, ties broken uniformly with the uniform ``u`` or by lowest index.

    Written out over the (static, small) last axis: XLA on CPU runs a reduction over four
    values as a separate library call per step, several times slower than these few
    elementwise operations, which fuse with their neighbours.

    Args:
      q_s: (n_actions,) values of one state.
      u: () float32 uniform in [0, 1); picks among tied maxima.
      random_ties: static; False takes the lowest tied index.

    Returns:
      () int32 action.
    """
    top = row_max(q_s)
    best = [q_s[..., i] == top for i in range(q_s.shape[-1])]
    if not random_ties:
        return _first(best)
    count = sum(b.astype(jnp.int32) for b in best)
    k = jnp.floor(u * count).astype(jnp.int32)  # which of the tied actions
    action, rank = jnp.int32(0), jnp.int32(-1)
    for i, b in enumerate(best):
        rank = rank + b.astype(jnp.int32)
        action = jnp.where(b & (rank == k), jnp.int32(i), action)
    return action


def row_max(q_s: Array) -> Array:
    """``max`` over the last (small) axis, written out elementwise."""
    m = q_s[..., 0]
    for i in range(1, q_s.shape[-1]):
        m = jnp.maximum(m, q_s[..., i])
    return m


def _first(flags: list[Array]) -> Array:
    """() int32 index of the first True flag (0 if none), as ``argmax`` of booleans gives."""
    index = jnp.int32(0)
    for i in reversed(range(len(flags))):
        index = jnp.where(flags[i], jnp.int32(i), index)
    return index


def epsilon_greedy(
    q_s: Array, eps: Array, u_explore: Array, u_action: Array, u_tie: Array, random_ties: bool
) -> Array:
    """ε-greedy choice from three uniforms: explore coin, random action, greedy tie-break."""
    random_action = jnp.floor(u_action * N_ACTIONS).astype(jnp.int32)
    return jnp.where(u_explore < eps, random_action, greedy(q_s, u_tie, random_ties))


def q_update(
    q: Array,
    s_tm1: Array,
    a_tm1: Array,
    r_t: Array,
    s_t: Array,
    terminal_t: Array,
    params: AgentParams,
    apply: Array | bool = True,
) -> Array:
    """One tabular update ``Q[s,a] += α (target − Q[s,a])``.

    Args:
      q: (n_states, n_actions) float32 table.
      s_tm1, a_tm1: the state and action of the transition.
      r_t: its reward.
      s_t: the state reached.
      terminal_t: True where the target does not bootstrap.
      params: α and γ.
      apply: where False the table is returned unchanged (steps after an episode ended).

    Returns:
      The updated table.
    """
    return q_update_rows(q, s_tm1, a_tm1, q[s_tm1], r_t, q[s_t], terminal_t, params, apply)


def q_update_rows(
    q: Array,
    s_tm1: Array,
    a_tm1: Array,
    row_tm1: Array,
    r_t: Array,
    row_t: Array,
    terminal_t: Array,
    params: AgentParams,
    apply: Array | bool = True,
) -> Array:
    """:func:`q_update` from the rows ``Q[s_tm1]`` and ``Q[s_t]`` the caller already holds.

    Saves the two gathers of :func:`q_update`; the arithmetic is the same, so the result is too.
    """
    value = q_update_value(a_tm1, row_tm1, r_t, row_t, terminal_t, params, apply)
    return q.at[s_tm1, a_tm1].set(value)


def q_update_value(
    a_tm1: Array,
    row_tm1: Array,
    r_t: Array,
    row_t: Array,
    terminal_t: Array,
    params: AgentParams,
    apply: Array | bool = True,
) -> Array:
    """The value :func:`q_update` writes into ``Q[s_tm1, a_tm1]`` (the old one if not applied)."""
    q_tm1 = pick(row_tm1, a_tm1)
    target = r_t + jnp.where(terminal_t, 0.0, params.gamma * row_max(row_t))
    new = q_tm1 + params.alpha * (target - q_tm1)
    return jnp.where(apply, new, q_tm1)


def pick(row: Array, index: Array) -> Array:
    """``row[index]`` over a small last axis, as a chain of selects instead of a gather."""
    value = row[..., 0]
    for i in range(1, row.shape[-1]):
        value = jnp.where(index == i, row[..., i], value)
    return value
