"""The drift and bias studies as a researcher who cares about speed would write them: in Numba.

The benchmark's second peer (the first, ``benchmarks/numpy_loop.py``, is the plain NumPy loop).
It is what issue 12 measured mtjax against: one ``@njit(parallel=True)`` kernel with ``prange``
over runs, Numba's own random generator (the ``np.random.*`` functions inside compiled code),
float64 Q-tables, one step at a time, per-episode records. It follows SPEC.md's defaults, not its
options: random ties for the greedy argmax and the wrong-advice argmin, lowest-index ties for
both selection rules, random starts for students and drift teachers, a time-out that is
terminal (−10, no bootstrap), τ = 10, α = 0.1, γ = 0.9 and the ε schedule 0.2 · 0.995^e ≥ 0.01.

Randomness: each run (and each teacher) reseeds Numba's generator at its start, inside the
``prange`` body, from a ``numpy.random.SeedSequence`` word of (experiment seed, stream, index).
Numba keeps one Mersenne Twister per thread and a run never leaves the thread it started on, so
a run's draws depend on its seed and index alone: results are bit-identical for a given seed
whatever the thread count or the scheduling (``tests/test_numba_agreement.py`` checks 1 against
2 threads). They are not the engine's streams (those are threefry keys), so the two agree in
distribution only.

    python -m benchmarks.numba_loop --experiment bias --seeds 4 --episodes 1000 --rho 1 --omega 1
"""

# Numba's generator is the legacy ``np.random.*`` API inside compiled code, by design:
# ruff: noqa: NPY002

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit, prange

H, W, A = 10, 10, 4  # grid height, width; actions up, down, left, right
S = H * W
MAX_STEPS, ALPHA, GAMMA = 100, 0.1, 0.9
EPS0, EPS_FINAL, DECAY = 0.2, 0.01, 0.995
TAU = 10  # episodes between drifts
STANDARD = np.array([10.0, -0.1, -10.0])  # (r_goal, r_step, r_timeout), the student's profile
DRIFT_GOALS = np.array([[0, 0], [0, 9], [9, 0], [9, 9], [5, 5]])
BIAS_GOAL = np.array([[9, 9]])
BIAS_PROFILES = np.array(
    [[100.0, -0.1, -10.0], [10.0, -0.01, -10.0], [10.0, -0.1, -10.0], [10.0, -1.0, -10.0]]
    + [[5.0, -0.05, -10.0]]
)
BIAS_STARTS = np.array([[0, 0], [0, 2], [2, 0], [3, 3], [1, 1]])
BIAS_EPS0 = np.array([0.10, 0.15, 0.20, 0.25, 0.30])
TEACHERS, STUDENTS = 0, 1  # the two seed streams of an experiment


@njit(cache=True)
def pick(row, lowest):
    """argmax (argmin if ``lowest``) of a Q row, ties uniform at random (SPEC's default)."""
    best, ties = row[0], 1
    for a in range(1, row.shape[0]):
        if (row[a] < best) if lowest else (row[a] > best):
            best, ties = row[a], 1
        elif row[a] == best:
            ties += 1
    k = np.random.randint(0, ties) if ties > 1 else 0
    for a in range(row.shape[0]):
        if row[a] == best:
            if k == 0:
                return a
            k -= 1
    return 0


@njit(cache=True)
def eps_greedy(q_row, eps):
    """A uniform action with probability ``eps``, else greedy."""
    if np.random.random() < eps:
        return np.random.randint(0, A)
    return pick(q_row, False)


@njit(cache=True)
def move(s, a):
    """The deterministic GridWorld move from state ``s``; off the grid stays put."""
    row, col = s // W, s % W
    if a == 0:
        row = max(row - 1, 0)
    elif a == 1:
        row = min(row + 1, H - 1)
    elif a == 2:
        col = max(col - 1, 0)
    else:
        col = min(col + 1, W - 1)
    return row * W + col


@njit(cache=True)
def reward(s_next, goal, t, profile):
    """(reward, episode over) of a move into ``s_next`` at step ``t``; the time-out is terminal."""
    if s_next == goal:
        return profile[0], True
    if t + 1 == MAX_STEPS:
        return profile[2], True
    return profile[1], False


@njit(cache=True)
def learn(q, s, a, r, s_next, done):
    """The Q-learning update; ``done`` episodes (goal or time-out) do not bootstrap.

    The max over the next row is a loop: ``q[s_next].max()`` on a 4-element view made a whole
    step ~1.4x slower (measured: 92 against 66 ns per drift step on one thread).
    """
    best = q[s_next, 0]
    for b in range(1, A):
        best = max(best, q[s_next, b])
    target = r if done else r + GAMMA * best
    q[s, a] += ALPHA * (target - q[s, a])


@njit(cache=True)
def random_start(goal):
    """A start state uniform over all cells except the goal."""
    k = np.random.randint(0, S - 1)
    return k + (k >= goal)


@njit(cache=True)
def nearest(goals, goal, sigma):
    """Goal similarity: the teacher whose goal is nearest (L1) the goal seen through N(0, σ²)."""
    row, col = float(goal // W), float(goal % W)
    if sigma > 0.0:
        row += np.random.normal(0.0, sigma)
        col += np.random.normal(0.0, sigma)
    best, best_d = 0, np.inf
    for i in range(goals.shape[0]):
        d = abs(goals[i, 0] - row) + abs(goals[i, 1] - col)
        if d < best_d:  # strict: ties go to the lowest index
            best, best_d = i, d
    return best


@njit(parallel=True, cache=True)
def train_agents(goals, profiles, starts, eps0, episodes, seeds):
    """ε-greedy Q-learners, one per row of the arguments, in parallel; ``starts`` < 0: random."""
    q = np.zeros((goals.shape[0], S, A))
    for i in prange(goals.shape[0]):
        np.random.seed(seeds[i])
        for e in range(episodes):
            eps = max(EPS_FINAL, eps0[i] * DECAY**e)
            s = starts[i] if starts[i] >= 0 else random_start(goals[i])
            for t in range(MAX_STEPS):
                a = eps_greedy(q[i, s], eps)
                s_next = move(s, a)
                r, done = reward(s_next, goals[i], t, profiles[i])
                learn(q[i], s, a, r, s_next, done)
                s = s_next
                if done:
                    break
    return q


@njit(parallel=True, cache=True)
def students(
    teacher_q, similarity, goals, teacher_goals, profiles, rho, omega, sigma, seeds, n_ep, order
):
    """Every run of a study, in parallel over runs.

    Run ``i`` learns from ``teacher_q[i % len(teacher_q)]`` (one shared set, or one per run)
    with availability ``rho[i]``, accuracy ``omega[i]`` and goal noise ``sigma[i]``. Episode
    ``e``'s goal is ``goals[(e // TAU) % len(goals)]`` (one goal: no drift). ``similarity``
    selects by goal similarity, else by cumulative reward under the teachers' ``profiles``.
    ``prange`` hands each thread a contiguous block of iterations, and a run's length depends on
    its configuration, so iteration ``j`` runs run ``order[j]``, a shuffle that balances the
    blocks; a run's records do not depend on the order (each run reseeds and has its own rows).
    Returns per-episode return, success, length and advised steps per teacher (a tuple: a
    compiled function's dict holds one type).
    """
    n, k = rho.shape[0], teacher_q.shape[1]
    ret = np.zeros((n, n_ep))
    success = np.zeros((n, n_ep), np.bool_)
    length = np.zeros((n, n_ep), np.int32)
    advised = np.zeros((n, n_ep, k), np.int32)
    for j in prange(n):
        i = order[j]
        np.random.seed(seeds[i])
        tq = teacher_q[i % teacher_q.shape[0]]
        q = np.zeros((S, A))
        scores = np.zeros(k)
        for e in range(n_ep):
            goal = goals[(e // TAU) % goals.shape[0]]
            eps = max(EPS_FINAL, EPS0 * DECAY**e)
            s = random_start(goal)
            exact = nearest(teacher_goals, goal, 0.0)  # the nearest teacher at σ = 0, per episode
            for t in range(MAX_STEPS):
                if not similarity:
                    chosen = np.argmax(scores)  # the first maximum: ties to the lowest index
                elif sigma[i] > 0.0:
                    chosen = nearest(teacher_goals, goal, sigma[i])  # a new perceived goal
                else:
                    chosen = exact
                consulted = np.random.random() < rho[i]
                if consulted:
                    a = pick(tq[chosen, s], np.random.random() >= omega[i])  # wrong: argmin
                    advised[i, e, chosen] += 1
                else:
                    a = eps_greedy(q[s], eps)
                s_next = move(s, a)
                r, done = reward(s_next, goal, t, STANDARD)
                learn(q, s, a, r, s_next, done)
                if consulted and not similarity:
                    scores[chosen] += reward(s_next, goal, t, profiles[chosen])[0]
                ret[i, e] += r
                s = s_next
                if done:
                    success[i, e] = s_next == goal
                    length[i, e] = t + 1
                    break
    return ret, success, length, advised


def run_seeds(seed: int, stream: int, n: int) -> np.ndarray:
    """One uint32 seed per index; word ``i`` depends on (seed, stream, i) alone, not on ``n``."""
    return np.random.SeedSequence([seed, stream]).generate_state(n)


def cells(rows_cols: np.ndarray) -> np.ndarray:
    """State indices of (row, col) pairs."""
    return (rows_cols[:, 0] * W + rows_cols[:, 1]).astype(np.int64)


def train_teachers(experiment: str, seed: int = 0, episodes: int = 1000, sets: int = 1):
    """``sets`` independent sets of the experiment's five teachers: (sets, 5, S, A) float64.

    Drift: specialists for the five drift goals, standard profile, random starts, ε_0 = 0.2.
    Bias: all aim at (9, 9) with SPEC's profiles, fixed starts and ε_0 per teacher.
    """
    if experiment == "drift":
        goals, profiles = cells(DRIFT_GOALS), np.tile(STANDARD, (5, 1))
        starts, eps0 = np.full(5, -1), np.full(5, EPS0)
    elif experiment == "bias":
        goals, profiles = np.repeat(cells(BIAS_GOAL), 5), BIAS_PROFILES
        starts, eps0 = cells(BIAS_STARTS), BIAS_EPS0
    else:
        raise ValueError(f"unknown experiment {experiment!r}")
    seeds = run_seeds(seed, TEACHERS, 5 * sets)
    goals, profiles, starts, eps0 = (
        np.tile(x, (sets,) + (1,) * (x.ndim - 1)) for x in (goals, profiles, starts, eps0)
    )
    q = train_agents(goals, profiles, starts, eps0, episodes, seeds)
    return q.reshape(sets, 5, S, A)


def study(experiment, teacher_q, rho, omega, sigma=None, *, seed=0, episodes=1000):
    """Runs ``len(rho)`` students of ``experiment`` ("drift" or "bias"), run ``i`` seeded by ``i``.

    ``teacher_q`` is :func:`train_teachers`' output: one set shared by all runs or one per run.
    Returns arrays of shape (runs, episodes): "return", "success", "length", and "advised"
    (runs, episodes, 5) advised steps per teacher.
    """
    rho = np.asarray(rho, np.float64)
    omega = np.broadcast_to(np.asarray(omega, np.float64), rho.shape).copy()
    sigma = np.zeros_like(rho) if sigma is None else np.broadcast_to(sigma, rho.shape).copy()
    drift = experiment == "drift"
    if not drift and experiment != "bias":
        raise ValueError(f"unknown experiment {experiment!r}")
    goals = cells(DRIFT_GOALS if drift else BIAS_GOAL)
    teacher_goals = DRIFT_GOALS.astype(np.float64)
    out = students(
        teacher_q,
        drift,
        goals,
        teacher_goals,
        BIAS_PROFILES,
        rho,
        omega,
        sigma,
        run_seeds(seed, STUDENTS, len(rho)),
        episodes,
        np.random.default_rng(0).permutation(len(rho)),
    )
    return dict(zip(("return", "success", "length", "advised"), out, strict=True))


def main(argv=None):
    """Train the teachers, run a few students and print per-run summaries and timings."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", choices=("drift", "bias"), default="drift")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--teacher-episodes", type=int, default=1000)
    parser.add_argument("--rho", type=float, default=1.0)
    parser.add_argument("--omega", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    teacher_q = train_teachers(args.experiment, args.seed, args.teacher_episodes)
    print(f"teachers ({args.experiment}): {time.perf_counter() - start:.2f} s (compile included)")
    rho = np.full(args.seeds, args.rho)
    start = time.perf_counter()
    out = study(args.experiment, teacher_q, rho, args.omega, seed=args.seed, episodes=args.episodes)
    print(f"students: {time.perf_counter() - start:.2f} s (compile included)")
    for i in range(args.seeds):
        per_teacher = out["advised"][i].sum(axis=0)
        shares = per_teacher / max(per_teacher.sum(), 1)
        print(
            f"run {i}: mean return {out['return'][i].mean():8.3f}  "
            f"success {out['success'][i].mean():.3f}  shares "
            + " ".join(f"{x:.3f}" for x in shares)
        )


if __name__ == "__main__":
    main()
