"""The fast engine computes exactly what the plain episode-by-episode scan of SPEC.md computes.

The reference below is the engine as first written: every episode a ``lax.scan`` over
``max_steps`` masked steps, its random numbers drawn up front by ``draw_noise``, built from the
public kernels. The engine (one flat step loop per run, batched loops of groups of runs, tables,
fences, a carried Q row) must give bit-identical metrics and Q-tables, whatever the grouping,
stretch or chunk length.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mtjax
from mtjax.core import env as gw
from mtjax.core.selection import credit, select
from mtjax.core.types import replace
from mtjax.engine.execute import experiment_keys, run_block
from mtjax.engine.grid import product, run_keys, stack
from mtjax.engine.rollout import (
    CONSULT,
    EXPLORE,
    OWN_TIE,
    RANDOM_ACTION,
    RIGHT,
    SELECT_TIE,
    TEACHER_TIE,
    EpisodeMetrics,
    RunState,
    draw_noise,
    episode_goal,
    init_state,
)
from mtjax.engine.training import train_shared


def reference_episode(key, state: RunState, ep, params, teachers):
    """One episode as ``max_steps`` masked steps over its bulk-drawn noise."""
    agent, env = params.agent, replace(params.env, goal=episode_goal(ep, params))
    noise = draw_noise(key, params, teachers is not None and params.selection.rule == "goal")
    eps = mtjax.epsilon(ep, agent)
    n_teachers = state.scores.total.shape[0]

    def step(c, xs):
        u, z = xs
        pos, t, q, scores, done, ret, advised = c
        active = ~done
        q_s = q[pos]
        action = mtjax.epsilon_greedy(
            q_s, eps, u[EXPLORE], u[RANDOM_ACTION], u[OWN_TIE], agent.random_ties
        )
        idx, consulted = jnp.int32(0), jnp.bool_(False)
        if teachers is not None:
            seen = mtjax.perceived_goal(env.goal, params.advice.sigma, z)
            idx = select(params.selection, scores, seen, teachers.goal, u[SELECT_TIE])
            advice = mtjax.advise(
                teachers.q[idx, pos],
                u[RIGHT],
                u[TEACHER_TIE],
                params.advice.omega,
                agent.random_ties,
            )
            consulted = u[CONSULT] < params.advice.rho
            action = jnp.where(consulted, advice, action)
        nxt, reward, term, trunc = gw.step(gw.EnvState(pos, t), action, env)
        no_boot = term | (trunc & ~agent.bootstrap_timeout)
        q = mtjax.q_update(q, pos, action, reward, nxt.pos, no_boot, agent, active)
        if teachers is not None:
            profile = jax.tree.map(lambda leaf: leaf[idx], teachers.reward)
            r_teacher = gw.transition_reward(term, trunc, profile)
            credited = active & (consulted | params.selection.credit_selected)
            scores = credit(scores, idx, r_teacher, credited)
            hit = (jnp.arange(n_teachers) == idx) & consulted & active
            advised = advised + hit.astype(jnp.int32)
        pos, t = jnp.where(active, nxt.pos, pos), jnp.where(active, nxt.t, t)
        ret = ret + jnp.where(active, reward, 0.0)
        return (pos, t, q, scores, done | term | trunc, ret, advised), None

    start = gw.reset(noise.start, env)
    zero_advised = jnp.zeros((n_teachers,), jnp.int32)
    init = (
        start.pos,
        start.t,
        state.q,
        state.scores,
        jnp.bool_(False),
        jnp.float32(0),
        zero_advised,
    )
    (pos, t, q, scores, _, ret, advised), _ = jax.lax.scan(
        step, init, (noise.uniforms, noise.goal_offset)
    )
    success = pos == gw.cell_index(env.goal, env.width)
    return RunState(q, scores), EpisodeMetrics(ret, success, t, advised, scores.total)


@functools.partial(jax.jit, static_argnums=(3,))
def reference_runs(keys, params, teachers, n_teachers):
    """Every run of a stack, episode after episode, from a zero table."""

    def one(key, p):
        def body(s, ep):
            return reference_episode(jax.random.fold_in(key, ep), s, ep, p, teachers)

        episodes = jnp.arange(p.n_episodes, dtype=jnp.int32)
        return jax.lax.scan(body, init_state(p, n_teachers), episodes)

    return jax.vmap(one)(keys, params)


SP = mtjax.selection_params
CASES = {
    "drift": (mtjax.drift_run(n_episodes=14), {"rho": [0.3, 1.0], "omega": [0.2, 0.9]}, "drift"),
    "bias": (mtjax.bias_run(n_episodes=14), {"rho": [0.3, 1.0], "omega": [0.2, 0.9]}, "bias"),
    "baseline": (mtjax.drift_run(n_episodes=14, advice=mtjax.advice_params(rho=0.0)), {}, None),
    "sigma": (mtjax.drift_run(n_episodes=10), {"sigma": [0.0, 1.5]}, "drift"),
    "credit_selected_random_ties": (
        mtjax.bias_run(
            n_episodes=10, selection=SP("cumulative", random_ties=True, credit_selected=True)
        ),
        {"rho": [0.5]},
        "bias",
    ),
    "lowest_ties_bootstrap_timeout_fixed_start": (
        mtjax.drift_run(
            n_episodes=10,
            max_steps=30,
            agent=mtjax.agent_params(random_ties=False, bootstrap_timeout=True),
        ),
        {"rho": [0.5]},
        "drift",
    ),
}


@functools.cache
def case(name: str):
    base, axes, kind = CASES[name]
    params, seed_index = stack(base, product(axes), 3)
    runs_root, teachers_root = experiment_keys(3)
    keys = run_keys(runs_root, params, seed_index)
    teachers = None
    if kind is not None:
        profiles = mtjax.drift_specialists() if kind == "drift" else mtjax.bias_profiles()
        teachers = train_shared(teachers_root, profiles, base, 60)
    n_teachers = 0 if teachers is None else teachers.q.shape[0]
    state, metrics = reference_runs(keys, params, teachers, n_teachers)
    return keys, params, teachers, jax.device_get((state, metrics))


def assert_same(got, want):
    got_leaves = jax.tree_util.tree_leaves_with_path(got)
    want_leaves = jax.tree.leaves(want)
    assert len(got_leaves) == len(want_leaves) > 0
    for (path, a), b in zip(got_leaves, want_leaves, strict=True):
        where = jax.tree_util.keystr(path)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=where)


@pytest.mark.parametrize("name", sorted(CASES))
def test_batched_engine_equals_the_reference_scan(name):
    keys, params, teachers, want = case(name)
    assert_same(run_block(keys, params, teachers), want)


@pytest.mark.parametrize("name", ["bias"])
def test_one_run_alone_equals_the_reference_scan(name):
    keys, params, teachers, want = case(name)
    run = jax.jit(mtjax.run)
    p0 = jax.tree.map(lambda x: x[0], params)
    got = run(keys[0], p0, teachers)
    assert_same(got, jax.tree.map(lambda x: x[0], want))


@pytest.mark.parametrize(("group", "stretch", "chunk"), [(1, 100, None), (5, 4, 5)])
def test_grouping_stretches_and_chunks_change_nothing(group, stretch, chunk):
    keys, params, teachers, want = case("bias")
    got = run_block(keys, params, teachers, group=group, chunk=chunk, stretch=stretch)
    assert_same(got, want)
