"""The benchmark's NumPy sample covers the grid it is compared with."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.bench import spread


@pytest.mark.parametrize("n, runs", [(25, 25), (25, 7), (6, 20), (1, 3)])
def test_spread_visits_configurations_evenly(n, runs):
    picks = spread(n, runs, np.random.default_rng(0))
    counts = np.bincount(picks, minlength=n)
    assert picks.shape == (runs,)
    assert counts.max() - counts.min() <= 1  # no configuration twice before all once
    assert counts.sum() == runs and counts.max() == -(-runs // n)
