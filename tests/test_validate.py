"""Every check of user input, table-driven, through the public API (run_grid)."""

from __future__ import annotations

import errno
import math
import os
import pickle
import signal

import numpy as np
import pytest

import mtjax
from mtjax.core.errors import ConfigError, Interrupted, NumericalError, ResourceError, StorageError
from mtjax.engine.validate import check_finite

BASE = dict(seeds=1, teacher_episodes=1)

# (axes, key named in the message)
BAD_AXES = [
    ({"rho": [1.5]}, "advice.rho"),
    ({"rho": [-0.1]}, "advice.rho"),
    ({"omega": [2.0]}, "advice.omega"),
    ({"omega": ["high"]}, "advice.omega"),
    ({"sigma": [-1.0]}, "advice.sigma"),
    ({"sigma": [math.nan]}, "advice.sigma"),
    ({"drift_interval": [0]}, "env.drift_interval"),
    ({"drift_interval": [2.5]}, "env.drift_interval"),
    ({"alpha": [0.0]}, "agent.alpha"),
    ({"gamma": [1.1]}, "agent.gamma"),
    ({"eps_decay": [0.0]}, "agent.eps_decay"),
    ({"r_goal": [math.inf]}, "env.reward.goal"),
    ({"temperature": [0.0]}, "selection.temperature"),
    ({"rho": []}, "advice.rho"),
    ({"rho": 0.5}, "advice.rho"),
    ({"speed": [1.0]}, "speed"),
]


@pytest.mark.parametrize(("axes", "key"), BAD_AXES)
def test_bad_axis_values_are_named(axes, key):
    with pytest.raises(ConfigError) as err:
        mtjax.run_grid(mtjax.drift_run(n_episodes=1), axes, **BASE)
    assert err.value.key == key
    assert key in str(err.value) and "allowed" in str(err.value)


BAD_PARAMS = [
    (dict(height=1, width=1, goals=[(0, 0)]), "env.height × env.width"),
    (dict(height=0), "env.height"),
    (dict(max_steps=0), "env.max_steps"),
    (dict(n_episodes=0), "runs.episodes"),
    (dict(goals=[(10, 0)]), "env.goals[0]"),
    (dict(goals=[(0, -1)]), "env.goals[0]"),
    (dict(random_start=False, start=(3, 12)), "env.start"),
    (dict(random_start=False, start=(0, 0)), "env.start"),  # (0, 0) is a drift goal
    (dict(drift_interval=0), "env.drift_interval"),
    (dict(reward=(10.0, math.nan, -10.0)), "env.reward.step"),
    (dict(agent=mtjax.agent_params(gamma=-0.5)), "agent.gamma"),
    (dict(advice=mtjax.advice_params(rho=3.0)), "advice.rho"),
]


@pytest.mark.parametrize(("overrides", "key"), BAD_PARAMS)
def test_bad_run_params_are_named(overrides, key):
    with pytest.raises(ConfigError) as err:
        mtjax.run_grid(mtjax.run_params(**overrides), **BASE)
    assert err.value.key == key


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        (dict(seeds=0), "runs.seeds"),
        (dict(seeds=1.5), "runs.seeds"),
        (dict(teacher_episodes=0), "teachers.episodes"),
        (dict(chunk=0), "runs.chunk"),
        (dict(block=-2), "runs.block"),
    ],
)
def test_bad_counts_are_named(kwargs, key):
    with pytest.raises(ConfigError) as err:
        mtjax.run_grid(mtjax.drift_run(n_episodes=1), **{**BASE, **kwargs})
    assert err.value.key == key


def _profiles(**changes):
    spec = dict(goals=[(9, 9), (0, 0)], rewards=[(10, -0.1, -10)] * 2)
    spec.update(changes)
    return mtjax.teacher_profiles(**spec)


@pytest.mark.parametrize(
    ("profiles", "key"),
    [
        (_profiles(goals=[(9, 9), (0, 10)]), "teachers[1].goal"),
        (_profiles(rewards=[(10, -0.1, -10), (math.inf, -0.1, -10)]), "teachers[1].reward.goal"),
        (_profiles(eps_start=[0.2, 1.5]), "teachers[1].eps_start"),
        (_profiles(random_start=False, starts=[(0, 0), (11, 0)]), "teachers[1].start"),
    ],
)
def test_bad_teacher_profiles_are_named(profiles, key):
    with pytest.raises(ConfigError) as err:
        mtjax.run_grid(mtjax.drift_run(n_episodes=1), teachers=profiles, **BASE)
    assert err.value.key == key


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        (dict(eps_start=[0.2, 0.2, 0.2]), "teachers.eps_start"),
        (dict(rewards=[(10, -0.1, -10)]), "teachers.rewards"),
        (dict(starts=[(0, 0)]), "teachers.starts"),
        (dict(names=("a",)), "teachers.names"),
    ],
)
def test_inconsistent_teacher_profile_lengths_are_rejected(changes, key):
    with pytest.raises(ConfigError) as err:
        _profiles(**changes)
    assert err.value.key == key


def test_valid_edges_pass():
    """The ends of every closed range are allowed (ρ = ω = 0 and 1, σ = 0)."""
    result = mtjax.run_grid(
        mtjax.drift_run(n_episodes=2, max_steps=3),
        {"rho": [0.0, 1.0], "omega": [0.0, 1.0], "sigma": [0.0]},
        teachers=_profiles(),
        **BASE,
    )
    assert result.metrics["return"].shape == (4, 1, 2)


def test_non_finite_runs_are_reported_with_their_configuration():
    base = mtjax.run_params(n_episodes=50, reward=(3e38, 3e38, -3e38))
    result = mtjax.run_grid(base, {"gamma": [0.9]}, seeds=2)
    assert not result.finite.any()
    with pytest.raises(NumericalError, match=r"gamma=0\.9"):
        check_finite(result.finite, result.configs, "drift")


def test_finite_runs_pass_the_check():
    result = mtjax.run_grid(mtjax.run_params(n_episodes=3), seeds=2)
    assert result.finite.all()
    check_finite(result.finite, result.configs)
    assert np.isfinite(result.metrics["return"]).all()


@pytest.mark.parametrize(
    "err",
    [
        ConfigError("advice.rho", 1.5, "a number in [0, 1]"),
        ResourceError("runs.seeds", 10**10, "needs 9 TB of memory; this machine has 24 GB"),
        StorageError("/out/runs.csv", OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))),
        Interrupted(signal.SIGTERM),
    ],
    ids=lambda e: type(e).__name__,
)
def test_errors_survive_pickling(err):
    """A launcher that runs a job in another process (joblib, submitit) pickles its error."""
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is type(err)
    assert str(back) == str(err)
    assert back.args == err.args
