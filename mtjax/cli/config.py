"""From the Hydra config to typed experiments: the schema of ``conf/`` and the one conversion.

:func:`build_experiments` is the only place where a DictConfig becomes params; nothing below it
sees Hydra. The dataclasses here are the structured-config schema of ``conf/config.yaml``
(registered by :func:`register_schema`), so Hydra rejects unknown keys and wrong types before any
of this runs. ``docs/CONFIG.md`` documents every key.
"""

from __future__ import annotations

import dataclasses
import math
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from mtjax.analysis.info import ExperimentInfo
from mtjax.core.advice import ASK_THRESHOLD, STRATEGIES, THRESHOLD, advice_params
from mtjax.core.qlearning import agent_params
from mtjax.core.selection import RULES, selection_params
from mtjax.core.teachers import DRIFT_GOALS, TeacherProfiles, teacher_profiles
from mtjax.engine.metrics import COUNTER_NAMES, COUNTERS, share_column
from mtjax.engine.presets import run_params
from mtjax.engine.rollout import RunParams
from mtjax.engine.study import shard_block
from mtjax.engine.validate import (
    ConfigError,
    check_axes,
    check_counts,
    check_run_params,
    check_shard,
    check_teachers,
)

# The advising strategies' sweepable numbers and their defaults (SPEC.md, "Advising strategies").
STRATEGY_AXES = {"budget": math.inf, "threshold": THRESHOLD, "ask_threshold": ASK_THRESHOLD}
CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
SCHEMA = "schema"
COMPOSITE_KEYS = ("exp", "parts", "experiment")  # a composite's own, not passed on to its parts
# Columns of summary.csv a sweep may optimise (report.objective), besides share_T<i>/advised_T<i>
# and the counters of mtjax.engine.metrics with their shares.
OBJECTIVES = (
    "mean_return",
    "std_return",
    "success_rate",
    "std_success",
    "mean_length",
    "recovery_episodes",
    "advised_share",
    "selection_diversity",
    "steps",
    "advised",
    "n_runs",
)
OBJECTIVE_OVER = ("best", "mean")


@dataclass
class RewardConf:
    goal: float = 10.0
    step: float = -0.1
    timeout: float = -10.0


@dataclass
class EnvConf:
    height: int = 10
    width: int = 10
    max_steps: int = 100
    goals: list[list[int]] = field(default_factory=lambda: [list(g) for g in DRIFT_GOALS])
    drift_interval: int = 10
    random_start: bool = True
    start: list[int] = field(default_factory=lambda: [0, 0])
    reward: RewardConf = field(default_factory=RewardConf)


@dataclass
class AgentConf:
    alpha: float = 0.1
    gamma: float = 0.9
    eps_start: float = 0.2
    eps_final: float = 0.01
    eps_decay: float = 0.995
    random_ties: bool = True
    bootstrap_timeout: bool = False


@dataclass
class TeacherConf:
    name: str = ""
    goal: list[int] = field(default_factory=lambda: [9, 9])
    reward: RewardConf = field(default_factory=RewardConf)
    start: list[int] = field(default_factory=lambda: [0, 0])
    eps_start: float = 0.2


@dataclass
class TeachersConf:
    name: str = "none"
    profiles: list[TeacherConf] = field(default_factory=list)
    random_start: bool = True
    episodes: int = 1000
    per_run: bool = False


@dataclass
class AdviceConf:
    rho: list[float] = field(default_factory=lambda: [0.2, 0.4, 0.6, 0.8, 1.0])
    omega: list[float] = field(default_factory=lambda: [0.2, 0.4, 0.6, 0.8, 1.0])
    sigma: list[float] = field(default_factory=lambda: [0.0])
    sigma_per_episode: bool = False
    strategy: str = "always"
    budget: list[float] = field(default_factory=lambda: [math.inf])
    threshold: list[float] = field(default_factory=lambda: [THRESHOLD])
    ask_threshold: list[float] = field(default_factory=lambda: [ASK_THRESHOLD])


@dataclass
class SelectionConf:
    rule: str = "goal"
    random_ties: bool = False
    credit_selected: bool = False
    temperature: float = 1.0
    ucb_c: float = 1.0
    risk_lambda: float = 1.0


@dataclass
class RunsConf:
    seeds: int = 50
    episodes: int = 1000
    seed: int = 0
    chunk: int | None = 250
    block: int | None = None
    checkpoint: bool = True
    fresh: bool = False
    compile_cache: str | None = "~/.cache/mtjax/xla"
    shards: int = 1
    shard: int = 0


@dataclass
class ReportConf:
    figures: bool = True
    audit: bool = False
    advising: bool = False  # the advising-strategies section and figures (+exp=advising)
    objective: str = "mean_return"
    objective_over: str = "best"


@dataclass
class Config:
    experiment: str = "custom"
    debug: bool = False
    parts: list[Any] = field(default_factory=list)
    env: EnvConf = field(default_factory=EnvConf)
    agent: AgentConf = field(default_factory=AgentConf)
    teachers: TeachersConf = field(default_factory=TeachersConf)
    advice: AdviceConf = field(default_factory=AdviceConf)
    selection: SelectionConf = field(default_factory=SelectionConf)
    runs: RunsConf = field(default_factory=RunsConf)
    report: ReportConf = field(default_factory=ReportConf)


def register_schema() -> None:
    """Stores :class:`Config` in Hydra's ConfigStore as ``schema`` (config.yaml's first default)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name=SCHEMA, node=Config)


@dataclass(frozen=True)
class ExperimentSpec:
    """One experiment as the pipeline runs it: typed params, the swept axes, how to run them.

    Attributes:
      name: the ``experiment`` column's value.
      base: params every run starts from.
      axes: the values one compiled program sweeps, by axis name (``rho``, ``omega``, ``sigma``).
      constants: key columns that are not swept (``experiment``, ``drift_interval``, and ρ, ω, σ
        for an experiment without teachers).
      teachers: the profiles teachers train from, or None for Q-learning alone.
      teacher_episodes: training episodes per teacher.
      per_run_teachers: train fresh teachers for every run.
      seeds: runs per configuration.
      seed: the experiment seed.
      chunk: episodes per compiled call (None: all).
      block: runs per compiled call (None: all).
      checkpoint: save progress after every chunk and resume from it.
      shards: the grid's blocks are split into this many disjoint shares (1: all in one job).
      shard: which share this job runs, in ``[0, shards)``.
      overrides: the Hydra overrides this experiment was composed with.
      config: its resolved config as plain containers.
    """

    name: str
    base: RunParams
    axes: dict[str, list[float]]
    constants: dict[str, Any]
    teachers: TeacherProfiles | None
    teacher_episodes: int
    per_run_teachers: bool
    seeds: int
    seed: int
    chunk: int | None
    block: int | None
    checkpoint: bool
    shards: int = 1
    shard: int = 0
    overrides: tuple[str, ...] = ()
    config: dict = dataclasses.field(default_factory=dict)

    @property
    def sharded(self) -> bool:
        return self.shards > 1

    @property
    def n_configs(self) -> int:
        return math.prod(len(values) for values in self.axes.values())

    @property
    def info(self) -> ExperimentInfo:
        """What the analysis needs to know about this experiment (it goes into ``meta.json``)."""
        t = self.teachers
        if t is None:
            return ExperimentInfo(self.name, self.constants["drift_interval"])
        values = {
            "r_goal": t.reward.goal,
            "r_step": t.reward.step,
            "r_timeout": t.reward.timeout,
            "eps_start": t.eps_start,
        }
        return ExperimentInfo(
            self.name,
            self.constants["drift_interval"],
            teachers=t.names,
            rewards={k: [round(float(x), 6) for x in np.asarray(v)] for k, v in values.items()},
            scored=self.base.selection.rule.reads_scores,
        )


def build_experiments(cfg: DictConfig, overrides: tuple[str, ...] = ()) -> list[ExperimentSpec]:
    """The experiments a config describes: itself, or each of its ``parts``.

    Args:
      cfg: a config composed from ``conf/`` (e.g. the one ``hydra.main`` passes).
      overrides: the overrides it was composed with (the command line's); each part of a
        composite experiment is composed from ``+exp=<part>`` plus these.

    Returns:
      One spec per experiment, in the order of ``parts``.

    Raises:
      ConfigError: if a value is outside what is allowed.
    """
    check_report(cfg.report)
    if not cfg.parts:
        return [_experiment(cfg, tuple(overrides))]
    return [_experiment(part, ov) for part, ov in compose_parts(cfg, tuple(overrides))]


def compose_parts(
    cfg: DictConfig, overrides: tuple[str, ...] = ()
) -> list[tuple[DictConfig, tuple[str, ...]]]:
    """Composes each part of a composite experiment, with the overrides it was composed from.

    A part is an experiment name (``drift``: composed as ``+exp=drift``) or a mapping
    ``{name, exp, overrides}``. Its overrides are ``+exp=<exp>``, then the command line's own
    (all but ``exp``, ``parts`` and ``experiment``), then the part's, then
    ``experiment=<name>``; a later override of a key replaces an earlier one, so a part's
    variant setting wins over the command line.

    Raises:
      ConfigError: if a part is malformed, names repeat, or a part has parts of its own.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register_schema()
    common = [o for o in overrides if _override_key(o) not in COMPOSITE_KEYS]
    parts = [_part(p, i) for i, p in enumerate(cfg.parts)]
    names = [name for name, _, _ in parts]
    if len(set(names)) < len(names):
        raise ConfigError("parts", names, "parts with distinct names")
    ready = GlobalHydra.instance().is_initialized()
    ctx = nullcontext() if ready else initialize_config_dir(str(CONF_DIR), version_base="1.3")
    out = []
    with ctx:
        for i, (name, exp, own) in enumerate(parts):
            ov = _merge([f"+exp={exp}", *common, *own, f"experiment={name}"])
            part = compose(config_name="config", overrides=list(ov))
            if part.parts:
                raise ConfigError(f"parts[{i}]", exp, "an experiment without parts of its own")
            out.append((part, ov))
    return out


def check_report(report: DictConfig) -> None:
    """``report.objective`` names a numeric column of summary.csv; ``objective_over`` is known.

    Raises:
      ConfigError: naming the key, the value and what is allowed.
    """
    name = str(report.objective)
    per_teacher = any(
        name.startswith(p) and name[len(p) :].isdigit() for p in ("share_T", "advised_T")
    )
    known = [*OBJECTIVES, *COUNTER_NAMES, *(share_column(c) for c in COUNTERS if c.share_of)]
    if name not in known and not per_teacher:
        allowed = f"a numeric column of summary.csv: one of {known}, share_T<i>"
        raise ConfigError("report.objective", name, allowed + " or advised_T<i>")
    if report.objective_over not in OBJECTIVE_OVER:
        raise ConfigError("report.objective_over", report.objective_over, "best or mean")


def _part(part: Any, i: int) -> tuple[str, str, tuple[str, ...]]:
    """``(name, exp, overrides)`` of one entry of ``parts``."""
    if isinstance(part, str):
        return part, part, ()
    if isinstance(part, DictConfig) and "exp" in part and set(part) <= {"name", "exp", "overrides"}:
        own = tuple(str(o) for o in part.get("overrides") or ())
        return str(part.get("name") or part.exp), str(part.exp), own
    allowed = "an experiment name or a mapping {name, exp, overrides: [key=value, ...]}"
    raise ConfigError(f"parts[{i}]", OmegaConf.to_container(part), allowed)


def _override_key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def _merge(overrides: list[str]) -> tuple[str, ...]:
    """Overrides with only the last one of each key kept, in their order."""
    kept: dict[str, str] = {}
    for o in overrides:
        kept.pop(_override_key(o), None)
        kept[_override_key(o)] = o
    return tuple(kept.values())


def _experiment(cfg: DictConfig, overrides: tuple[str, ...]) -> ExperimentSpec:
    env, runs, adv, t = cfg.env, cfg.runs, cfg.advice, cfg.teachers
    for name in ("rho", "omega", "sigma", *STRATEGY_AXES):
        if len(adv[name]) == 0:
            raise ConfigError(f"advice.{name}", [], "a non-empty list of numbers")
    if adv.strategy not in STRATEGIES:
        raise ConfigError("advice.strategy", adv.strategy, f"one of {list(STRATEGIES)}")
    if cfg.selection.rule not in RULES:
        raise ConfigError("selection.rule", cfg.selection.rule, f"one of {list(RULES)}")
    teachers = _teacher_profiles(t) if t.profiles else None
    base = run_params(
        goals=[list(g) for g in env.goals],
        drift_interval=env.drift_interval,
        n_episodes=runs.episodes,
        height=env.height,
        width=env.width,
        max_steps=env.max_steps,
        random_start=env.random_start,
        start=list(env.start),
        reward=_reward(env.reward),
        agent=agent_params(**OmegaConf.to_container(cfg.agent)),
        advice=advice_params(
            adv.rho[0],
            adv.omega[0],
            adv.sigma[0],
            sigma_per_episode=adv.sigma_per_episode,
            strategy=adv.strategy,
            **{name: adv[name][0] for name in STRATEGY_AXES},
        ),
        selection=selection_params(**OmegaConf.to_container(cfg.selection)),
    )
    drift = int(env.drift_interval) if len(env.goals) > 1 else 0
    constants: dict[str, Any] = {"experiment": cfg.experiment, "drift_interval": drift}
    if teachers is None:  # no one to consult: advice is ignored, recorded as rho = 0
        axes: dict[str, list[float]] = {}
        constants |= {"rho": 0.0, "omega": float("nan"), "sigma": float("nan")}
    else:
        axes = {name: [float(v) for v in adv[name]] for name in ("rho", "omega", "sigma")}
        axes |= {  # the strategies' numbers are axes (and columns) where they are set
            name: [float(v) for v in adv[name]]
            for name, default in STRATEGY_AXES.items()
            if [float(v) for v in adv[name]] != [default]
        }
    check_run_params(base)
    if teachers is not None:
        check_teachers(teachers, env.height, env.width)
    check_axes(axes)
    counts = {"runs.seeds": runs.seeds, "teachers.episodes": t.episodes}
    check_counts(**counts, **{"runs.chunk": runs.chunk, "runs.block": runs.block})
    check_shard(runs.shards, runs.shard)
    if runs.shards > 1:  # refused here, before the teachers train
        n_configs = math.prod(len(v) for v in axes.values())
        shard_block(n_configs * runs.seeds, runs.shards, runs.block)
    return ExperimentSpec(
        name=cfg.experiment,
        base=base,
        axes=axes,
        constants=constants,
        teachers=teachers,
        teacher_episodes=t.episodes,
        per_run_teachers=t.per_run,
        seeds=runs.seeds,
        seed=runs.seed,
        chunk=runs.chunk,
        block=runs.block,
        checkpoint=runs.checkpoint,
        shards=runs.shards,
        shard=runs.shard,
        overrides=overrides,
        config=OmegaConf.to_container(cfg, resolve=True),
    )


def _reward(r: DictConfig) -> tuple[float, float, float]:
    return (float(r.goal), float(r.step), float(r.timeout))


def _teacher_profiles(t: DictConfig) -> TeacherProfiles:
    ps = t.profiles
    return teacher_profiles(
        [list(p.goal) for p in ps],
        [_reward(p.reward) for p in ps],
        starts=[list(p.start) for p in ps],
        eps_start=[float(p.eps_start) for p in ps],
        random_start=t.random_start,
        names=tuple(p.name or f"T{i}" for i, p in enumerate(ps)),
    )
