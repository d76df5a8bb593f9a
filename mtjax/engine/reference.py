"""The readable rollout: each episode a ``lax.scan`` over ``max_steps`` masked steps.

This is the semantics of SPEC.md written plainly over the public kernels (``gw.step``,
``epsilon_greedy``, the run's selection, advice and credit rules, ``q_update``), with every
random number of an episode drawn up front by :func:`mtjax.engine.rollout.draw_noise`. It pays
for ``max_steps`` steps of every episode, so it is slow; the engine (:mod:`mtjax.engine.rollout`)
must compute exactly what it computes, bit for bit, and the tests hold it to that.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mtjax.core import env as gw
from mtjax.core.advice import AdviceInputs, perceived_goal
from mtjax.core.credit import CreditInputs, Scores, credit
from mtjax.core.qlearning import epsilon, epsilon_greedy, q_update
from mtjax.core.selection import select
from mtjax.core.teachers import Teachers
from mtjax.core.types import Array, PRNGKey, replace
from mtjax.engine.metrics import COUNTERS, StepFacts
from mtjax.engine.rollout import (
    CONSULT,
    EXPLORE,
    OWN_TIE,
    RANDOM_ACTION,
    STEP_BLOCKS,
    EpisodeMetrics,
    RunParams,
    RunState,
    UniformPlan,
    draw_noise,
    episode_goal,
    goal_noise_needed,
    init_state,
    uniform_plan,
)


class Walk(NamedTuple):
    """The carry of one episode's masked scan."""

    pos: Array  # () int32 state index
    t: Array  # () int32 steps taken
    q: Array  # (n_states, n_actions) float32 the learner's table
    scores: Scores  # (n_teachers,) each teacher's running credit
    done: Array  # () bool the episode has ended; later steps change nothing
    ret: Array  # () float32 return so far
    advised: Array  # (n_teachers,) int32 advised steps per teacher
    counts: Array  # (len(COUNTERS),) int32 the counters so far


def _rule_uniforms(
    noise_row: Array, extra_row: Array, plan: UniformPlan, positions, steps: int
) -> Array:
    """The uniforms at ``positions`` of the step's plan, from the bulk-drawn block and extras."""
    values = []
    for k in positions:
        offset, word = plan.offset[k], plan.word[k]
        if offset < STEP_BLOCKS:  # a column of the block
            values.append(noise_row[2 * offset + word])
        else:  # after the block: extra uniform j of this step
            values.append(extra_row[2 * (offset - steps * STEP_BLOCKS) + word])
    return jnp.stack(values) if values else jnp.zeros((0,), jnp.float32)


def reference_episode(
    key: PRNGKey, state: RunState, ep: Array, params: RunParams, teachers: Teachers | None
) -> tuple[RunState, EpisodeMetrics]:
    """One episode as ``max_steps`` masked steps over its bulk-drawn noise.

    Args:
      key: the episode's key (``fold_in(run_key, ep)``).
      state: the learner's table and the teachers' scores before the episode.
      ep: () int32 0-based episode index.
      params: the run.
      teachers: the advisers, or None.

    Returns:
      The state after the episode and its metrics, as :func:`mtjax.engine.rollout.episode`.
    """
    agent, env = params.agent, replace(params.env, goal=episode_goal(ep, params))
    sel, adv = params.selection, params.advice
    noise = draw_noise(key, params, goal_noise_needed(params, teachers))
    eps = epsilon(ep, agent)
    plan = uniform_plan(params, True)

    def step(c: Walk, xs) -> tuple[Walk, None]:
        u, z, extra = xs
        active = ~c.done
        q_s = c.q[c.pos]
        action = epsilon_greedy(
            q_s, eps, u[EXPLORE], u[RANDOM_ACTION], u[OWN_TIE], agent.random_ties
        )
        scores, advised, counts = c.scores, c.advised, c.counts
        if teachers is not None:
            seen = perceived_goal(env.goal, adv.sigma, z)
            u_sel = _rule_uniforms(u, extra, plan, plan.selection, env.max_steps)
            idx = select(sel, c.scores, seen, teachers.goal, u_sel)
            row = teachers.q[idx, c.pos]
            inputs = AdviceInputs(adv.rule.prepare(row), q_s, action)
            u_adv = _rule_uniforms(u, extra, plan, plan.advice, env.max_steps)
            advice = adv.rule.advise(adv, inputs, u_adv, agent.random_ties)
            funded = jnp.sum(c.scores.advised) < adv.budget
            consulted = advice.offered & (u[CONSULT] < adv.rho) & funded
            asked = (advice.offered if advice.asked is None else advice.asked) & funded
            action = jnp.where(consulted, advice.action, action)
        nxt, reward, term, trunc = gw.step(gw.EnvState(c.pos, c.t), action, env)
        no_boot = term | (trunc & ~agent.bootstrap_timeout)
        q = q_update(c.q, c.pos, action, reward, nxt.pos, no_boot, agent, active)
        if teachers is not None:
            profile = jax.tree.map(lambda leaf: leaf[idx], teachers.reward)
            r_teacher = gw.transition_reward(term, trunc, profile)
            amount, booked = sel.credit.amount(CreditInputs(r_teacher, reward, consulted))
            scores = credit(scores, idx, amount, active & booked, active & consulted)
            hit = (jnp.arange(advised.shape[0]) == idx) & consulted & active
            advised = advised + hit.astype(jnp.int32)
            facts = StepFacts(advised=consulted, offered=asked, wrong=advice.wrong)
            steps = jnp.stack([counter.count(facts) & active for counter in COUNTERS])
            counts = counts + steps.astype(jnp.int32)
        carry = Walk(
            pos=jnp.where(active, nxt.pos, c.pos),
            t=jnp.where(active, nxt.t, c.t),
            q=q,
            scores=scores,
            done=c.done | term | trunc,
            ret=c.ret + jnp.where(active, reward, 0.0),
            advised=advised,
            counts=counts,
        )
        return carry, None

    start = gw.reset(noise.start, env)
    n_teachers = state.scores.total.shape[0]
    init = Walk(
        pos=start.pos,
        t=start.t,
        q=state.q,
        scores=state.scores,
        done=jnp.bool_(False),
        ret=jnp.float32(0),
        advised=jnp.zeros((n_teachers,), jnp.int32),
        counts=jnp.zeros((len(COUNTERS),), jnp.int32),
    )
    xs = (noise.uniforms, noise.goal_offset, noise.extra)
    w, _ = jax.lax.scan(step, init, xs)
    success = w.pos == gw.cell_index(env.goal, env.width)
    metrics = EpisodeMetrics(w.ret, success, w.t, w.advised, w.scores.total, w.counts)
    return RunState(w.q, w.scores), metrics


def reference_run(
    key: PRNGKey, params: RunParams, teachers: Teachers | None
) -> tuple[RunState, EpisodeMetrics]:
    """A whole run, episode after episode from a zero table (as :func:`mtjax.run`)."""
    n_teachers = 0 if teachers is None else teachers.q.shape[0]

    def body(state, ep):
        return reference_episode(jax.random.fold_in(key, ep), state, ep, params, teachers)

    episodes = jnp.arange(params.n_episodes, dtype=jnp.int32)
    return jax.lax.scan(body, init_state(params, n_teachers), episodes)
