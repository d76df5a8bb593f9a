"""Compiling a grid's step loops ahead (mtjax.engine.study.compile_ahead): the run that follows
compiles nothing and gives the same results, and a study compiles its next experiment in the
background without counting those compiles as the running experiment's."""

from __future__ import annotations

import threading

import jax
import numpy as np

import mtjax
from mtjax.cli import pipeline
from mtjax.engine.study import compile_ahead

BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"  # one per XLA compile
AXES = {"rho": [0.3, 1.0], "omega": [0.5, 1.0]}


def compiles_while(fn) -> tuple[object, list[str]]:
    """``fn()`` and the compile events this thread saw meanwhile."""
    seen, mine = [], threading.get_ident()

    def listen(event: str, duration: float, **_) -> None:
        if threading.get_ident() == mine and "compil" in event:
            seen.append(event)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        return fn(), seen
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)


def test_a_grid_compiled_ahead_runs_without_compiling_and_the_same():
    base = mtjax.bias_run(n_episodes=12, max_steps=40)
    kw = dict(seeds=3, seed=7, teachers=mtjax.bias_profiles(), teacher_episodes=30, chunk=5)
    before = mtjax.run_grid(base, AXES, **{**kw, "chunk": 4})  # other programs: not ahead
    compile_ahead(base, AXES, **kw)
    after, seen = compiles_while(lambda: mtjax.run_grid(base, AXES, **kw))
    assert BACKEND_COMPILE not in seen  # every step loop was ready (chunks of 5 and the last 2)
    for name, values in before.metrics.items():
        np.testing.assert_array_equal(after.metrics[name], values, err_msg=name)


def test_compile_clock_counts_its_own_thread_only():
    f = jax.jit(lambda x: x * 3.0 + 1.0)
    with pipeline.compile_clock() as spent:
        other = threading.Thread(target=lambda: f(np.ones(7, np.float32)).block_until_ready())
        other.start()
        other.join()
    assert spent == []
    with pipeline.compile_clock() as spent:
        f(np.ones(9, np.float32)).block_until_ready()
    assert sum(spent) > 0
