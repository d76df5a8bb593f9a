"""One run: a student (or a lone Q-learner) over its episodes, as nested ``lax.scan``s.

``run_episodes`` advances one run by a fixed number of episodes from any episode index, so a
sweep can run in chunks and resume; the random numbers of episode ``e`` come from
``fold_in(run_key, e)`` alone, so chunking never changes a result.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp

from mtjax import env as gw
from mtjax import prng
from mtjax.advice import AdviceParams, advise, perceived_goal
from mtjax.qlearning import AgentParams, epsilon, epsilon_greedy, q_update
from mtjax.selection import Scores, SelectionParams, credit, init_scores, select
from mtjax.types import Array, PRNGKey, pytree_dataclass, replace, static_field

if TYPE_CHECKING:
    from mtjax.teachers import Teachers

# Columns of an episode's (max_steps, N_UNIFORMS) block of uniforms.
EXPLORE, RANDOM_ACTION, OWN_TIE, CONSULT, RIGHT, TEACHER_TIE, SELECT_TIE = range(7)
N_UNIFORMS = 7


@pytree_dataclass
class RunParams:
    """Everything that defines one run but its key and its teachers."""

    env: gw.EnvParams  # its goal is replaced each episode by the drift schedule
    agent: AgentParams
    advice: AdviceParams
    selection: SelectionParams
    goals: Array  # (n_goals, 2) int32 drift sequence; episode e has goals[(e // τ) % n_goals]
    drift_interval: Array  # () int32 τ
    n_episodes: int = static_field(1000)


class RunState(NamedTuple):
    q: Array  # (n_states, n_actions) float32 the learner's table
    scores: Scores  # (n_teachers,) running credit of each teacher


class EpisodeMetrics(NamedTuple):
    ret: Array  # () float32 sum of the learner's rewards
    success: Array  # () bool the goal was reached
    length: Array  # () int32 steps taken
    advised: Array  # (n_teachers,) int32 advised steps per teacher
    scores: Array  # (n_teachers,) float32 each teacher's C_i when the episode ended


class EpisodeNoise(NamedTuple):
    start: Array  # () float32 uniform: the start cell
    uniforms: Array  # (max_steps, N_UNIFORMS) float32
    goal_offset: Array  # (max_steps, 2) float32 standard normal perceived-goal offsets


class _StepCarry(NamedTuple):
    env: gw.EnvState
    q: Array  # (n_states, n_actions) float32
    scores: Scores
    done: Array  # () bool
    ret: Array  # () float32
    advised: Array  # (n_teachers,) int32


def init_state(params: RunParams, n_teachers: int) -> RunState:
    """Zero Q-table and zero teacher scores."""
    q = jnp.zeros((params.env.n_states, gw.N_ACTIONS), jnp.float32)
    return RunState(q=q, scores=init_scores(n_teachers))


def episode_goal(episode: Array, params: RunParams) -> Array:
    """(2,) int32 goal of a 0-based episode under drift every τ episodes."""
    phase = (episode // params.drift_interval) % params.goals.shape[0]
    return params.goals[phase]


def draw_noise(key: PRNGKey, params: RunParams, goal_noise: bool) -> EpisodeNoise:
    """Draws all of an episode's random numbers in three bulk calls."""
    if not prng.supported(key):
        return _draw_noise_generic(key, params, goal_noise)
    raw = prng.words(key)
    k_start, k_uniform, k_goal = (prng.split_one(raw, i) for i in range(3))
    steps = params.env.max_steps
    counters = jnp.arange(steps * N_UNIFORMS, dtype=jnp.uint32).reshape(steps, N_UNIFORMS)
    uniforms = prng.uniform(k_uniform, counters)
    if not goal_noise:
        offset = jnp.zeros((steps, 2), jnp.float32)
    elif params.advice.sigma_per_episode:
        offset = jnp.broadcast_to(prng.normal(k_goal, jnp.arange(2, dtype=jnp.uint32)), (steps, 2))
    else:
        offset = prng.normal(k_goal, jnp.arange(steps * 2, dtype=jnp.uint32).reshape(steps, 2))
    return EpisodeNoise(prng.uniform(k_start, jnp.uint32(0)), uniforms, offset)


def _draw_noise_generic(key: PRNGKey, params: RunParams, goal_noise: bool) -> EpisodeNoise:
    """:func:`draw_noise` through ``jax.random``, for keys :mod:`mtjax.prng` cannot compute."""
    k_start, k_uniform, k_goal = jax.random.split(key, 3)
    steps = params.env.max_steps
    uniforms = jax.random.uniform(k_uniform, (steps, N_UNIFORMS))
    if not goal_noise:
        offset = jnp.zeros((steps, 2), jnp.float32)
    elif params.advice.sigma_per_episode:
        offset = jnp.broadcast_to(jax.random.normal(k_goal, (2,)), (steps, 2))
    else:
        offset = jax.random.normal(k_goal, (steps, 2))
    return EpisodeNoise(jax.random.uniform(k_start), uniforms, offset)


def _choose(params: RunParams, teachers: Teachers | None, c: _StepCarry, eps, env, u, z):
    """The action of one step and the selected teacher (or -1) and whether it advised."""
    agent = params.agent
    q_s = c.q[c.env.pos]
    own = epsilon_greedy(q_s, eps, u[EXPLORE], u[RANDOM_ACTION], u[OWN_TIE], agent.random_ties)
    if teachers is None:
        return own, jnp.int32(-1), jnp.bool_(False)
    goal_seen = perceived_goal(env.goal, params.advice.sigma, z)
    idx = select(params.selection, c.scores, goal_seen, teachers.goal, u[SELECT_TIE])
    advice = advise(
        teachers.q[idx, c.env.pos],
        u[RIGHT],
        u[TEACHER_TIE],
        params.advice.omega,
        agent.random_ties,
    )
    consulted = u[CONSULT] < params.advice.rho
    return jnp.where(consulted, advice, own), idx, consulted


def _step(params: RunParams, teachers: Teachers | None, eps, env, c: _StepCarry, xs):
    u, z = xs
    active = ~c.done
    action, idx, consulted = _choose(params, teachers, c, eps, env, u, z)
    nxt, reward, terminated, truncated = gw.step(c.env, action, env)
    no_bootstrap = terminated | (truncated & ~params.agent.bootstrap_timeout)
    q = q_update(c.q, c.env.pos, action, reward, nxt.pos, no_bootstrap, params.agent, active)
    scores, advised = c.scores, c.advised
    if teachers is not None:
        profile = jax.tree.map(lambda leaf: leaf[idx], teachers.reward)
        r_teacher = gw.transition_reward(terminated, truncated, profile)
        credited = active & (consulted | params.selection.credit_selected)
        scores = credit(scores, idx, r_teacher, credited)
        hit = (jnp.arange(advised.shape[0]) == idx) & consulted & active
        advised = advised + hit.astype(jnp.int32)
    carry = _StepCarry(
        env=jax.tree.map(lambda n, o: jnp.where(active, n, o), nxt, c.env),
        q=q,
        scores=scores,
        done=c.done | terminated | truncated,
        ret=c.ret + jnp.where(active, reward, 0.0),
        advised=advised,
    )
    return carry, None


def episode(
    key: PRNGKey, state: RunState, ep: Array, params: RunParams, teachers: Teachers | None
) -> tuple[RunState, EpisodeMetrics]:
    """Plays and learns from one episode.

    Args:
      key: this episode's key.
      state: the learner's table and the teachers' scores before the episode.
      ep: () int32 0-based episode index (sets ε and the drift goal).
      params: the run.
      teachers: the advisers, or None for Q-learning alone.

    Returns:
      The state after the episode and its metrics.
    """
    env = replace(params.env, goal=episode_goal(ep, params))
    goal_noise = teachers is not None and params.selection.rule == "goal"
    noise = draw_noise(key, params, goal_noise)
    n_teachers = state.scores.total.shape[0]
    carry = _StepCarry(
        env=gw.reset(noise.start, env),
        q=state.q,
        scores=state.scores,
        done=jnp.bool_(False),
        ret=jnp.float32(0.0),
        advised=jnp.zeros((n_teachers,), jnp.int32),
    )
    eps = epsilon(ep, params.agent)
    step = lambda c, xs: _step(params, teachers, eps, env, c, xs)  # noqa: E731
    carry, _ = jax.lax.scan(step, carry, (noise.uniforms, noise.goal_offset))
    metrics = EpisodeMetrics(
        ret=carry.ret,
        success=carry.env.pos == gw.cell_index(env.goal, env.width),
        length=carry.env.t,
        advised=carry.advised,
        scores=carry.scores.total,
    )
    return RunState(q=carry.q, scores=carry.scores), metrics


def run_episodes(
    key: PRNGKey,
    state: RunState,
    first: Array,
    params: RunParams,
    teachers: Teachers | None,
    n: int,
) -> tuple[RunState, EpisodeMetrics]:
    """Advances a run by ``n`` (static) episodes starting at episode index ``first``.

    Returns:
      The state after them and their metrics, each with a leading (n,) axis.
    """

    def body(s, ep):
        return episode(jax.random.fold_in(key, ep), s, ep, params, teachers)

    return jax.lax.scan(body, state, first + jnp.arange(n, dtype=jnp.int32))


def run(
    key: PRNGKey, params: RunParams, teachers: Teachers | None
) -> tuple[RunState, EpisodeMetrics]:
    """A whole run of ``params.n_episodes`` episodes from a zero Q-table.

    Args:
      key: the run's key (see ``mtjax.grid.run_key``).
      params: the run.
      teachers: the advisers, or None for Q-learning alone.

    Returns:
      The final state and per-episode metrics with a leading (n_episodes,) axis.
    """
    n_teachers = 0 if teachers is None else teachers.q.shape[0]
    state = init_state(params, n_teachers)
    return run_episodes(key, state, jnp.int32(0), params, teachers, params.n_episodes)
