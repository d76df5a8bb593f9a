"""The compiled engine and the Numba peer (benchmarks/numba_loop.py), two independent
implementations of SPEC.md, agree in distribution on a small grid; the peer's results do not
depend on its thread count.

Teachers are trained fresh for every run in both, so runs are independent draws and per-run
means can be compared with a two-sample bound: |mean_a − mean_b| ≤ Z·sqrt(se_a² + se_b²).
"""

from __future__ import annotations

import numpy as np
import pytest

import mtjax

numba = pytest.importorskip("numba")
numba_loop = pytest.importorskip("benchmarks.numba_loop")

Z = 4.0  # two-sided ~6e-5 per comparison under the null: with ~70 comparisons, ~0.5% in all
N_RUNS, EPISODES, TEACHER_EPISODES = 30, 100, 300
AXES = {"rho": [0.6, 1.0], "omega": [0.6, 1.0]}
NAMES = ["mean_return", "success", "length", "advised_share"] + [f"share_T{i}" for i in range(5)]


def _summaries(ret, success, length, advised):
    """Per run: mean return, success rate, mean length, advised share, each teacher's share."""
    advised = np.asarray(advised, float)
    total = advised.sum()
    shares = advised.sum(axis=0) / total if total else np.zeros(advised.shape[1])
    return [np.mean(ret), np.mean(success), np.mean(length), total / np.sum(length), *shares]


def _per_run(metrics):
    """(configs, runs, statistics) from arrays of shape (configs, runs, episodes[, teachers])."""
    keys = ("return", "success", "length", "advised")
    return np.array(
        [[_summaries(*(metrics[k][c, i] for k in keys)) for i in range(N_RUNS)] for c in range(4)]
    )


def _engine(experiment):
    base = (mtjax.drift_run if experiment == "drift" else mtjax.bias_run)(n_episodes=EPISODES)
    profiles = mtjax.drift_specialists() if experiment == "drift" else mtjax.bias_profiles()
    r = mtjax.run_grid(
        base,
        AXES,
        seeds=N_RUNS,
        teachers=profiles,
        teacher_episodes=TEACHER_EPISODES,
        per_run_teachers=True,
    )
    return _per_run(r.metrics)


def _numba(experiment):
    """The same grid, configuration-major like the engine's (ω varies fastest)."""
    configs = [(r, o) for r in AXES["rho"] for o in AXES["omega"]]
    rho = np.repeat([c[0] for c in configs], N_RUNS)
    omega = np.repeat([c[1] for c in configs], N_RUNS)
    teacher_q = numba_loop.train_teachers(experiment, 7, TEACHER_EPISODES, sets=len(rho))
    out = numba_loop.study(experiment, teacher_q, rho, omega, seed=7, episodes=EPISODES)
    shape = (len(configs), N_RUNS, EPISODES)
    return _per_run({k: v.reshape(shape + v.shape[2:]) for k, v in out.items()})


@pytest.mark.slow
@pytest.mark.parametrize("experiment", ["drift", "bias"])
def test_engine_and_numba_peer_agree(experiment):
    a, b = _engine(experiment), _numba(experiment)
    bad = []
    for c, (x, y) in enumerate(zip(a, b, strict=True)):
        se = np.sqrt(x.var(axis=0, ddof=1) / N_RUNS + y.var(axis=0, ddof=1) / N_RUNS)
        bound = Z * se + 1e-9
        gap = np.abs(x.mean(axis=0) - y.mean(axis=0))
        bad += [
            f"config {c} {n}: {p:.4g} vs {q:.4g} (bound {z:.3g})"
            for n, p, q, g, z in zip(NAMES, x.mean(0), y.mean(0), gap, bound, strict=True)
            if g > z
        ]
    assert not bad, bad
    # the advised share is ρ up to sampling noise in the peer (a fact, not only an agreement)
    for c, rho in enumerate(np.repeat(AXES["rho"], len(AXES["omega"]))):
        steps = b[c, :, 2].sum() * EPISODES
        assert abs(b[c, :, 3].mean() - rho) < Z * np.sqrt(rho * (1 - rho) / steps) + 1e-9


@pytest.mark.parametrize(("experiment", "sigma"), [("bias", 0.0), ("drift", 0.0), ("drift", 0.5)])
def test_numba_peer_is_deterministic_across_thread_counts(experiment, sigma):
    threads = min(2, numba.config.NUMBA_NUM_THREADS)
    teacher_q = numba_loop.train_teachers(experiment, 3, 50)
    rho = np.linspace(0.2, 1.0, 6)

    def study(rho):
        return numba_loop.study(experiment, teacher_q, rho, 0.8, sigma, seed=3, episodes=30)

    results = []
    for n in dict.fromkeys((1, threads)):
        numba.set_num_threads(n)
        try:
            results.append(study(rho))
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for out in [*results[1:], study(rho)]:
        for k, v in results[0].items():
            np.testing.assert_array_equal(v, out[k], err_msg=k)
    # a run's stream is its own: the first three runs alone give the same records
    for k, v in study(rho[:3]).items():
        np.testing.assert_array_equal(v, results[0][k][:3], err_msg=k)
