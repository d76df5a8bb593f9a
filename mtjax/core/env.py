"""The GridWorld: params, state, ``reset`` and ``step`` for one agent, unbatched.

Cells are ``(row, col)`` with row 0 at the top; the state index is ``row * width + col``.
Actions: 0 up, 1 down, 2 left, 3 right. A move off the grid leaves the agent where it is.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import lax

from mtjax.core.types import Array, pytree_dataclass, static_field

N_ACTIONS = 4
MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))  # (d_row, d_col) per action


@pytree_dataclass
class RewardProfile:
    """Rewards of a transition: reaching the goal, an ordinary step, the time-out step."""

    goal: Array  # () float32
    step: Array  # () float32
    timeout: Array  # () float32


def reward_profile(goal: float, step: float, timeout: float) -> RewardProfile:
    """Builds a :class:`RewardProfile` of float32 scalars."""
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return RewardProfile(goal=f(goal), step=f(step), timeout=f(timeout))


STANDARD_PROFILE = (10.0, -0.1, -10.0)


@pytree_dataclass
class EnvParams:
    """GridWorld params. ``goal``, ``start`` and ``random_start`` are leaves; the layout is
    static. A start rule that is a leaf lets one program serve random and fixed starts (one
    teacher-training program for every teacher set: a compile less in a study with both)."""

    goal: Array  # (2,) int32 (row, col)
    start: Array  # (2,) int32 (row, col); used only when ``random_start`` is False
    reward: RewardProfile
    height: int = static_field(10)
    width: int = static_field(10)
    max_steps: int = static_field(100)
    random_start: Array | bool = True  # () bool

    @property
    def n_states(self) -> int:
        return self.height * self.width


class EnvState(NamedTuple):
    pos: Array  # () int32 state index
    t: Array  # () int32 steps taken in this episode


def cell_index(cell: Array, width: int) -> Array:
    """State index of a ``(row, col)`` cell."""
    return cell[..., 0] * width + cell[..., 1]


def reset(u: Array, params: EnvParams) -> EnvState:
    """Starts an episode.

    The start is uniform over every cell but the goal, or ``params.start`` when the start is
    fixed. All of an episode's random numbers are drawn in one bulk call, so ``reset`` takes a
    uniform draw rather than a key.

    Args:
      u: () float32 uniform in [0, 1).
      params: the environment.

    Returns:
      The state at step 0.
    """
    goal = cell_index(params.goal, params.width)
    k = jnp.floor(u * (params.n_states - 1)).astype(jnp.int32)
    drawn = jnp.where(k >= goal, k + 1, k)  # skip the goal cell
    fixed = cell_index(params.start, params.width).astype(jnp.int32)
    pos = jnp.where(params.random_start, drawn, fixed)
    return EnvState(pos=pos, t=jnp.int32(0))


def move(pos: Array, action: Array, params: EnvParams) -> Array:
    """The cell reached from ``pos`` by ``action``; walls keep the agent in place.

    Elementwise selects rather than a lookup in :data:`MOVES`, and truncating division of the
    non-negative ``pos``: both keep a vmapped step free of gathers and sign fix-ups.
    """
    d_row = jnp.where(action == 0, -1, jnp.where(action == 1, 1, 0))
    d_col = jnp.where(action == 2, -1, jnp.where(action == 3, 1, 0))
    row = jnp.clip(lax.div(pos, params.width) + d_row, 0, params.height - 1)
    col = jnp.clip(lax.rem(pos, params.width) + d_col, 0, params.width - 1)
    return row * params.width + col


def transition_reward(terminated: Array, truncated: Array, profile: RewardProfile) -> Array:
    """Reward of a transition under ``profile``: goal, else time-out, else an ordinary step."""
    return jnp.where(terminated, profile.goal, jnp.where(truncated, profile.timeout, profile.step))


def step(state: EnvState, action: Array, params: EnvParams) -> tuple[EnvState, Array, Array, Array]:
    """Takes one step. Transitions are deterministic, so no key is needed.

    Args:
      state: the current state.
      action: () int32 in [0, 4).
      params: the environment.

    Returns:
      ``(next_state, reward, terminated, truncated)``: terminated means the goal was reached;
      truncated means step ``max_steps`` ended the episode without reaching it.
    """
    pos = move(state.pos, action, params)
    t = state.t + 1
    terminated = pos == cell_index(params.goal, params.width)
    truncated = jnp.logical_and(~terminated, t >= params.max_steps)
    reward = transition_reward(terminated, truncated, params.reward)
    return EnvState(pos=pos, t=t), reward, terminated, truncated
