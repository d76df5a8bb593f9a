"""The compiled engine and the plain NumPy loop (benchmarks/numpy_loop.py), two independent
implementations of SPEC.md, agree in distribution on a small grid.

Teachers are trained fresh for every run in both, so runs are independent draws and per-run
means can be compared with a two-sample bound: |mean_a − mean_b| ≤ Z·sqrt(se_a² + se_b²).
"""

from __future__ import annotations

import numpy as np
import pytest

import mtjax
from benchmarks import numpy_loop

Z = 4.0  # two-sided ~6e-5 per comparison under the null: with ~20 comparisons, negligible
N_RUNS, EPISODES, TEACHER_EPISODES = 16, 120, 300


pytestmark = pytest.mark.slow  # the NumPy loop plays every run step by step in Python

CASES = [("drift", 1.0, 1.0), ("drift", 0.6, 0.6), ("bias", 0.8, 0.8)]


def _numpy_runs(experiment, rho, omega):
    per_run = []
    for i in range(N_RUNS):
        rng = np.random.default_rng([2024, i])
        teacher_q = numpy_loop.train_teachers(experiment, rng, TEACHER_EPISODES)
        out = numpy_loop.run_student(
            rng, teacher_q, experiment=experiment, rho=rho, omega=omega, episodes=EPISODES
        )
        per_run.append(
            _summaries(out["return"], out["success"], out["length"], out["advised_per_teacher"])
        )
    return np.array(per_run)


def _jax_runs(experiment, rho, omega):
    base = (mtjax.drift_run if experiment == "drift" else mtjax.bias_run)(n_episodes=EPISODES)
    profiles = mtjax.drift_specialists() if experiment == "drift" else mtjax.bias_profiles()
    r = mtjax.run_grid(
        base,
        {"rho": [rho], "omega": [omega]},
        seeds=N_RUNS,
        teachers=profiles,
        teacher_episodes=TEACHER_EPISODES,
        per_run_teachers=True,
    )
    m = {k: v[0] for k, v in r.metrics.items()}
    return np.array(
        [
            _summaries(m["return"][i], m["success"][i], m["length"][i], m["advised"][i])
            for i in range(N_RUNS)
        ]
    )


def _summaries(ret, success, length, advised):
    """Per run: mean return, success rate, mean length, advised share, each teacher's share."""
    advised = np.asarray(advised, float)
    total = advised.sum()
    shares = advised.sum(axis=0) / total if total else np.zeros(advised.shape[1])
    return [np.mean(ret), np.mean(success), np.mean(length), total / np.sum(length), *shares]


@pytest.mark.parametrize(("experiment", "rho", "omega"), CASES)
def test_engine_and_numpy_loop_agree(experiment, rho, omega):
    a, b = _jax_runs(experiment, rho, omega), _numpy_runs(experiment, rho, omega)
    names = ["mean_return", "success", "length", "advised_share"]
    names += [f"share_T{i}" for i in range(a.shape[1] - 4)]
    se = np.sqrt(a.var(axis=0, ddof=1) / N_RUNS + b.var(axis=0, ddof=1) / N_RUNS)
    gap = np.abs(a.mean(axis=0) - b.mean(axis=0))
    bound = Z * se + 1e-9
    bad = [
        f"{n}: {x:.4g} vs {y:.4g} (bound {z:.3g})"
        for n, x, y, g, z in zip(names, a.mean(0), b.mean(0), gap, bound, strict=True)
        if g > z
    ]
    assert not bad, bad
    # the advised share is ρ up to sampling noise in both (a fact, not only an agreement)
    assert (
        abs(a[:, 3].mean() - rho) < Z * np.sqrt(rho * (1 - rho) / a[:, 2].sum() / EPISODES) + 1e-9
    )
