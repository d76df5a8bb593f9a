"""Episodes and runs: hand-worked episodes, a probe MDP, trained teachers' greedy paths."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import drift_teachers

import mtjax
from mtjax.engine import prng
from mtjax.engine.rollout import draw_noise, episode_goal, init_state

UP, DOWN, LEFT, RIGHT = range(4)
MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))
NO_EXPLORATION = mtjax.agent_params(eps_start=0.0, eps_final=0.0)
episode = jax.jit(mtjax.episode, static_argnums=4)
run = jax.jit(mtjax.run)


def row_params(*, n_episodes=1, agent=NO_EXPLORATION, max_steps=100):
    """1×2 row, fixed start (0,0), goal (0,1): "right" is the only way in, and it is terminal."""
    return mtjax.run_params(
        goals=[(0, 1)],
        height=1,
        width=2,
        max_steps=max_steps,
        random_start=False,
        start=(0, 0),
        agent=agent,
        n_episodes=n_episodes,
    )


def lone_episode(q0, bootstrap_timeout=False):
    agent = mtjax.agent_params(eps_start=0.0, eps_final=0.0, bootstrap_timeout=bootstrap_timeout)
    params = row_params(agent=agent)
    state = init_state(params, 0)._replace(q=jnp.asarray(q0, jnp.float32))
    return episode(jax.random.key(0), state, jnp.int32(0), params, None)


@pytest.mark.parametrize("bootstrap_timeout", [False, True])
def test_a_timed_out_episode_returns_minus_19_9_and_updates_as_by_hand(bootstrap_timeout):
    # ε = 0 and Q[start, up] = 100 make the learner bump the wall at (0,0) for all 100 steps.
    q0 = np.array([[100.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    state, m = lone_episode(q0, bootstrap_timeout)
    assert float(m.ret) == pytest.approx(99 * -0.1 - 10, abs=1e-4)
    assert int(m.length) == 100 and not bool(m.success)
    # 99 ordinary steps: q <- q + 0.1 (-0.1 + 0.9 q - q). The time-out step:
    # q <- q + 0.1 (-10 - q), or with the option q <- q + 0.1 (-10 + 0.9 q - q).
    q = 100.0
    for _ in range(99):
        q = q + 0.1 * (-0.1 + 0.9 * q - q)
    assert q > 0  # so "up" stayed greedy throughout
    q = q + 0.1 * (-10.0 + (0.9 * q if bootstrap_timeout else 0.0) - q)
    assert float(state.q[0, UP]) == pytest.approx(q, rel=1e-5)
    assert np.array_equal(np.asarray(state.q.at[0, UP].set(100.0)), q0)


@pytest.mark.parametrize("bootstrap_timeout", [False, True])
def test_the_goal_never_bootstraps(bootstrap_timeout):
    # "right" from (0,0) reaches the goal (0,1), whose row holds 7s that must not count.
    q0 = np.array([[0.0, 0.0, 0.0, 1.0], [7.0, 7.0, 7.0, 7.0]])
    state, m = lone_episode(q0, bootstrap_timeout)
    assert int(m.length) == 1 and bool(m.success) and float(m.ret) == 10.0
    assert float(state.q[0, RIGHT]) == pytest.approx(1.0 + 0.1 * (10.0 - 1.0))  # 1.9
    assert np.array_equal(np.asarray(state.q.at[0, RIGHT].set(1.0)), q0)


PROBE = row_params(n_episodes=60, agent=mtjax.agent_params())


@functools.cache
def probe_run():
    return run(jax.random.key(1), PROBE, None)


def test_probe_mdp_q_of_the_goal_move_converges_to_r_goal():
    # Every episode ends with exactly one update of Q[start, right] towards the target 10 (no
    # bootstrap at the goal), so after n episodes it is 10 (1 - 0.9^n), whatever else happened.
    state, m = probe_run()
    success = np.asarray(m.success)
    assert np.all(success)
    n = int(np.sum(success))
    assert n == 60
    assert float(state.q[0, RIGHT]) == pytest.approx(10.0 * (1 - 0.9**n), rel=1e-5)
    assert 10.0 - float(state.q[0, RIGHT]) < 10 * 0.9**60 + 1e-5  # 0.018
    assert np.array_equal(np.asarray(state.q[1]), np.zeros(4))  # the goal is never acted from
    # A stay-in-place action has target -0.1 + 0.9 max Q[start] < -0.1 + 0.9 * 10 = 8.9.
    assert np.all(np.asarray(state.q[0, :RIGHT]) < 8.9)
    # Return = r_goal + (length - 1) r_step for every successful episode.
    length = np.asarray(m.length)
    assert np.allclose(np.asarray(m.ret), 10.0 - 0.1 * (length - 1), atol=1e-5)


def test_metrics_dtypes_and_shapes():
    _, m = probe_run()
    assert m.ret.shape == (60,) and m.ret.dtype == jnp.float32
    assert m.success.dtype == jnp.bool_ and m.length.dtype == jnp.int32
    assert m.advised.shape == (60, 0) and m.scores.shape == (60, 0)


def test_drift_goal_schedule():
    params = mtjax.drift_run()
    goals = [tuple(np.asarray(episode_goal(jnp.int32(e), params)).tolist()) for e in range(0, 60)]
    expected = [(0, 0), (0, 9), (9, 0), (9, 9), (5, 5), (0, 0)]
    assert goals == [g for g in expected for _ in range(10)]


def test_run_in_chunks_equals_run_at_once():
    whole_state, whole = probe_run()
    advance = jax.jit(mtjax.run_episodes, static_argnums=(4, 5))
    state = init_state(PROBE, 0)
    parts = []
    for first in (0, 20, 40):
        state, m = advance(jax.random.key(1), state, jnp.int32(first), PROBE, None, 20)
        parts.append(m)
    assert np.array_equal(np.asarray(state.q), np.asarray(whole_state.q))
    for name in ("ret", "success", "length"):
        both = np.concatenate([np.asarray(getattr(p, name)) for p in parts])
        assert np.array_equal(both, np.asarray(getattr(whole, name)))


@pytest.mark.parametrize("per_episode", [False, True])
def test_goal_noise_per_step_or_per_episode(per_episode):
    advice = mtjax.advice_params(sigma=1.0, sigma_per_episode=per_episode)
    params = mtjax.drift_run(advice=advice)
    noise = jax.jit(draw_noise, static_argnums=2)(jax.random.key(4), params, True)
    offsets = np.asarray(noise.goal_offset)
    assert offsets.shape == (100, 2)
    distinct = len({tuple(row) for row in offsets.tolist()})
    assert distinct == (1 if per_episode else 100)
    assert np.all(np.asarray(noise.uniforms) >= 0) and np.all(np.asarray(noise.uniforms) < 1)


def test_an_episodes_uniforms_are_the_words_of_its_uniform_keys_split():
    """Column 2j + w of step t is word w of block 4t + j: ``split(k_uniform, 4·max_steps)``."""
    params, key = mtjax.drift_run(), jax.random.key(4)
    noise = jax.jit(draw_noise, static_argnums=2)(key, params, False)
    k_uniform = jax.random.split(key, 3)[1]
    words = np.asarray(jax.random.key_data(jax.random.split(k_uniform, 4 * 100)))
    bits = words.reshape(100, 8)[:, :7]
    want = ((bits >> np.uint32(9)) | np.uint32(0x3F800000)).view(np.float32) - np.float32(1)
    np.testing.assert_array_equal(np.asarray(noise.uniforms), want)


def test_a_steps_goal_offsets_are_the_words_of_one_block_of_the_goal_key():
    """Step t's (row, col) offsets are both words of block t: ``split(k_goal, max_steps)``."""
    params = mtjax.drift_run(advice=mtjax.advice_params(sigma=1.0))
    key = jax.random.key(4)
    noise = jax.jit(draw_noise, static_argnums=2)(key, params, True)
    words = jax.random.key_data(jax.random.split(jax.random.split(key, 3)[2], 100))
    want = np.asarray(jax.jit(prng.to_normal)(words))
    np.testing.assert_array_equal(np.asarray(noise.goal_offset), want)


# --- trained teachers --------------------------------------------------------------------------


def greedy_path_length(q: np.ndarray, start, goal, max_steps=100):
    """Steps of the lowest-index greedy path from start to goal (None if it never arrives)."""
    cell = start
    for t in range(max_steps):
        d = MOVES[int(np.argmax(q[cell[0] * 10 + cell[1]]))]
        cell = (min(max(cell[0] + d[0], 0), 9), min(max(cell[1] + d[1], 0), 9))
        if cell == goal:
            return t + 1
    return None


def test_trained_teachers_greedy_paths_reach_their_goals():
    # Facts of zero-initialised Q-learning for 1000 episodes with ε <= 0.2 (measured over 24
    # independent training seeds, not guaranteed by theory): the greedy path is a shortest one
    # from 67-99 of the 99 starts per teacher (mean 85-96), reaches the goal from >= 96, and from
    # the four starts (1,1), (1,8), (8,1), (8,8) of the centre teacher it was shortest every time.
    # The bounds below leave a margin below those measurements.
    q = np.asarray(drift_teachers().q)
    assert q.shape == (5, 100, 4)
    goals = [(0, 0), (0, 9), (9, 0), (9, 9), (5, 5)]
    shortest_counts = []
    for i, goal in enumerate(goals):
        shortest = reached = 0
        for s in range(100):
            start = divmod(s, 10)
            if start == goal:
                continue
            steps = greedy_path_length(q[i], start, goal)
            manhattan = abs(start[0] - goal[0]) + abs(start[1] - goal[1])
            if steps is not None:
                reached += 1
                assert steps >= manhattan
                shortest += steps == manhattan
        assert reached >= 94, (goal, reached)
        assert shortest >= 60, (goal, shortest)
        shortest_counts.append(shortest)
    assert np.mean(shortest_counts) >= 75, shortest_counts
    for start in ((1, 1), (1, 8), (8, 1), (8, 8)):
        manhattan = abs(start[0] - 5) + abs(start[1] - 5)
        assert greedy_path_length(q[4], start, (5, 5)) == manhattan
