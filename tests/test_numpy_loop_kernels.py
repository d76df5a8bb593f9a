"""Hand-checked facts about the kernels of the plain NumPy reference loop."""

import math

import numpy as np
import pytest

from benchmarks import numpy_loop

nl = numpy_loop

OPT = nl.Options()
STANDARD = nl.STANDARD


def manhattan(a, b):
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


@pytest.fixture(scope="module")
def drift_teachers():
    return nl.train_teachers("drift", np.random.default_rng(0), episodes=1000)


@pytest.mark.parametrize(
    ("cell", "action", "expected"),
    [
        ((0, 0), 0, (0, 0)),  # up off the top
        ((0, 0), 2, (0, 0)),  # left off the left edge
        ((9, 9), 1, (9, 9)),  # down off the bottom
        ((9, 9), 3, (9, 9)),  # right off the right edge
        ((4, 4), 0, (3, 4)),
        ((4, 4), 1, (5, 4)),
        ((4, 4), 2, (4, 3)),
        ((4, 4), 3, (4, 5)),
    ],
)
def test_moves_and_walls(cell, action, expected):
    next_cell, r, terminated, truncated = nl.env_step(cell, action, (5, 5), 0, STANDARD, OPT)
    assert next_cell == expected
    assert (r, terminated, truncated) == (-0.1, False, False)


def test_goal_reward_and_termination():
    assert nl.env_step((0, 8), 3, (0, 9), 5, STANDARD, OPT) == ((0, 9), 10.0, True, False)
    # Reaching the goal on the last step is a success, not a time-out.
    assert nl.env_step((0, 8), 3, (0, 9), 99, STANDARD, OPT) == ((0, 9), 10.0, True, False)


def test_timeout_reward_and_truncation():
    assert nl.env_step((0, 0), 0, (9, 9), 98, STANDARD, OPT)[1:] == (-0.1, False, False)
    assert nl.env_step((0, 0), 0, (9, 9), 99, STANDARD, OPT)[1:] == (-10.0, False, True)


def test_timed_out_episode_returns_minus_19_9():
    cell, total, steps = (0, 0), 0.0, 0
    for t in range(1000):
        cell, r, terminated, truncated = nl.env_step(cell, 0, (9, 9), t, STANDARD, OPT)
        total, steps = total + r, steps + 1
        if terminated or truncated:
            break
    assert steps == 100
    assert truncated and not terminated
    assert total == pytest.approx(99 * -0.1 - 10) and total == pytest.approx(-19.9)


def test_q_update_with_and_without_bootstrap():
    q = np.zeros((4, 4))
    q[2] = [1.0, 2.0, 3.0, 0.0]
    assert nl.q_update(q, 0, 1, -0.1, 2, bootstrap=True) == pytest.approx(0.1 * (-0.1 + 0.9 * 3))
    assert q[0, 1] == pytest.approx(0.26)
    q[1, 3] = 1.0
    assert nl.q_update(q, 1, 3, -10.0, 2, bootstrap=False) == pytest.approx(1.0 + 0.1 * -11.0)
    assert q[1, 3] == pytest.approx(-0.1)
    assert q[0].tolist() == pytest.approx([0.0, 0.26, 0.0, 0.0])  # nothing else touched


@pytest.mark.parametrize("bootstrap_timeout", [False, True])
def test_timeout_bootstraps_only_with_the_option(bootstrap_timeout):
    opt = nl.Options(bootstrap_timeout=bootstrap_timeout)
    q = np.zeros((100, 4))
    q[1] = [0.0, 0.0, 5.0, 0.0]
    nl.learn_step(q, (0, 0), (0, 1), 3, -10.0, False, True, opt)  # time-out into state 1
    assert q[0, 3] == pytest.approx(0.1 * (-10.0 + (0.9 * 5.0 if bootstrap_timeout else 0.0)))
    nl.learn_step(q, (0, 0), (0, 1), 1, 10.0, True, False, opt)  # the goal never bootstraps
    assert q[0, 1] == pytest.approx(1.0)


def test_epsilon_schedule():
    assert nl.epsilon(0) == pytest.approx(0.2)
    assert nl.epsilon(1) == pytest.approx(0.199)
    assert nl.epsilon(100) == pytest.approx(0.2 * 0.995**100)
    assert nl.epsilon(600) == pytest.approx(max(0.01, 0.2 * 0.995**600))
    assert nl.epsilon(600) == 0.01  # 0.2 * 0.995**600 = 0.00988 is below the floor


def test_greedy_and_worst_ties():
    rng = np.random.default_rng(0)
    row = np.array([1.0, 1.0, 0.0, 1.0])
    picks = np.array([nl.greedy(row, rng) for _ in range(3000)])
    assert set(picks.tolist()) == {0, 1, 3}
    assert np.all(np.abs(np.bincount(picks, minlength=4)[[0, 1, 3]] - 1000) < 120)
    assert nl.greedy(row, rng, random_ties=False) == 0
    low = np.array([0.0, -1.0, 2.0, -1.0])
    assert {nl.worst(low, rng) for _ in range(200)} == {1, 3}
    assert nl.worst(low, rng, random_ties=False) == 1


def test_random_start_avoids_goal_and_covers_grid():
    rng = np.random.default_rng(1)
    counts = np.zeros((10, 10), dtype=int)
    for _ in range(9900):
        counts[nl.draw_start((5, 5), rng, OPT)] += 1
    assert counts[5, 5] == 0
    others = np.delete(counts.ravel(), 55)
    assert others.min() > 50 and others.max() < 150  # 100 expected per cell
    assert nl.draw_start((5, 5), rng, nl.Options(random_start=False, start=(2, 3))) == (2, 3)


def test_goal_similarity_selection():
    goals = nl.DRIFT_GOALS
    assert nl.nearest_teacher(goals, (5.0, 5.0)) == 4
    assert nl.nearest_teacher(goals, (8.2, 1.1)) == 2
    assert nl.nearest_teacher(goals, (0.0, 4.5)) == 0  # equidistant to (0,0) and (0,9)
    assert nl.nearest_teacher(goals, (4.5, 9.0)) == 1  # equidistant to (0,9) and (9,9)
    assert nl.perceived_goal((3, 7), 0.0, np.random.default_rng(2)) == (3.0, 7.0)
    rng = np.random.default_rng(3)
    draws = np.array([nl.perceived_goal((3, 7), 2.0, rng) for _ in range(20000)])
    assert np.allclose(draws.mean(axis=0), [3.0, 7.0], atol=0.06)
    assert np.allclose(draws.std(axis=0), 2.0, atol=0.05)


def test_cumulative_reward_selection_ties():
    assert nl.best_scored([0.0, -1.0, 0.0], np.random.default_rng(0)) == 0
    rng = np.random.default_rng(0)
    assert {nl.best_scored([0.0, -1.0, 0.0], rng, random_ties=True) for _ in range(100)} == {0, 2}


def test_bias_credit_sequence_by_hand():
    # From (0,0) the goal (9,9) is 18 steps away, so 8 steps never reach it. Scores start at 0:
    # T0..T4 are taken in turn (ties to the lowest index), leaving C = (-0.1, -0.01, -0.1, -1,
    # -0.05); then T1 leads for the remaining three steps.
    teacher_q = nl.train_teachers("bias", np.random.default_rng(0), episodes=20)
    m = nl.run_student(
        np.random.default_rng(0),
        teacher_q,
        experiment="bias",
        rho=1.0,
        omega=1.0,
        episodes=1,
        random_start=False,
        start=(0, 0),
        max_steps=8,
    )
    assert m["length"][0] == 8 and not m["success"][0]
    assert m["advised_per_teacher"][0].tolist() == [1, 4, 1, 1, 1]
    assert m["return"][0] == pytest.approx(7 * -0.1 - 10)


def test_trained_teacher_greedy_paths_are_shortest(drift_teachers):
    assert drift_teachers.shape == (5, 100, 4)
    rng = np.random.default_rng(0)
    for i, goal in enumerate(nl.DRIFT_GOALS):
        optimal = 0
        for s in range(100):
            start = divmod(s, 10)
            if start == goal:
                continue
            cell = start
            for t in range(100):
                a = nl.greedy(drift_teachers[i, cell[0] * 10 + cell[1]], rng, random_ties=False)
                cell, _, terminated, truncated = nl.env_step(cell, a, goal, t, STANDARD, OPT)
                if terminated or truncated:
                    break
            shortest = terminated and t + 1 == manhattan(start, goal)
            optimal += shortest
            if start in ((4, 7), (7, 2), (8, 8), (3, 5)):
                assert shortest, (goal, start, t + 1)
        # Zero-initialised Q-learning with eps <= 0.2 can lock in a detour in a few states, so the
        # whole-grid fact is "most starts", not "all starts".
        assert optimal >= 70, (goal, optimal)


def test_student_run_contract_and_advice(drift_teachers):
    m = nl.run_student(
        np.random.default_rng(5),
        drift_teachers,
        experiment="drift",
        rho=1.0,
        omega=1.0,
        episodes=50,
    )
    assert m["return"].dtype == np.float64 and m["return"].shape == (50,)
    assert m["success"].dtype == bool
    assert m["advised_per_teacher"].shape == (50, 5)
    np.testing.assert_array_equal(m["advised"], m["length"])
    np.testing.assert_array_equal(m["advised_per_teacher"].sum(axis=1), m["advised"])
    # Goal similarity with sigma = 0 always asks the teacher of the current drift goal.
    for e in range(50):
        assert m["advised_per_teacher"][e, (e // 10) % 5] == m["advised"][e]
    assert m["success"].mean() >= 0.9

    half = nl.run_student(
        np.random.default_rng(6),
        drift_teachers,
        experiment="drift",
        rho=0.5,
        omega=1.0,
        episodes=50,
    )
    n = half["length"].sum()
    assert abs(half["advised"].sum() / n - 0.5) < 4 * math.sqrt(0.25 / n)

    base = nl.run_student(
        np.random.default_rng(7), None, experiment="baseline", rho=1.0, omega=1.0, episodes=20
    )
    assert base["advised"].sum() == 0 and base["advised_per_teacher"].shape == (20, 5)
    expected = np.where(base["success"], 10.0 - 0.1 * (base["length"] - 1), -19.9)
    np.testing.assert_allclose(base["return"], expected)
