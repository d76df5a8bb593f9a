"""mtjax: multi-teacher tabular Q-learning studies as one vectorised, compiled JAX program.

The names below are the notebook API; each is a pure function or a params builder, unbatched
unless it says otherwise (``run_grid`` batches). Each is imported at its first use
(``mtjax.run_grid``, ``from mtjax import run_grid``), so that ``import mtjax`` alone, which every
module of the package implies, loads nothing: the command line starts its analysis workers
first (:mod:`mtjax.sweep`).
"""

from __future__ import annotations

import importlib

_API = {
    "mtjax.core.advice": (
        "Advice",
        "AdviceInputs",
        "AdviceParams",
        "Advised",
        "advice_params",
        "advise",
        "perceived_goal",
    ),
    "mtjax.core.credit": (
        "Credit",
        "CreditInputs",
        "Scores",
        "credit",
    ),
    "mtjax.core.env": (
        "EnvParams",
        "EnvState",
        "RewardProfile",
        "reset",
        "reward_profile",
        "step",
    ),
    "mtjax.core.qlearning": (
        "AgentParams",
        "agent_params",
        "epsilon",
        "epsilon_greedy",
        "greedy",
        "q_update",
    ),
    "mtjax.core.selection": (
        "RULES",
        "Selection",
        "SelectionInputs",
        "SelectionParams",
        "argmax_rule",
        "select",
        "selection_params",
    ),
    "mtjax.core.teachers": (
        "TeacherProfiles",
        "Teachers",
        "bias_profiles",
        "drift_specialists",
        "teacher_profiles",
    ),
    "mtjax.engine.devices": ("whole_loops",),
    "mtjax.engine.grid": (
        "AXES",
        "product",
        "run_key",
    ),
    "mtjax.engine.presets": (
        "bias_run",
        "drift_run",
        "run_params",
    ),
    "mtjax.engine.results": ("GridResult",),
    "mtjax.engine.rollout": (
        "EpisodeMetrics",
        "RunParams",
        "RunState",
        "episode",
        "run",
        "run_episodes",
    ),
    "mtjax.engine.stream": (
        "Streamed",
        "stream_grid",
    ),
    "mtjax.engine.study": ("run_grid",),
    "mtjax.engine.training": ("train_teachers",),
}
_MODULE_OF = {name: module for module, names in _API.items() for name in names}

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str):
    if name not in _MODULE_OF:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_MODULE_OF[name]), name)
    globals()[name] = value  # later uses find it at once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
