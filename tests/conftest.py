"""Suite-wide settings and helpers.

Nothing a test runs writes to the home directory: JAX's compile cache and matplotlib's font
cache live under the system's temporary directory (below). Every test runs with JAX's
key-reuse checker on, so a kernel that consumes one key twice fails wherever it is exercised.
Statistical assertions derive their bounds from the sample size with :func:`binomial_bound`.
"""

from __future__ import annotations

import functools
import math
import os
import tempfile
from pathlib import Path

# Before JAX or matplotlib is imported: their caches go to a directory under the system's
# temporary directory (MTJAX_TEST_CACHE_DIR to choose another), never to the home directory.
# JAX reads JAX_COMPILATION_CACHE_DIR when it is imported, mtjax.engine.compile_cache lets it
# win over runs.compile_cache, and command-line runs in subprocesses inherit it. The directory
# outlives the session on purpose: the suite's programs take most of its time to compile, and a
# rerun loads them instead (a cache entry is keyed by the program and JAX's version, so a
# changed kernel compiles afresh; deleting the directory at any time is safe).
SCRATCH = Path(
    os.environ.get("MTJAX_TEST_CACHE_DIR")
    or Path(tempfile.gettempdir()) / f"mtjax-tests-{os.getuid()}"
)
SCRATCH.mkdir(mode=0o700, parents=True, exist_ok=True)
os.environ["JAX_COMPILATION_CACHE_DIR"] = str(SCRATCH / "xla")
os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"  # the suite's programs are small
os.environ["MPLCONFIGDIR"] = str(SCRATCH / "matplotlib")
# Command-line runs in subprocesses do their analysis in their own process: with every core
# busy running tests, a server importing the analysis for each run would only cost time. The
# tests of the workers, and the command-line runs that exercise them, ask for two.
os.environ.setdefault("MTJAX_ANALYSIS_WORKERS", "0")

import jax  # noqa: E402
import pytest  # noqa: E402

import mtjax  # noqa: E402
from mtjax.engine.devices import whole_loops  # noqa: E402
from mtjax.engine.execute import experiment_keys  # noqa: E402
from mtjax.engine.training import train_shared  # noqa: E402

whole_loops()  # before the first compile: the engine's CPU path (test_sharding runs the other)
jax.config.update("jax_debug_key_reuse", True)
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])


@pytest.hookimpl(tryfirst=True)  # before -m deselects
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Every end-to-end test (``e2e``) is ``slow`` too, so ``-m "not slow"`` leaves it out."""
    for item in items:
        if item.get_closest_marker("e2e"):
            item.add_marker(pytest.mark.slow)


Z = 5.0  # z-score of every statistical bound: a false failure has probability below 1e-6


def binomial_bound(n: int, p: float, z: float = Z) -> tuple[float, float]:
    """``p ± z·sqrt(p(1−p)/n)``: where the share of successes in ``n`` Bernoulli(p) trials lies.

    Args:
      n: number of trials.
      p: success probability.
      z: half-width in standard errors.

    Returns:
      ``(low, high)`` bounds of the observed share.
    """
    half = z * math.sqrt(p * (1.0 - p) / n)
    return p - half, p + half


def assert_share(successes: int, n: int, p: float, z: float = Z) -> None:
    """Asserts that ``successes / n`` lies within :func:`binomial_bound` of ``p``."""
    low, high = binomial_bound(n, p, z)
    share = successes / n
    assert low <= share <= high, f"share {share:.4f} of n={n} outside [{low:.4f}, {high:.4f}]"


# --- shared drift setup: one compiled teacher training and one compiled run for several files ---

DRIFT_SEED = 7  # the experiment seed of the shared drift teachers
DRIFT_EPISODES = 20  # episodes per student run in the drift tests
TEACHER_EPISODES = 1000  # the study's teacher training length


def drift_base():
    """Default drift run params, shortened to ``DRIFT_EPISODES`` episodes."""
    return mtjax.drift_run(n_episodes=DRIFT_EPISODES)


@functools.cache
def drift_teachers():
    """The five drift specialists as ``run_grid(seed=DRIFT_SEED)`` trains them."""
    _, teachers_root = experiment_keys(DRIFT_SEED)
    return train_shared(teachers_root, mtjax.drift_specialists(), drift_base(), TEACHER_EPISODES)
