"""The study's default run params and the experiments built from them.

These defaults are the library's; the command line's are ``conf/`` (``env/``, ``agent/``,
``selection/``, ``exp/``). ``tests/test_presets.py`` checks that ``+exp=drift`` and ``+exp=bias``
compose into :func:`drift_run` and :func:`bias_run` field by field.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from mtjax.core.advice import AdviceParams, advice_params
from mtjax.core.env import STANDARD_PROFILE, EnvParams, reward_profile
from mtjax.core.qlearning import AgentParams, agent_params
from mtjax.core.selection import SelectionParams, selection_params
from mtjax.core.teachers import BIAS_GOAL, DRIFT_GOALS
from mtjax.engine.rollout import RunParams


def run_params(
    *,
    goals=DRIFT_GOALS,
    drift_interval: int = 10,
    n_episodes: int = 1000,
    height: int = 10,
    width: int = 10,
    max_steps: int = 100,
    random_start: bool = True,
    start=(0, 0),
    reward=STANDARD_PROFILE,
    agent: AgentParams | None = None,
    advice: AdviceParams | None = None,
    selection: SelectionParams | None = None,
) -> RunParams:
    """Builds the params of one run; every default is the study's.

    Args:
      goals: the drift sequence of (row, col) goals; one goal means no drift.
      drift_interval: τ, episodes per goal.
      n_episodes: episodes in the run.
      height, width, max_steps: the grid and the episode limit.
      random_start: uniform start over all cells but the goal; False uses ``start``.
      start: the fixed start cell.
      reward: the learner's (r_goal, r_step, r_timeout).
      agent: Q-learning settings (default :func:`mtjax.core.qlearning.agent_params`).
      advice: ρ, ω, σ (default :func:`mtjax.core.advice.advice_params`).
      selection: the teacher-selection rule (default goal similarity).

    Returns:
      The run params.
    """
    goals = np.asarray(goals, np.int32).reshape(-1, 2)  # cut on the host: no program
    env = EnvParams(
        goal=jnp.asarray(goals[0]),
        start=jnp.asarray(start, jnp.int32),
        reward=reward_profile(*reward),
        height=height,
        width=width,
        max_steps=max_steps,
        random_start=jnp.asarray(bool(random_start)),
    )
    return RunParams(
        env=env,
        agent=agent if agent is not None else agent_params(),
        advice=advice if advice is not None else advice_params(),
        selection=selection if selection is not None else selection_params("goal"),
        goals=jnp.asarray(goals),
        drift_interval=jnp.asarray(drift_interval, jnp.int32),
        n_episodes=n_episodes,
    )


def drift_run(**overrides) -> RunParams:
    """Goal-similarity student under drift among the five drift goals."""
    return run_params(**overrides)


def bias_run(**overrides) -> RunParams:
    """Cumulative-reward student, static goal (9, 9)."""
    overrides.setdefault("selection", selection_params("cumulative"))
    return run_params(goals=[BIAS_GOAL], **overrides)
