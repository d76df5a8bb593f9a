"""Advice: right advice is the teacher's argmax, wrong its argmin; rates ρ and ω as measured."""

import jax
import jax.numpy as jnp
import numpy as np
from conftest import assert_share, drift_base, drift_teachers

import mtjax
from mtjax.core.env import RewardProfile
from mtjax.core.types import replace

N_DRAWS = 40_000
UP, DOWN, LEFT, RIGHT = range(4)
run = jax.jit(mtjax.run)


def corridor_teacher(width: int, goal=(0, 1), n_teachers: int = 1) -> mtjax.Teachers:
    """Teachers whose argmax is right and whose argmin is left, uniquely, in every state."""
    q = jnp.broadcast_to(jnp.array([0.0, 0.0, -1.0, 1.0]), (n_teachers, width, 4))
    std = jnp.full((n_teachers,), 1.0)
    return mtjax.Teachers(
        q=q,
        goal=jnp.broadcast_to(jnp.asarray(goal, jnp.int32), (n_teachers, 2)),
        reward=RewardProfile(goal=10.0 * std, step=-0.1 * std, timeout=-10.0 * std),
    )


def corridor(width: int, rho: float, omega: float, n_episodes: int, max_steps: int = 20):
    """A 1×width row, fixed start (0, 0), goal at the far right end."""
    return mtjax.run_params(
        goals=[(0, width - 1)],
        height=1,
        width=width,
        max_steps=max_steps,
        random_start=False,
        start=(0, 0),
        n_episodes=n_episodes,
        advice=mtjax.advice_params(rho=rho, omega=omega),
    )


def advise_draws(q_s, omega: float, seed: int, random_ties: bool = True) -> np.ndarray:
    q_s = jnp.asarray(q_s, jnp.float32)
    u = jax.random.uniform(jax.random.key(seed), (N_DRAWS, 2))
    picks = jax.vmap(lambda x: mtjax.advise(q_s, x[0], x[1], omega, random_ties))(u)
    return np.asarray(picks)


def test_right_advice_is_argmax_and_wrong_advice_is_argmin():
    q_s = [0.0, 3.0, -2.0, 1.0]
    assert set(advise_draws(q_s, omega=1.0, seed=0).tolist()) == {1}
    assert set(advise_draws(q_s, omega=0.0, seed=1).tolist()) == {2}


def test_share_of_right_advice_is_omega():
    picks = advise_draws([0.0, 3.0, -2.0, 1.0], omega=0.7, seed=2)
    assert set(picks.tolist()) == {1, 2}
    assert_share(int(np.sum(picks == 1)), N_DRAWS, 0.7)


def test_wrong_advice_breaks_argmin_ties_like_greedy():
    q_s = [0.0, -1.0, 2.0, -1.0]
    picks = advise_draws(q_s, omega=0.0, seed=3)
    assert set(picks.tolist()) == {1, 3}
    assert_share(int(np.sum(picks == 1)), N_DRAWS, 0.5)
    assert set(advise_draws(q_s, omega=0.0, seed=4, random_ties=False).tolist()) == {1}


def test_right_advice_breaks_argmax_ties_like_greedy():
    q_s = [2.0, -1.0, 2.0, 0.0]
    picks = advise_draws(q_s, omega=1.0, seed=5)
    assert set(picks.tolist()) == {0, 2}
    assert_share(int(np.sum(picks == 0)), N_DRAWS, 0.5)
    assert set(advise_draws(q_s, omega=1.0, seed=6, random_ties=False).tolist()) == {0}


def test_always_right_advice_walks_the_corridor():
    # ρ = ω = 1: every step is advised "right"; 4 steps from (0,0) to (0,4).
    _, m = run(jax.random.key(0), corridor(5, 1.0, 1.0, n_episodes=4), corridor_teacher(5))
    assert np.all(np.asarray(m.success))
    assert np.all(np.asarray(m.length) == 4)
    assert np.all(np.asarray(m.advised)[:, 0] == 4)
    assert np.allclose(np.asarray(m.ret), 3 * -0.1 + 10.0)  # 9.7


def test_always_wrong_advice_is_the_teachers_argmin():
    # ω = 0: the advice is always "left", which at (0,0) bumps the wall until the time-out.
    _, m = run(jax.random.key(1), corridor(5, 1.0, 0.0, n_episodes=4), corridor_teacher(5))
    assert not np.any(np.asarray(m.success))
    assert np.all(np.asarray(m.length) == 20)
    assert np.all(np.asarray(m.advised)[:, 0] == 20)
    assert np.allclose(np.asarray(m.ret), 19 * -0.1 - 10.0)  # -11.9


def test_consultation_rate_of_a_student_step_is_rho():
    rho = 0.3
    params = corridor(2, rho, 0.0, n_episodes=3000)  # wrong advice: "left" at (0,0) stays
    _, m = run(jax.random.key(2), params, corridor_teacher(2))
    steps = int(np.sum(m.length))
    assert steps > 3000
    assert_share(int(np.sum(m.advised)), steps, rho)


def test_share_of_right_advice_in_a_run_is_omega():
    # ρ = 1 on the 1×2 row: a right advice reaches the goal and ends the episode, a wrong one
    # stays at the start, so right advices = successes and all advices = steps.
    omega = 0.6
    params = corridor(2, 1.0, omega, n_episodes=3000)
    _, m = run(jax.random.key(3), params, corridor_teacher(2))
    assert np.all(np.asarray(m.success))  # no time-outs (each has probability 0.4**20)
    steps = int(np.sum(m.length))
    assert np.array_equal(np.asarray(m.advised)[:, 0], np.asarray(m.length))
    assert_share(3000, steps, omega)


def test_rho_zero_is_bit_identical_to_q_learning_alone():
    # σ > 0 so the run with teachers also draws perceived-goal noise: it must not disturb the
    # student's own stream.
    params = replace(drift_base(), advice=mtjax.advice_params(0.0, 0.8, sigma=1.0))
    state_t, m_t = run(jax.random.key(11), params, drift_teachers())
    state_0, m_0 = run(jax.random.key(11), params, None)
    assert np.array_equal(np.asarray(state_t.q), np.asarray(state_0.q))
    for name in ("ret", "success", "length"):
        assert np.array_equal(np.asarray(getattr(m_t, name)), np.asarray(getattr(m_0, name)))
    n = params.n_episodes
    assert np.asarray(m_t.advised).shape == (n, 5) and not np.any(np.asarray(m_t.advised))
    assert not np.any(np.asarray(m_t.scores))
    assert np.asarray(m_0.advised).shape == (n, 0)
    assert np.any(np.asarray(state_0.q) != 0.0)  # the runs did learn something
