"""Reference implementation of the mtjax semantic contract as a plain per-step NumPy loop.

Written the way a typical research script is: one run after another, one step at a time, with a
``numpy.random.Generator``. It is the baseline the compiled engine is timed against and the
independent implementation it is compared with in distribution, so it follows SPEC.md literally and
makes no attempt at speed beyond avoiding needless NumPy calls on 4-element rows.

    python -m benchmarks.numpy_loop --experiment drift --runs 2 --episodes 1000 --rho 1 --omega 1
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

N_ACTIONS = 4
MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))  # up, down, left, right as (d_row, d_col)
STANDARD = (10.0, -0.1, -10.0)  # (r_goal, r_step, r_timeout)
DRIFT_GOALS = ((0, 0), (0, 9), (9, 0), (9, 9), (5, 5))
BIAS_GOAL = (9, 9)
BIAS_PROFILES = (
    (100.0, -0.1, -10.0),  # T0 high reward
    (10.0, -0.01, -10.0),  # T1 low penalty
    (10.0, -0.1, -10.0),  # T2 balanced
    (10.0, -1.0, -10.0),  # T3 high penalty
    (5.0, -0.05, -10.0),  # T4 conservative
)
BIAS_STARTS = ((0, 0), (0, 2), (2, 0), (3, 3), (1, 1))
BIAS_EPS0 = (0.10, 0.15, 0.20, 0.25, 0.30)


@dataclass(frozen=True)
class Options:
    """The spec's knobs; unknown keyword options raise ``TypeError`` on construction."""

    height: int = 10
    width: int = 10
    max_steps: int = 100
    alpha: float = 0.1
    gamma: float = 0.9
    eps0: float = 0.2
    eps_final: float = 0.01
    decay: float = 0.995
    random_ties: bool = True  # greedy argmax / wrong-advice argmin ties: uniform, else lowest
    random_start: bool = True  # False: every episode starts at ``start``
    start: tuple[int, int] = (0, 0)
    bootstrap_timeout: bool = False  # True: time-out is truncation, bootstrap from s'
    sigma_per_episode: bool = False  # True: perceived goal drawn once per episode
    selection_random_ties: bool = False  # cumulative-reward argmax ties: uniform, else lowest
    credit_selected: bool = False  # True: credit T* on every step it was selected


def reward(next_cell, goal, t, profile, max_steps):
    """Reward of a transition into ``next_cell`` at step ``t``: (r, terminated, truncated)."""
    r_goal, r_step, r_timeout = profile
    if next_cell == goal:
        return r_goal, True, False
    if t + 1 == max_steps:
        return r_timeout, False, True
    return r_step, False, False


def env_step(cell, action, goal, t, profile, opt):
    """One deterministic GridWorld move; a move off the grid stays put.

    Returns (next_cell, reward, terminated, truncated).
    """
    row, col = cell[0] + MOVES[action][0], cell[1] + MOVES[action][1]
    next_cell = (row, col) if 0 <= row < opt.height and 0 <= col < opt.width else cell
    return (next_cell, *reward(next_cell, goal, t, profile, opt.max_steps))


def epsilon(episode, eps0=0.2, eps_final=0.01, decay=0.995):
    """Exploration rate of a 0-based episode: max(eps_final, eps0 * decay**episode)."""
    return max(eps_final, eps0 * decay**episode)


def pick_extreme(values, rng, random_ties, lowest=False):
    """Index of the max (or min) of ``values``; ties uniform at random or lowest index."""
    best = min(values) if lowest else max(values)
    ties = [i for i, v in enumerate(values) if v == best]
    if random_ties and len(ties) > 1:
        return ties[rng.integers(len(ties))]
    return ties[0]


def greedy(q_row, rng, random_ties=True):
    """argmax_a Q[s, a] of one Q-table row."""
    return pick_extreme(q_row.tolist(), rng, random_ties)


def worst(q_row, rng, random_ties=True):
    """argmin_a Q[s, a], the deliberately wrong advice."""
    return pick_extreme(q_row.tolist(), rng, random_ties, lowest=True)


def epsilon_greedy(q_row, eps, rng, random_ties=True):
    """Uniform random action with probability ``eps``, else greedy."""
    if rng.random() < eps:
        return int(rng.integers(N_ACTIONS))
    return greedy(q_row, rng, random_ties)


def q_update(q, s, a, r, s_next, bootstrap, alpha=0.1, gamma=0.9):
    """In-place Q-learning update of Q[s, a]; ``bootstrap`` False means a terminal target."""
    target = r + gamma * float(q[s_next].max()) if bootstrap else r
    q[s, a] += alpha * (target - q[s, a])
    return q[s, a]


def draw_start(goal, rng, opt):
    """Start cell: uniform over all cells except the goal, or the fixed ``opt.start``."""
    if not opt.random_start:
        return opt.start
    goal_index = goal[0] * opt.width + goal[1]
    k = int(rng.integers(opt.height * opt.width - 1))
    k += k >= goal_index  # skip the goal cell
    return divmod(k, opt.width)


def learn_step(q, cell, next_cell, a, r, terminated, truncated, opt):
    """Update ``q`` from one transition, honouring the time-out bootstrap option."""
    bootstrap = not terminated and (not truncated or opt.bootstrap_timeout)
    s, s_next = cell[0] * opt.width + cell[1], next_cell[0] * opt.width + next_cell[1]
    q_update(q, s, a, r, s_next, bootstrap, opt.alpha, opt.gamma)


def train_agent(rng, goal, profile, eps0, episodes, opt):
    """Plain epsilon-greedy Q-learning towards a fixed goal; returns the (S, 4) Q-table."""
    q = np.zeros((opt.height * opt.width, N_ACTIONS))
    for e in range(episodes):
        eps = epsilon(e, eps0, opt.eps_final, opt.decay)
        cell = draw_start(goal, rng, opt)
        for t in range(opt.max_steps):
            a = epsilon_greedy(q[cell[0] * opt.width + cell[1]], eps, rng, opt.random_ties)
            next_cell, r, terminated, truncated = env_step(cell, a, goal, t, profile, opt)
            learn_step(q, cell, next_cell, a, r, terminated, truncated, opt)
            cell = next_cell
            if terminated or truncated:
                break
    return q


def train_teachers(kind: str, rng: np.random.Generator, episodes: int = 1000, **opts) -> np.ndarray:
    """Train the experiment's five teachers one after another.

    Args:
        kind: "drift" (specialists for the five drift goals, standard profile, random starts) or
            "bias" (all aim at (9, 9) with the SPEC table's profiles, fixed starts and eps0).
        rng: the source of all randomness.
        episodes: training episodes per teacher.
        **opts: fields of ``Options``.

    Returns:
        Q-tables, shape (n_teachers, H*W, 4) float64.
    """
    opt = Options(**opts)
    if kind == "drift":
        specs = [(g, STANDARD, opt.eps0, opt) for g in DRIFT_GOALS]
    elif kind == "bias":
        specs = [
            (BIAS_GOAL, p, e0, Options(**{**opts, "random_start": False, "start": st}))
            for p, st, e0 in zip(BIAS_PROFILES, BIAS_STARTS, BIAS_EPS0, strict=True)
        ]
    else:
        raise ValueError(f"unknown teacher kind {kind!r}")
    return np.stack([train_agent(rng, g, p, e0, episodes, o) for g, p, e0, o in specs])


def perceived_goal(goal, sigma, rng):
    """The goal seen through isotropic Gaussian noise, in continuous coordinates."""
    if sigma == 0.0:
        return float(goal[0]), float(goal[1])
    noise = rng.normal(0.0, sigma, size=2)
    return goal[0] + float(noise[0]), goal[1] + float(noise[1])


def nearest_teacher(teacher_goals, perceived):
    """Goal similarity: argmin_i |g_i - perceived|_1, ties to the lowest index."""
    dists = [abs(g[0] - perceived[0]) + abs(g[1] - perceived[1]) for g in teacher_goals]
    return dists.index(min(dists))


def best_scored(scores, rng, random_ties=False):
    """Cumulative reward: argmax_i C_i, ties lowest index or uniform at random."""
    return pick_extreme(scores, rng, random_ties)


def run_student(
    rng: np.random.Generator,
    teacher_q: np.ndarray | None,
    *,
    experiment: str,
    rho: float,
    omega: float,
    sigma: float = 0.0,
    episodes: int = 1000,
    drift_interval: int = 10,
    **opts,
) -> dict[str, np.ndarray]:
    """One student run of ``experiment``: "drift", "bias" or "baseline" (no teachers).

    Args:
        rng: the source of all randomness.
        teacher_q: (n_teachers, H*W, 4) Q-tables from ``train_teachers``; may be None for
            "baseline" (five zero columns are then reported).
        experiment: "drift" (goal similarity, drifting goals), "bias" (cumulative reward, goal
            (9, 9), teachers credited under their own profiles) or "baseline" (rho ignored).
        rho, omega: probability of consulting the selected teacher / of its advice being right.
        sigma: goal-perception noise (drift only).
        episodes, drift_interval: run length and drift period tau.
        **opts: fields of ``Options``.

    Returns:
        Per-episode "return" float64, "success" bool, "length" int, "advised" int, each
        (episodes,), and "advised_per_teacher" int (episodes, n_teachers).
    """
    if experiment not in ("drift", "bias", "baseline"):
        raise ValueError(f"unknown experiment {experiment!r}")
    opt = Options(**opts)
    n_teachers = len(DRIFT_GOALS) if teacher_q is None else teacher_q.shape[0]
    rho = 0.0 if experiment == "baseline" else rho
    q = np.zeros((opt.height * opt.width, N_ACTIONS))
    scores = [0.0] * n_teachers
    out = {
        "return": np.zeros(episodes),
        "success": np.zeros(episodes, dtype=bool),
        "length": np.zeros(episodes, dtype=np.int64),
        "advised": np.zeros(episodes, dtype=np.int64),
        "advised_per_teacher": np.zeros((episodes, n_teachers), dtype=np.int64),
    }
    for e in range(episodes):
        goal = BIAS_GOAL if experiment == "bias" else DRIFT_GOALS[(e // drift_interval) % 5]
        eps = epsilon(e, opt.eps0, opt.eps_final, opt.decay)
        cell = draw_start(goal, rng, opt)
        seen = perceived_goal(goal, sigma, rng) if opt.sigma_per_episode else None
        for t in range(opt.max_steps):
            s = cell[0] * opt.width + cell[1]
            if experiment == "bias":
                chosen = best_scored(scores, rng, opt.selection_random_ties)
            else:
                step_seen = seen if seen is not None else perceived_goal(goal, sigma, rng)
                chosen = nearest_teacher(DRIFT_GOALS, step_seen)
            advised = rng.random() < rho
            if advised:
                row = teacher_q[chosen, s]
                right = rng.random() < omega
                a = greedy(row, rng, opt.random_ties) if right else worst(row, rng, opt.random_ties)
            else:
                a = epsilon_greedy(q[s], eps, rng, opt.random_ties)
            next_cell, r, terminated, truncated = env_step(cell, a, goal, t, STANDARD, opt)
            learn_step(q, cell, next_cell, a, r, terminated, truncated, opt)
            if experiment == "bias" and (advised or opt.credit_selected):
                teacher_r = reward(next_cell, goal, t, BIAS_PROFILES[chosen], opt.max_steps)[0]
                scores[chosen] += teacher_r
            out["return"][e] += r
            out["advised"][e] += advised
            out["advised_per_teacher"][e, chosen] += advised
            cell = next_cell
            if terminated or truncated:
                break
        out["success"][e] = terminated
        out["length"][e] = t + 1
    return out


def main(argv=None):
    """Run a few student runs one after another and print per-run summaries."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", choices=("drift", "bias", "baseline"), default="drift")
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--teacher-episodes", type=int, default=1000)
    parser.add_argument("--rho", type=float, default=1.0)
    parser.add_argument("--omega", type=float, default=1.0)
    parser.add_argument("--sigma", type=float, default=0.0)
    parser.add_argument("--drift-interval", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    # Teachers come from the experiment seed alone and are shared by all its runs.
    kind = "bias" if args.experiment == "bias" else "drift"
    start = time.perf_counter()
    teacher_q = train_teachers(kind, np.random.default_rng([args.seed, 0]), args.teacher_episodes)
    print(f"teachers ({kind}): {time.perf_counter() - start:.2f} s")
    for run in range(args.runs):
        rng = np.random.default_rng([args.seed, 1, run])
        start = time.perf_counter()
        m = run_student(
            rng,
            teacher_q,
            experiment=args.experiment,
            rho=args.rho,
            omega=args.omega,
            sigma=args.sigma,
            episodes=args.episodes,
            drift_interval=args.drift_interval,
        )
        wall = time.perf_counter() - start
        per_teacher = m["advised_per_teacher"].sum(axis=0)
        shares = per_teacher / max(per_teacher.sum(), 1)
        print(
            f"run {run}: mean return {m['return'].mean():8.3f}  success {m['success'].mean():.3f}"
            f"  wall {wall:.2f} s  shares " + " ".join(f"{x:.3f}" for x in shares)
        )


if __name__ == "__main__":
    main()
