"""Teacher training: Q-learning alone, vmapped over teachers, once per experiment or per run."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from mtjax.core.advice import advice_params
from mtjax.core.selection import selection_params
from mtjax.core.teachers import TeacherProfiles, Teachers
from mtjax.core.types import PRNGKey, replace
from mtjax.engine.programs import stored
from mtjax.engine.rollout import RunParams, run

PER_RUN_TEACHER_TAG = 0xFFFFFFFF  # folded into a run key for its own teachers; no episode has it


def train_teachers(
    key: PRNGKey, profiles: TeacherProfiles, base: RunParams, episodes: int = 1000
) -> Teachers:
    """Trains every teacher by Q-learning alone, vmapped over teachers.

    Teacher ``i`` learns from ``fold_in(key, i)`` on the grid, agent settings and schedule of
    ``base``, with its own goal, start rule, reward profile and ε_0.

    Args:
      key: the teachers' key (one per experiment, or one per run).
      profiles: how each teacher trains.
      base: grid size, max steps, α, γ and the ε floor and decay.
      episodes: training episodes per teacher.

    Returns:
      The trained teachers.
    """

    def one(i, goal, start, reward, eps0):
        env = replace(
            base.env, goal=goal, start=start, reward=reward, random_start=profiles.random_start
        )
        params = replace(
            base,
            env=env,
            agent=replace(base.agent, eps_start=eps0),
            goals=goal[None],
            n_episodes=episodes,
        )
        state, _ = run(jax.random.fold_in(key, i), params, None)
        return state.q

    ids = jnp.arange(profiles.n_teachers)
    q = jax.vmap(one)(ids, profiles.goal, profiles.start, profiles.reward, profiles.eps_start)
    return Teachers(q=q, goal=profiles.goal, reward=profiles.reward)


def train_shared(key: PRNGKey, profiles: TeacherProfiles, base: RunParams, episodes: int):
    """Compiled :func:`train_teachers` (one teacher set for an experiment).

    Teachers learn alone, each on its own goal, for ``episodes``, and their names are labels,
    so ``base``'s advice and selection settings, drift sequence and run length and the
    profiles' names are set aside before the call: experiments that differ only there (a sweep
    over selection rules or advice strategies, runs of other lengths) share one traced and
    compiled program.
    """
    first = jnp.asarray(np.asarray(base.goals)[:1])  # cut on the host: no program
    alone = replace(
        base,
        advice=advice_params(),
        selection=selection_params(),
        goals=first,
        n_episodes=episodes,
    )
    return _train_shared(key, replace(profiles, names=()), alone, episodes=episodes)


@stored(jax.jit, static_argnames=("episodes",))  # a warm run reads it back untraced (programs)
def _train_shared(key: PRNGKey, profiles: TeacherProfiles, base: RunParams, episodes: int):
    return train_teachers(key, profiles, base, episodes)


def train_per_run(keys, profiles: TeacherProfiles, params: RunParams, episodes: int):
    """Compiled :func:`train_teachers` of every run from its own key (leading run axis). The
    teachers train for ``episodes``, so the runs' own length is set aside before the call, as in
    :func:`train_shared`: runs of other lengths share the program."""
    return _train_per_run(keys, profiles, replace(params, n_episodes=episodes), episodes=episodes)


@functools.partial(jax.jit, static_argnames=("episodes",))
def _train_per_run(keys, profiles: TeacherProfiles, params: RunParams, episodes: int):
    def one(key, p):
        return train_teachers(jax.random.fold_in(key, PER_RUN_TEACHER_TAG), profiles, p, episodes)

    return jax.vmap(one)(keys, params)
