"""Tabular Q-learning: the ε schedule, greedy and ε-greedy choice, the one-step update."""

from __future__ import annotations

import jax.numpy as jnp

from mtjax.env import N_ACTIONS
from mtjax.types import Array, pytree_dataclass, static_field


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

    Args:
      q_s: (n_actions,) values of one state.
      u: () float32 uniform in [0, 1); picks among tied maxima.
      random_ties: static; False takes the lowest tied index.

    Returns:
      () int32 action.
    """
    if not random_ties:
        return jnp.argmax(q_s).astype(jnp.int32)
    best = q_s == jnp.max(q_s)
    k = jnp.floor(u * jnp.sum(best)).astype(jnp.int32)  # which of the tied actions
    rank = jnp.cumsum(best) - 1
    return jnp.argmax(best & (rank == k)).astype(jnp.int32)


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
    q_tm1 = q[s_tm1, a_tm1]
    target = r_t + jnp.where(terminal_t, 0.0, params.gamma * jnp.max(q[s_t]))
    new = q_tm1 + params.alpha * (target - q_tm1)
    return q.at[s_tm1, a_tm1].set(jnp.where(apply, new, q_tm1))
