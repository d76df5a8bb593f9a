"""User-defined mechanisms run like the built-ins: same engine, same guarantees, clear errors."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import mtjax
from mtjax.core.errors import ConfigError
from mtjax.core.qlearning import greedy
from mtjax.engine import study
from mtjax.engine.mechanisms import check_mechanisms

GRID = dict(seeds=3, teacher_episodes=30)


def eps_mean(params, x, u):
    """ε-greedy over the mean credited reward; its ε is the rule's own number ``explore``."""
    mean = x.scores.total / jnp.maximum(x.scores.count, 1.0)
    rnd = jnp.floor(u[1] * mean.shape[0]).astype(jnp.int32)
    return jnp.where(u[2] < params.extra["explore"], rnd, greedy(mean, u[0], True))


EPS_MEAN = mtjax.Selection(eps_mean, uniforms=3, name="eps_mean", ranges=(("explore", 0, 1),))


def never(params, x, u, random_ties):
    return mtjax.Advised(x.own_action, jnp.bool_(False), jnp.bool_(False))


NEVER = mtjax.Advice(prepare=lambda row: row, advise=never, name="never")


def base(n_episodes=12, **kw):
    selection = mtjax.selection_params(EPS_MEAN, extra={"explore": 0.2})
    return mtjax.bias_run(n_episodes=n_episodes, selection=selection, **kw)


def grid(**kw):
    axes = {"explore": [0.0, 1.0], "rho": [1.0]}
    return mtjax.run_grid(base(), axes, teachers=mtjax.bias_profiles(), **GRID, **kw)


def test_a_user_rules_number_is_a_sweep_axis_that_changes_the_choice():
    result = grid()
    assert list(result.configs.columns) == ["explore", "rho"]
    advised = result.metrics["advised"].sum(axis=(1, 2))  # configs × teachers
    # explore = 1: every teacher drawn uniformly, so each gets a fair share of ~1/5
    shares = advised[1] / advised[1].sum()
    n = advised[1].sum()
    assert np.all(np.abs(shares - 0.2) < 5 * np.sqrt(0.2 * 0.8 / n))
    # explore = 0: greedy on the mean, so the advice is far from uniform
    assert advised[0].max() / advised[0].sum() > 0.4


def test_user_rules_are_deterministic_under_chunks_blocks_and_resume(tmp_path):
    whole = grid()
    pieces = grid(chunk=5, block=4)
    for name in whole.metrics:
        np.testing.assert_array_equal(whole.metrics[name], pieces.metrics[name], err_msg=name)

    def stop_after_first_chunk(progress):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        grid(chunk=5, checkpoint=tmp_path / "ckpt", on_chunk=stop_after_first_chunk)
    resumed = grid(chunk=5, checkpoint=tmp_path / "ckpt")
    for name in whole.metrics:
        np.testing.assert_array_equal(whole.metrics[name], resumed.metrics[name], err_msg=name)


def test_stream_grid_runs_user_rules_like_run_grid(tmp_path):
    import pandas as pd

    axes = {"explore": [0.0, 1.0], "rho": [1.0]}
    streamed = mtjax.stream_grid(
        base(), axes, out=tmp_path / "s", block=4, teachers=mtjax.bias_profiles(), **GRID
    )
    frame = pd.read_parquet(tmp_path / "s" / "episodes").sort_values(["config", "seed", "episode"])
    want = grid().metrics["return"].reshape(-1)
    assert len(streamed.files) == 2
    np.testing.assert_array_equal(frame["return"].to_numpy(), want)


def test_an_advice_rule_that_never_offers_is_q_learning_alone():
    teachers = mtjax.bias_profiles()
    quiet = mtjax.run_grid(
        mtjax.bias_run(n_episodes=10, advice=mtjax.advice_params(rho=1.0, rule=NEVER)),
        teachers=teachers,
        **GRID,
    )
    assert quiet.metrics["advised"].sum() == 0 and quiet.metrics["wrong_advice"].sum() == 0


def test_the_rules_number_enters_the_run_key():
    a = mtjax.run_grid(base(), {"explore": [0.3]}, teachers=mtjax.bias_profiles(), **GRID)
    b = mtjax.run_grid(base(), {"explore": [0.3]}, teachers=mtjax.bias_profiles(), **GRID)
    c = mtjax.run_grid(base(), {"explore": [0.30001]}, teachers=mtjax.bias_profiles(), **GRID)
    np.testing.assert_array_equal(a.metrics["return"], b.metrics["return"])
    assert not np.array_equal(a.metrics["length"], c.metrics["length"])


@pytest.fixture
def no_compiling(monkeypatch):
    """Fails a test if teachers are trained (the first compile) before the error."""

    def fail(*args, **kwargs):
        raise AssertionError("compiled before checking the rules")

    monkeypatch.setattr(study, "train_shared", fail)


def _sel(fn, **kw):
    return mtjax.bias_run(n_episodes=5, selection=mtjax.selection_params(mtjax.Selection(fn, **kw)))


@pytest.mark.parametrize(
    ("params", "key", "says"),
    [
        (_sel(lambda p, x, u: x.scores.total, name="vec"), "selection.rule=vec", "shape ()"),
        (_sel(lambda p, x, u: jnp.float32(0), name="flt"), "selection.rule=flt", "int32"),
        (_sel(lambda p, x, u: u[0].astype(jnp.int32), name="neg", uniforms=-1), "neg.uniforms", ""),
        (_sel(lambda p, x, u: x.nothing, name="oops"), "selection.rule=oops", "trace"),
        (
            mtjax.bias_run(
                n_episodes=5,
                advice=mtjax.advice_params(
                    rule=mtjax.Advice(lambda r: r, lambda p, x, u, t: x.own_action, name="bare")
                ),
            ),
            "advice.rule=bare",
            "Advised",
        ),
        (
            mtjax.bias_run(
                n_episodes=5,
                selection=mtjax.selection_params(
                    "cumulative", credit=mtjax.Credit(lambda x: x.r_teacher, "one")
                ),
            ),
            "selection.credit=one",
            "pair",
        ),
    ],
)
def test_a_misfit_rule_is_named_before_anything_compiles(no_compiling, params, key, says):
    with pytest.raises(ConfigError) as err:
        mtjax.run_grid(params, teachers=mtjax.bias_profiles(), seeds=1)
    assert key in str(err.value) and says in str(err.value)


def test_the_builtin_rules_fit_the_engine():
    for rule in mtjax.RULES:
        for ties in (False, True):
            params = mtjax.bias_run(selection=mtjax.selection_params(rule, random_ties=ties))
            check_mechanisms(params, n_teachers=5)


def test_a_rules_number_out_of_its_range_and_unknown_axes_are_refused(no_compiling):
    with pytest.raises(ConfigError, match=r"selection\.extra\.explore.*\[0, 1\]"):
        mtjax.run_grid(base(), {"explore": [1.5]}, teachers=mtjax.bias_profiles(), seeds=1)
    with pytest.raises(ConfigError, match="explore"):  # the known axes list the rule's own
        mtjax.run_grid(base(), {"explor": [0.5]}, teachers=mtjax.bias_profiles(), seeds=1)
