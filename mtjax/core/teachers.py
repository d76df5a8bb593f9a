"""Teachers: the profiles they train under, the trained tables the student sees, presets.

Training them is the engine's (:mod:`mtjax.engine.training`): it plays Q-learning runs.

The presets here are the library's teacher tables; the command line's are
``conf/teachers/<name>.yaml``, one per entry of :data:`TEACHER_PRESETS` (``none``: no teachers).
``tests/test_presets.py`` checks the two value by value, so neither can change alone.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from mtjax.core.env import STANDARD_PROFILE, RewardProfile
from mtjax.core.errors import ConfigError
from mtjax.core.types import Array, pytree_dataclass, static_field


@pytree_dataclass
class TeacherProfiles:
    """How each teacher trains: its goal, start, reward profile and ε_0 (leading axis: teacher)."""

    goal: Array  # (n_teachers, 2) int32
    start: Array  # (n_teachers, 2) int32; used only when random_start is False
    reward: RewardProfile  # leaves (n_teachers,) float32
    eps_start: Array  # (n_teachers,) float32
    random_start: Array | bool = True  # () bool, for every teacher (a leaf: see EnvParams)
    names: tuple[str, ...] = static_field(())

    @property
    def n_teachers(self) -> int:
        return self.goal.shape[0]


@pytree_dataclass
class Teachers:
    """Trained teachers as the student sees them (leading axis: teacher)."""

    q: Array  # (n_teachers, n_states, n_actions) float32
    goal: Array  # (n_teachers, 2) int32
    reward: RewardProfile  # leaves (n_teachers,) float32, for crediting in a teacher's own terms


def teacher_profiles(
    goals,
    rewards,
    *,
    starts=None,
    eps_start=None,
    random_start: bool = True,
    names: tuple[str, ...] = (),
    default_eps: float = 0.2,
) -> TeacherProfiles:
    """Builds :class:`TeacherProfiles` from plain lists.

    Args:
      goals: n (row, col) goals.
      rewards: n (r_goal, r_step, r_timeout) triples.
      starts: n (row, col) starts, used when ``random_start`` is False.
      eps_start: n values of ε_0 (default ``default_eps`` each).
      random_start: draw each episode's start uniformly instead of using ``starts``.
      names: display names.
      default_eps: ε_0 where ``eps_start`` is not given.

    Returns:
      The profiles.
    """
    n = len(goals)
    starts = [(0, 0)] * n if starts is None else starts
    eps_start = [default_eps] * n if eps_start is None else eps_start
    lists = {"rewards": rewards, "starts": starts, "eps_start": eps_start}
    for key, values in lists.items():
        if len(values) != n:
            raise ConfigError(f"teachers.{key}", len(values), f"{n} entries, one per goal")
    if names and len(names) != n:
        raise ConfigError("teachers.names", len(names), f"{n} entries, one per goal")
    rewards = np.asarray(rewards, np.float32).reshape(n, 3)  # cut on the host: no programs
    return TeacherProfiles(
        goal=jnp.asarray(np.asarray(goals, np.int32).reshape(n, 2)),
        start=jnp.asarray(np.asarray(starts, np.int32).reshape(n, 2)),
        reward=RewardProfile(
            goal=jnp.asarray(rewards[:, 0]),
            step=jnp.asarray(rewards[:, 1]),
            timeout=jnp.asarray(rewards[:, 2]),
        ),
        eps_start=jnp.asarray(np.asarray(eps_start, np.float32).reshape(n)),
        random_start=jnp.asarray(bool(random_start)),
        names=tuple(names) or tuple(f"T{i}" for i in range(n)),
    )


DRIFT_GOALS = ((0, 0), (0, 9), (9, 0), (9, 9), (5, 5))
BIAS_GOAL = (9, 9)  # the bias experiment's one fixed goal


def drift_specialists() -> TeacherProfiles:
    """Five specialists, one per drift goal, standard profile, random starts."""
    names = tuple(f"T{i} goal {g}" for i, g in enumerate(DRIFT_GOALS))
    return teacher_profiles(DRIFT_GOALS, [STANDARD_PROFILE] * 5, names=names)


def bias_profiles() -> TeacherProfiles:
    """Five teachers of goal (9, 9) with different rewards, fixed starts and ε_0."""
    return teacher_profiles(
        [BIAS_GOAL] * 5,
        [(100, -0.1, -10), (10, -0.01, -10), (10, -0.1, -10), (10, -1.0, -10), (5, -0.05, -10)],
        starts=[(0, 0), (0, 2), (2, 0), (3, 3), (1, 1)],
        eps_start=[0.10, 0.15, 0.20, 0.25, 0.30],
        random_start=False,
        names=(
            "T0 high reward",
            "T1 low penalty",
            "T2 balanced",
            "T3 high penalty",
            "T4 conservative",
        ),
    )


TEACHER_PRESETS = {"drift_specialists": drift_specialists, "bias_profiles": bias_profiles}
