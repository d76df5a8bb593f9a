"""Q-learning kernels: one update by hand, the ε schedule, greedy tie-breaking frequencies."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import assert_share

import mtjax

AGENT = mtjax.agent_params()
N_DRAWS = 40_000


def uniforms(seed: int, n: int = N_DRAWS) -> jax.Array:
    return jax.random.uniform(jax.random.key(seed), (n,))


def greedy_draws(q_s, seed: int, random_ties: bool = True) -> np.ndarray:
    q_s = jnp.asarray(q_s, jnp.float32)
    picks = jax.vmap(lambda u: mtjax.greedy(q_s, u, random_ties))(uniforms(seed))
    return np.asarray(picks)


def test_q_update_bootstraps_from_the_next_state():
    q = jnp.zeros((4, 4)).at[2].set(jnp.array([1.0, 2.0, 0.0, 0.0]))
    new = mtjax.q_update(q, 0, 1, jnp.float32(-0.1), 2, jnp.bool_(False), AGENT)
    # 0 + 0.1 * (-0.1 + 0.9 * max(1, 2, 0, 0) - 0) = 0.17
    assert float(new[0, 1]) == pytest.approx(0.17, abs=1e-6)
    assert np.array_equal(np.asarray(new.at[0, 1].set(0.0)), np.asarray(q))  # nothing else moved


def test_q_update_without_bootstrap_uses_the_reward_alone():
    q = jnp.zeros((4, 4)).at[1, 3].set(1.0).at[2].set(jnp.array([5.0, 5.0, 5.0, 5.0]))
    new = mtjax.q_update(q, 1, 3, jnp.float32(-10.0), 2, jnp.bool_(True), AGENT)
    # 1 + 0.1 * (-10 - 1) = -0.1; the 5s of the next state are ignored.
    assert float(new[1, 3]) == pytest.approx(-0.1, abs=1e-6)
    assert np.array_equal(np.asarray(new.at[1, 3].set(1.0)), np.asarray(q))


def test_q_update_uses_alpha_and_gamma_from_params():
    agent = mtjax.agent_params(alpha=0.5, gamma=0.5)
    q = jnp.zeros((2, 4)).at[0, 2].set(2.0).at[1].set(jnp.array([0.0, 4.0, 0.0, 0.0]))
    new = mtjax.q_update(q, 0, 2, jnp.float32(1.0), 1, jnp.bool_(False), agent)
    assert float(new[0, 2]) == pytest.approx(2.0 + 0.5 * (1.0 + 0.5 * 4.0 - 2.0))  # 2.5


def test_q_update_with_apply_false_leaves_the_table_unchanged():
    q = jax.random.normal(jax.random.key(0), (6, 4))
    for terminal in (False, True):
        new = mtjax.q_update(q, 3, 2, jnp.float32(7.0), 4, jnp.bool_(terminal), AGENT, False)
        assert np.array_equal(np.asarray(new), np.asarray(q))


@pytest.mark.parametrize(("episode", "expected"), [(0, 0.2), (1, 0.199), (100, 0.2 * 0.995**100)])
def test_epsilon_schedule(episode, expected):
    assert float(mtjax.epsilon(jnp.int32(episode), AGENT)) == pytest.approx(expected, rel=1e-5)


def test_epsilon_reaches_its_floor():
    assert 0.2 * 0.995**600 < 0.01  # 0.00988: below the floor at episode 600
    assert float(mtjax.epsilon(jnp.int32(600), AGENT)) == pytest.approx(0.01, rel=1e-6)
    assert float(mtjax.epsilon(jnp.int32(999), AGENT)) == pytest.approx(0.01, rel=1e-6)


def test_epsilon_uses_its_params():
    agent = mtjax.agent_params(eps_start=0.5, eps_final=0.1, eps_decay=0.5)
    values = [float(mtjax.epsilon(jnp.int32(e), agent)) for e in range(4)]
    assert values == pytest.approx([0.5, 0.25, 0.125, 0.1])


def test_greedy_with_four_ties_picks_each_action_a_quarter_of_the_time():
    counts = np.bincount(greedy_draws([0.0, 0.0, 0.0, 0.0], seed=1), minlength=4)
    for a in range(4):
        assert_share(int(counts[a]), N_DRAWS, 0.25)


def test_greedy_with_two_tied_maxima_picks_only_those_half_the_time_each():
    counts = np.bincount(greedy_draws([1.0, 3.0, 3.0, 0.0], seed=2), minlength=4)
    assert counts[0] == 0 and counts[3] == 0
    assert_share(int(counts[1]), N_DRAWS, 0.5)
    assert counts[1] + counts[2] == N_DRAWS


def test_greedy_with_a_unique_maximum_ignores_the_uniform():
    assert set(greedy_draws([0.0, -1.0, 0.5, 0.4], seed=3).tolist()) == {2}


def test_greedy_lowest_index_option():
    assert set(greedy_draws([0.0, 0.0, 0.0, 0.0], seed=4, random_ties=False).tolist()) == {0}
    assert set(greedy_draws([1.0, 3.0, 3.0, 0.0], seed=5, random_ties=False).tolist()) == {1}


def test_greedy_ties_split_the_unit_interval_evenly():
    # u in [k/n, (k+1)/n) picks the k-th of n tied actions; the top of [0, 1) the last one.
    q_s = jnp.array([2.0, 0.0, 2.0, 2.0])
    top = np.nextafter(np.float32(1.0), np.float32(0.0))
    picks = [int(mtjax.greedy(q_s, jnp.float32(u), True)) for u in (0.0, 0.34, 0.67, top)]
    assert picks == [0, 2, 3, 3]


def test_epsilon_greedy_takes_the_random_action_only_below_epsilon():
    q_s = jnp.array([0.0, 0.0, 1.0, 0.0])
    f = lambda ue, ua: int(mtjax.epsilon_greedy(q_s, 0.3, ue, ua, 0.5, True))  # noqa: E731
    assert f(0.29, 0.0) == 0 and f(0.29, 0.26) == 1 and f(0.29, 0.99) == 3
    assert f(0.30, 0.0) == 2 and f(0.9, 0.99) == 2


def test_epsilon_greedy_frequencies():
    # P(best) = (1 - ε) + ε/4 = 0.775 for ε = 0.3; each other action ε/4 = 0.075.
    q_s = jnp.array([0.0, 0.0, 1.0, 0.0])
    u = jax.random.uniform(jax.random.key(6), (N_DRAWS, 3))
    picks = jax.vmap(lambda x: mtjax.epsilon_greedy(q_s, 0.3, x[0], x[1], x[2], True))(u)
    counts = np.bincount(np.asarray(picks), minlength=4)
    assert_share(int(counts[2]), N_DRAWS, 0.775)
    for a in (0, 1, 3):
        assert_share(int(counts[a]), N_DRAWS, 0.075)
