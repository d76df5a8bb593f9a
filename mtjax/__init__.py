"""mtjax: multi-teacher tabular Q-learning studies as one vectorised, compiled JAX program.

The names below are the notebook API; each is a pure function or a params builder, unbatched
unless it says otherwise (``run_grid`` batches).
"""

from mtjax.core.advice import (
    Advice,
    AdviceInputs,
    AdviceParams,
    Advised,
    advice_params,
    advise,
    perceived_goal,
)
from mtjax.core.credit import Credit, CreditInputs, Scores, credit
from mtjax.core.env import EnvParams, EnvState, RewardProfile, reset, reward_profile, step
from mtjax.core.qlearning import (
    AgentParams,
    agent_params,
    epsilon,
    epsilon_greedy,
    greedy,
    q_update,
)
from mtjax.core.selection import (
    RULES,
    Selection,
    SelectionInputs,
    SelectionParams,
    argmax_rule,
    select,
    selection_params,
)
from mtjax.core.teachers import (
    TeacherProfiles,
    Teachers,
    bias_profiles,
    drift_specialists,
    teacher_profiles,
)
from mtjax.engine.devices import whole_loops
from mtjax.engine.grid import AXES, product, run_key
from mtjax.engine.presets import bias_run, drift_run, run_params
from mtjax.engine.results import GridResult
from mtjax.engine.rollout import EpisodeMetrics, RunParams, RunState, episode, run, run_episodes
from mtjax.engine.stream import Streamed, stream_grid
from mtjax.engine.study import run_grid
from mtjax.engine.training import train_teachers

__all__ = [
    "AXES",
    "RULES",
    "Advice",
    "AdviceInputs",
    "AdviceParams",
    "Advised",
    "Credit",
    "CreditInputs",
    "AgentParams",
    "EnvParams",
    "EnvState",
    "EpisodeMetrics",
    "GridResult",
    "RewardProfile",
    "RunParams",
    "RunState",
    "Scores",
    "Selection",
    "SelectionInputs",
    "SelectionParams",
    "Streamed",
    "TeacherProfiles",
    "Teachers",
    "advice_params",
    "advise",
    "agent_params",
    "argmax_rule",
    "bias_profiles",
    "bias_run",
    "credit",
    "drift_run",
    "drift_specialists",
    "episode",
    "epsilon",
    "epsilon_greedy",
    "greedy",
    "perceived_goal",
    "product",
    "q_update",
    "reset",
    "reward_profile",
    "run",
    "run_episodes",
    "run_grid",
    "run_key",
    "run_params",
    "select",
    "selection_params",
    "step",
    "stream_grid",
    "teacher_profiles",
    "train_teachers",
    "whole_loops",
]
