"""The library's presets and the command line's ``conf/`` say the same thing, value by value.

The Python presets (``mtjax.core.teachers``, ``mtjax.engine.presets`` and the params builders'
defaults) are what a notebook gets; ``conf/`` is what ``python -m mtjax.sweep`` gets, and it is
not installed with the package, so neither is generated from the other: these tests hold them
equal, and a change to one side fails here until the other follows.
"""

from __future__ import annotations

import chex
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import mtjax
from mtjax.cli.config import (
    CONF_DIR,
    AdviceConf,
    AgentConf,
    EnvConf,
    RunsConf,
    SelectionConf,
    TeachersConf,
    build_experiments,
    register_schema,
)
from mtjax.core.teachers import TEACHER_PRESETS


def spec(*overrides: str):
    register_schema()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        (one,) = build_experiments(compose("config", overrides=list(overrides)), overrides)
    return one


def assert_same_tree(got, want, what: str) -> None:
    """Same structure and static fields, and every leaf equal in value, shape and dtype."""
    try:
        chex.assert_trees_all_equal(got, want, strict=True)
    except AssertionError as err:
        raise AssertionError(f"{what}: {err}") from None


def test_every_teacher_table_is_a_python_preset():
    stems = {p.stem for p in (CONF_DIR / "teachers").glob("*.yaml")}
    assert stems == {*TEACHER_PRESETS, "none"}
    for stem in stems:
        got = spec("+exp=drift", f"teachers={stem}")
        assert got.teacher_episodes == 1000 and not got.per_run_teachers  # SPEC.md
        if stem == "none":
            assert got.teachers is None
        else:
            assert_same_tree(got.teachers, TEACHER_PRESETS[stem](), f"teachers={stem}")


@pytest.mark.parametrize(
    ("exp", "preset", "teachers"),
    [
        ("drift", mtjax.drift_run, mtjax.drift_specialists),
        ("uncertainty", mtjax.drift_run, mtjax.drift_specialists),
        ("baseline", mtjax.drift_run, None),
        ("bias", mtjax.bias_run, mtjax.bias_profiles),
    ],
)
def test_each_exp_composes_into_its_python_preset(exp, preset, teachers):
    got = spec(f"+exp={exp}")
    want = preset()
    for part in ("env", "agent", "selection", "goals", "drift_interval"):
        assert_same_tree(getattr(got.base, part), getattr(want, part), f"{exp}: {part}")
    assert got.base.n_episodes == want.n_episodes
    # the advice values are swept (the axes); only the static option is part of the base
    assert got.base.advice.sigma_per_episode == want.advice.sigma_per_episode
    if teachers is None:
        assert got.teachers is None
    else:
        assert_same_tree(got.teachers, teachers(), f"{exp}: teachers")


@pytest.mark.parametrize(
    ("schema", "group"),
    [
        (EnvConf, "env/drift"),
        (AgentConf, "agent/qlearning"),
        (AdviceConf, "advice/grid"),
        (SelectionConf, "selection/goal"),
        (RunsConf, "runs/default"),
        (TeachersConf, "teachers/none"),
    ],
)
def test_the_schema_defaults_are_the_default_group_files(schema, group):
    defaults = OmegaConf.structured(schema)
    from_file = OmegaConf.merge(defaults, OmegaConf.load(CONF_DIR / f"{group}.yaml"))
    assert OmegaConf.to_container(from_file) == OmegaConf.to_container(defaults), group
