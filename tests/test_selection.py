"""Teacher selection rules on hand-made inputs, and crediting inside a run."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import assert_share

import mtjax
from mtjax.core.credit import init_scores
from mtjax.core.env import RewardProfile

N_DRAWS = 20_000
DRIFT_GOALS = jnp.array([(0, 0), (0, 9), (9, 0), (9, 9), (5, 5)], jnp.int32)
NO_GOAL = jnp.zeros((2,), jnp.float32)
run = jax.jit(mtjax.run)


def scores(total, count=None, sq_total=None) -> mtjax.Scores:
    total = jnp.asarray(total, jnp.float32)
    count = jnp.ones_like(total) if count is None else jnp.asarray(count, jnp.float32)
    sq = jnp.zeros_like(total) if sq_total is None else jnp.asarray(sq_total, jnp.float32)
    return mtjax.Scores(total=total, count=count, sq_total=sq, advised=jnp.zeros_like(total))


def pick(rule, s: mtjax.Scores, u=0.5, **kw) -> int:
    params = mtjax.selection_params(rule, **kw)
    return int(mtjax.select(params, s, NO_GOAL, DRIFT_GOALS[: s.total.shape[0]], jnp.float32(u)))


def picks(rule, s: mtjax.Scores, seed: int, **kw) -> np.ndarray:
    params = mtjax.selection_params(rule, **kw)
    u = jax.random.uniform(jax.random.key(seed), (N_DRAWS,))
    goals = DRIFT_GOALS[: s.total.shape[0]]
    return np.asarray(jax.vmap(lambda x: mtjax.select(params, s, NO_GOAL, goals, x))(u))


@pytest.mark.parametrize(
    ("seen", "expected"),
    [
        ((5.0, 5.0), 4),
        ((8.2, 1.1), 2),
        ((0.4, 8.0), 1),
        ((9.0, 9.0), 3),
        ((0.0, 4.5), 0),  # 4.5 from (0,0) and from (0,9): lowest index
        ((4.5, 9.0), 1),  # 4.5 from (0,9) and from (9,9)
        ((7.0, 7.0), 3),  # 4 from (9,9) and from (5,5): lowest index 3
        ((2.5, 2.5), 0),  # 5 from (0,0) and from (5,5)
    ],
)
def test_goal_similarity_picks_the_nearest_goal_in_l1(seen, expected):
    params = mtjax.selection_params("goal")
    s = init_scores(5)
    got = mtjax.select(params, s, jnp.asarray(seen, jnp.float32), DRIFT_GOALS, jnp.float32(0.9))
    assert int(got) == expected


def test_perceived_goal_is_exact_at_sigma_zero_and_offset_by_sigma_z():
    goal = jnp.array([3, 7], jnp.int32)
    z = jnp.array([0.5, -2.0])
    assert np.array_equal(np.asarray(mtjax.perceived_goal(goal, jnp.float32(0.0), z)), [3.0, 7.0])
    assert np.allclose(np.asarray(mtjax.perceived_goal(goal, jnp.float32(2.0), z)), [4.0, 3.0])


def test_cumulative_takes_the_highest_score():
    assert pick("cumulative", scores([-3.0, -0.5, -1.0, -2.0, -0.7])) == 1


def test_cumulative_ties_go_to_the_lowest_index():
    s = scores([-1.0, 0.0, -2.0, 0.0, 0.0])
    assert set(picks("cumulative", s, seed=0).tolist()) == {1}


def test_cumulative_random_ties_option_draws_each_tied_teacher():
    drawn = picks("cumulative", scores([0.0, -1.0, 0.0]), seed=1, random_ties=True)
    assert set(drawn.tolist()) == {0, 2}
    assert_share(int(np.sum(drawn == 0)), N_DRAWS, 0.5)


def test_credit_adds_to_the_right_teacher_only():
    s = scores([1.0, 2.0, 3.0], count=[1.0, 1.0, 2.0], sq_total=[1.0, 4.0, 5.0])
    out = mtjax.credit(s, jnp.int32(1), jnp.float32(-0.5), jnp.bool_(True))
    assert np.allclose(np.asarray(out.total), [1.0, 1.5, 3.0])
    assert np.allclose(np.asarray(out.count), [1.0, 2.0, 2.0])
    assert np.allclose(np.asarray(out.sq_total), [1.0, 4.25, 5.0])


def test_credit_with_apply_false_changes_nothing():
    s = scores([1.0, 2.0, 3.0])
    out = mtjax.credit(s, jnp.int32(1), jnp.float32(-0.5), jnp.bool_(False))
    for a, b in zip(out, s, strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b))


def test_mean_rule_uses_the_mean_per_credited_step():
    # Means (1, 2, -1, 0): the highest total (3) is not the highest mean; never credited: mean 0.
    s = scores([3.0, 2.0, -1.0, 0.0], count=[3.0, 1.0, 1.0, 0.0])
    assert pick("mean", s) == 1
    assert pick("mean", scores([-3.0, -1.0, 0.0], count=[3.0, 1.0, 0.0])) == 2


def test_ucb_tries_uncredited_teachers_first_then_adds_the_bonus():
    assert pick("ucb", scores([5.0, 0.0, 0.0], count=[1.0, 0.0, 0.0])) == 1
    # Equal means 1; bonus sqrt(log(1 + 3) / n): n = 1 beats n = 2.
    s = scores([2.0, 1.0], count=[2.0, 1.0])
    assert pick("ucb", s) == 1
    # Means 1.5 (n = 2) and 1 (n = 1). c = 1: 1.5 + 0.833 = 2.333 beats 1 + 1.177 = 2.177;
    # c = 2: 1 + 2.355 = 3.355 beats 1.5 + 1.665 = 3.165.
    s = scores([3.0, 1.0], count=[2.0, 1.0])
    b1, b2 = math.sqrt(math.log(4)), math.sqrt(math.log(4) / 2)
    assert 1.5 + b2 > 1.0 + b1 and 1.5 + 2 * b2 < 1.0 + 2 * b1
    assert pick("ucb", s) == 0
    assert pick("ucb", s, ucb_c=2.0) == 1


def test_risk_rule_penalises_the_spread_of_credited_rewards():
    # Teacher 0 was credited 3 and -1 (mean 1, std 2); teacher 1 was credited 1 and 1 (std 0).
    s = scores([2.0, 2.0], count=[2.0, 2.0], sq_total=[10.0, 2.0])
    assert pick("risk", s, risk_lambda=1.0) == 1  # 1 - 2 = -1 < 1 - 0 = 1
    assert pick("risk", s, risk_lambda=0.0) == 0  # plain means tie: lowest index


def test_softmax_draws_in_proportion_to_exp_mean_over_temperature():
    # Means (0, log 3): probabilities (1/4, 3/4) at temperature 1.
    s = scores([0.0, math.log(3.0)])
    drawn = picks("softmax", s, seed=2)
    assert_share(int(np.sum(drawn == 1)), N_DRAWS, 0.75)
    # At temperature 2 the logits halve: (1, sqrt 3) / (1 + sqrt 3).
    drawn = picks("softmax", s, seed=3, temperature=2.0)
    assert_share(int(np.sum(drawn == 1)), N_DRAWS, math.sqrt(3) / (1 + math.sqrt(3)))


def test_softmax_ends_of_the_uniform():
    s = scores([0.0, 1.0, 2.0])
    assert pick("softmax", s, u=0.0) == 0
    assert pick("softmax", s, u=float(np.nextafter(np.float32(1), np.float32(0)))) == 2


def test_unknown_rule_raises():
    with pytest.raises(ValueError, match="cumulative"):
        mtjax.selection_params("nearest")


# --- crediting inside a run -------------------------------------------------------------------
# From the fixed start (0,0) the goal (9,9) is 18 steps away, so an 8-step episode always times
# out, whatever the actions: the teachers' Q-tables do not matter, only their reward profiles.

BIAS = mtjax.bias_profiles()
BIAS_REWARDS = [
    (100, -0.1, -10),
    (10, -0.01, -10),
    (10, -0.1, -10),
    (10, -1.0, -10),
    (5, -0.05, -10),
]


@functools.cache
def bias_probe(rho: float, credit_selected: bool = False):
    """Four 8-step episodes of a cumulative-reward student among the five bias teachers."""
    params = mtjax.bias_run(
        n_episodes=4,
        random_start=False,
        start=(0, 0),
        max_steps=8,
        advice=mtjax.advice_params(rho, 1.0),
        selection=mtjax.selection_params("cumulative", credit_selected=credit_selected),
    )
    teachers = mtjax.Teachers(q=jnp.zeros((5, 100, 4)), goal=BIAS.goal, reward=BIAS.reward)
    return run(jax.random.key(0), params, teachers)


def simulate_cumulative(n_episodes: int, steps: int):
    """Independent float32 replay of "argmax C, ties lowest; credit T*'s own reward"."""
    c = np.zeros(5, np.float32)
    advised, ends = np.zeros((n_episodes, 5), int), []
    for e in range(n_episodes):
        for t in range(steps):
            i = int(np.argmax(c))
            r_goal, r_step, r_timeout = BIAS_REWARDS[i]
            c[i] = c[i] + np.float32(r_timeout if t + 1 == steps else r_step)
            advised[e, i] += 1
        ends.append(c.copy())
    return advised, np.stack(ends)


def test_bias_profiles_match_the_spec_table():
    assert np.array_equal(np.asarray(BIAS.goal), [[9, 9]] * 5)
    got = np.stack([np.asarray(BIAS.reward.goal), BIAS.reward.step, BIAS.reward.timeout], 1)
    assert np.allclose(got, BIAS_REWARDS)
    assert np.array_equal(np.asarray(BIAS.start), [[0, 0], [0, 2], [2, 0], [3, 3], [1, 1]])
    assert np.allclose(np.asarray(BIAS.eps_start), [0.10, 0.15, 0.20, 0.25, 0.30])


def test_credit_goes_to_the_selected_teacher_in_its_own_profile_by_hand():
    # Episode 0. Scores start at 0: T0..T4 are taken in turn (ties to the lowest index), leaving
    # C = (-0.1, -0.01, -0.1, -1, -0.05); T1 then leads for steps 6 and 7 and takes the
    # time-out at step 8: C1 = -0.01 * 3 - 10.
    _, m = bias_probe(rho=1.0)
    assert np.asarray(m.advised)[0].tolist() == [1, 4, 1, 1, 1]
    assert np.allclose(np.asarray(m.scores)[0], [-0.1, -10.03, -0.1, -1.0, -0.05], atol=1e-5)
    assert int(m.length[0]) == 8 and not bool(m.success[0])
    assert float(m.ret[0]) == pytest.approx(7 * -0.1 - 10, abs=1e-5)  # the student's profile


def test_scores_carry_over_episodes_as_an_independent_replay_computes():
    _, m = bias_probe(rho=1.0)
    advised, ends = simulate_cumulative(4, steps=8)
    assert np.array_equal(np.asarray(m.advised), advised)
    assert np.array_equal(np.asarray(m.scores), ends)


def test_no_credit_without_advice_by_default():
    _, m = bias_probe(rho=0.0)
    assert not np.any(np.asarray(m.scores)) and not np.any(np.asarray(m.advised))


def test_credit_selected_option_credits_every_selected_step():
    # Selection does not depend on advice, so with ρ = 0 the scores follow the same sequence.
    _, m = bias_probe(rho=0.0, credit_selected=True)
    _, ends = simulate_cumulative(4, steps=8)
    assert np.array_equal(np.asarray(m.scores), ends)
    assert not np.any(np.asarray(m.advised))


def test_goal_reward_is_credited_in_the_teachers_profile():
    # A 1×2 row, goal (0,1), two teachers advising "right": every episode is one advised step.
    # T0's profile pays -1 at the goal, T1's +100. Episode 0: tie, T0 -> C = (-1, 0). Then T1
    # leads for good: C1 = 100, 200, ...
    params = mtjax.run_params(
        goals=[(0, 1)],
        height=1,
        width=2,
        max_steps=5,
        random_start=False,
        n_episodes=4,
        advice=mtjax.advice_params(1.0, 1.0),
        selection=mtjax.selection_params("cumulative"),
    )
    teachers = mtjax.Teachers(
        q=jnp.broadcast_to(jnp.array([0.0, 0.0, -1.0, 1.0]), (2, 2, 4)),
        goal=jnp.array([[0, 1], [0, 1]], jnp.int32),
        reward=RewardProfile(
            goal=jnp.array([-1.0, 100.0]),
            step=jnp.array([-0.1, -0.1]),
            timeout=jnp.array([-10.0, -10.0]),
        ),
    )
    _, m = run(jax.random.key(1), params, teachers)
    assert np.asarray(m.length).tolist() == [1, 1, 1, 1]
    assert np.asarray(m.advised).tolist() == [[1, 0], [0, 1], [0, 1], [0, 1]]
    assert np.allclose(np.asarray(m.scores), [[-1, 0], [-1, 100], [-1, 200], [-1, 300]])
    assert np.allclose(np.asarray(m.ret), 10.0)  # the student is paid in its own profile
