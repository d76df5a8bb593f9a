"""GridWorld kernel facts worked out by hand: moves, walls, rewards, termination, starts."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import assert_share

import mtjax
from mtjax.core.env import EnvParams, EnvState

UP, DOWN, LEFT, RIGHT = range(4)


def make_env(goal=(5, 5), *, height=10, width=10, max_steps=100, random_start=True, start=(0, 0)):
    return EnvParams(
        goal=jnp.asarray(goal, jnp.int32),
        start=jnp.asarray(start, jnp.int32),
        reward=mtjax.reward_profile(10.0, -0.1, -10.0),
        height=height,
        width=width,
        max_steps=max_steps,
        random_start=random_start,
    )


def at(cell, t=0, width=10):
    return EnvState(pos=jnp.int32(cell[0] * width + cell[1]), t=jnp.int32(t))


@pytest.mark.parametrize(
    ("cell", "action"),
    [
        ((0, 0), UP),
        ((0, 0), LEFT),
        ((0, 9), UP),
        ((0, 9), RIGHT),
        ((9, 0), DOWN),
        ((9, 0), LEFT),
        ((9, 9), DOWN),
        ((9, 9), RIGHT),
    ],
)
def test_move_into_a_wall_leaves_the_state(cell, action):
    state, reward, terminated, truncated = mtjax.step(at(cell, t=3), jnp.int32(action), make_env())
    assert int(state.pos) == cell[0] * 10 + cell[1]
    assert int(state.t) == 4
    assert float(reward) == pytest.approx(-0.1)
    assert not bool(terminated) and not bool(truncated)


@pytest.mark.parametrize(
    ("action", "cell"), [(UP, (3, 4)), (DOWN, (5, 4)), (LEFT, (4, 3)), (RIGHT, (4, 5))]
)
def test_interior_moves(action, cell):
    state, reward, terminated, truncated = mtjax.step(at((4, 4)), jnp.int32(action), make_env())
    assert int(state.pos) == cell[0] * 10 + cell[1]
    assert float(reward) == pytest.approx(-0.1)
    assert not bool(terminated) and not bool(truncated)


def test_state_index_is_row_times_width_plus_col_on_a_non_square_grid():
    env = make_env(goal=(0, 0), height=3, width=5)
    s = at((2, 4), width=5)  # bottom-right corner: index 2*5 + 4 = 14
    assert [int(mtjax.step(s, jnp.int32(a), env)[0].pos) for a in range(4)] == [9, 14, 13, 14]
    s = at((1, 0), width=5)  # index 5
    assert [int(mtjax.step(s, jnp.int32(a), env)[0].pos) for a in range(4)] == [0, 10, 5, 6]


@pytest.mark.parametrize("t", [0, 5, 99])
def test_reaching_the_goal_terminates_with_r_goal(t):
    # t = 99 is the last step (t + 1 == max_steps): reaching the goal there is a success.
    state, reward, terminated, truncated = mtjax.step(
        at((0, 8), t=t), jnp.int32(RIGHT), make_env(goal=(0, 9))
    )
    assert int(state.pos) == 9 and int(state.t) == t + 1
    assert float(reward) == 10.0
    assert bool(terminated) and not bool(truncated)


def test_goal_reached_by_a_wall_bump_in_place_counts():
    # Standing on the goal and bumping the wall lands on the goal again.
    _, reward, terminated, _ = mtjax.step(at((0, 0)), jnp.int32(UP), make_env(goal=(0, 0)))
    assert bool(terminated) and float(reward) == 10.0


def test_timeout_on_the_last_step_truncates_with_r_timeout():
    env = make_env(goal=(9, 9))
    # EnvState.t counts the steps taken, so the step from t = 98 is step 98 (t + 1 = 99).
    _, reward, terminated, truncated = mtjax.step(at((0, 0), t=98), jnp.int32(UP), env)
    assert float(reward) == np.float32(-0.1)
    assert not bool(terminated) and not bool(truncated)
    state, reward, terminated, truncated = mtjax.step(at((0, 0), t=99), jnp.int32(UP), env)
    assert int(state.t) == 100
    assert float(reward) == -10.0
    assert bool(truncated) and not bool(terminated)


def test_rewards_follow_the_profile():
    env = EnvParams(
        goal=jnp.asarray((0, 1), jnp.int32),
        start=jnp.asarray((0, 0), jnp.int32),
        reward=mtjax.reward_profile(5.0, -0.05, -7.0),
        max_steps=3,
    )
    assert float(mtjax.step(at((5, 5), t=0), jnp.int32(UP), env)[1]) == np.float32(-0.05)
    assert float(mtjax.step(at((5, 5), t=1), jnp.int32(UP), env)[1]) == np.float32(-0.05)
    assert float(mtjax.step(at((5, 5), t=2), jnp.int32(UP), env)[1]) == -7.0
    assert float(mtjax.step(at((0, 0), t=2), jnp.int32(RIGHT), env)[1]) == 5.0


def test_timed_out_episode_returns_minus_19_9():
    env = make_env(goal=(9, 9))

    def body(state, _):
        state, reward, terminated, truncated = mtjax.step(state, jnp.int32(UP), env)
        return state, (reward, terminated, truncated)

    state, (rewards, terminated, truncated) = jax.lax.scan(
        body, mtjax.EnvState(pos=jnp.int32(0), t=jnp.int32(0)), None, length=100
    )
    rewards = np.asarray(rewards)
    assert np.all(rewards[:99] == np.float32(-0.1)) and rewards[99] == -10.0
    assert not np.any(terminated)
    assert np.flatnonzero(truncated).tolist() == [99]  # only step t = 99, where t + 1 == 100
    assert float(np.sum(rewards, dtype=np.float64)) == pytest.approx(99 * -0.1 - 10, abs=1e-5)
    assert pytest.approx(-19.9) == 99 * -0.1 - 10


def test_random_starts_avoid_the_goal_and_cover_every_other_cell():
    goal = (3, 7)
    env = make_env(goal=goal)
    n = 99 * 400
    u = jax.random.uniform(jax.random.key(0), (n,))
    pos = np.asarray(jax.vmap(lambda x: mtjax.reset(x, env).pos)(u))
    counts = np.bincount(pos, minlength=100)
    assert counts.shape == (100,)
    assert counts[37] == 0
    for s in range(100):
        if s != 37:
            assert_share(int(counts[s]), n, 1 / 99)
    assert np.all(np.asarray(jax.vmap(lambda x: mtjax.reset(x, env).t)(u[:10])) == 0)


@pytest.mark.parametrize(("goal", "u", "expected"), [((0, 0), 0.0, 1), ((9, 9), 0.0, 0)])
def test_random_start_at_the_low_end_of_the_uniform(goal, u, expected):
    assert int(mtjax.reset(jnp.float32(u), make_env(goal=goal)).pos) == expected


@pytest.mark.parametrize(("goal", "expected"), [((0, 0), 99), ((9, 9), 98)])
def test_random_start_at_the_high_end_of_the_uniform(goal, expected):
    u = np.nextafter(np.float32(1.0), np.float32(0.0))  # the largest float32 below 1
    assert int(mtjax.reset(jnp.float32(u), make_env(goal=goal)).pos) == expected


def test_fixed_start_ignores_the_uniform():
    env = make_env(goal=(9, 9), random_start=False, start=(2, 3))
    for u in (0.0, 0.37, 0.99):
        state = mtjax.reset(jnp.float32(u), env)
        assert int(state.pos) == 23 and int(state.t) == 0


def test_the_suite_runs_with_the_key_reuse_checker_on():
    # conftest.py turns jax_debug_key_reuse on, so a kernel that used a key twice would fail.
    key = jax.random.key(0)
    jax.random.uniform(key)
    with pytest.raises(jax.errors.KeyReuseError):
        jax.random.uniform(key)
