"""The advising strategies: what each offers, what a budget spends, and the two identities."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import mtjax
from mtjax.analysis import tables
from mtjax.core import advice
from mtjax.core.errors import ConfigError

GRID = dict(seeds=3, teacher_episodes=60)
AP = mtjax.advice_params


def drift(strategy="always", n_episodes=10, **kw):
    return mtjax.drift_run(n_episodes=n_episodes, advice=AP(strategy=strategy, **kw))


def run(base, axes=None, teachers=True):
    return mtjax.run_grid(
        base, axes, teachers=mtjax.drift_specialists() if teachers else None, **GRID
    )


def assert_equal_results(a, b, names=("return", "success", "length")):
    for name in names:
        np.testing.assert_array_equal(a.metrics[name], b.metrics[name], err_msg=name)


def test_always_without_a_budget_is_the_papers_mechanism_bit_for_bit():
    paper = run(mtjax.drift_run(n_episodes=10))
    explicit = run(drift("always", budget=float("inf"), threshold=7.0, ask_threshold=3.0))
    never_reached = run(drift("always", budget=1e9))
    assert_equal_results(paper, explicit, tuple(paper.metrics))
    assert_equal_results(paper, never_reached, ("return", "advised", "wrong_advice"))


@pytest.mark.parametrize("strategy", sorted(advice.STRATEGIES))
def test_a_budget_of_zero_is_q_learning_alone_bit_for_bit(strategy):
    alone = run(mtjax.drift_run(n_episodes=10), teachers=False)
    broke = run(drift(strategy, budget=0.0))
    assert_equal_results(alone, broke)
    assert broke.metrics["advised"].sum() == 0 and broke.metrics["offered"].sum() == 0


def test_a_budget_caps_the_advised_steps_and_budget_left_counts_down():
    result = run(drift("always"), {"budget": [0.0, 37.0, 400.0], "rho": [0.8]})
    spent = result.metrics["advised"].sum(axis=(2, 3))  # config × seed
    assert (spent[0] == 0).all() and (spent[1] == 37).all() and (spent[2] <= 400).all()
    left = result.metrics["budget_left"]
    np.testing.assert_array_equal(left[1, :, -1], 0.0)
    assert (np.diff(left, axis=-1) <= 0).all()
    frame = result.to_dataframe(experiment="drift", sigma=0.0, drift_interval=10)
    runs = tables.run_table(frame, keys=("experiment", "budget", "rho"))
    ran_out = runs[runs["budget"] == 37.0]["budget_spent_episode"]
    assert ran_out.notna().all() and (ran_out < 10).all()
    first = np.argmax(left[1] <= 0, axis=-1)  # seeds: the episode it ran out in
    np.testing.assert_array_equal(np.sort(ran_out.to_numpy()), np.sort(first))


def _advise(strategy, q_teacher, q_student, own, threshold=1.0, ask_threshold=1.0):
    rule = advice.STRATEGIES[strategy]
    params = AP(strategy=strategy, omega=1.0, threshold=threshold, ask_threshold=ask_threshold)
    inputs = advice.AdviceInputs(
        rule.prepare(jnp.asarray(q_teacher, jnp.float32)),
        jnp.asarray(q_student, jnp.float32),
        jnp.int32(own),
    )
    out = rule.advise(params, inputs, jnp.asarray([0.1, 0.5], jnp.float32), True)
    asked = out.offered if out.asked is None else out.asked
    return int(out.action), bool(out.offered), bool(asked)


FLAT, STEEP = [0.0, 0.2, 0.1, 0.3], [0.0, 5.0, -2.0, 1.0]  # I = 0.3 and 7.0; argmax 3 and 1
SURE, UNSURE = [4.0, 0.0, 0.0, 0.0], [0.1, 0.0, 0.2, 0.0]  # student Q-ranges 4.0 and 0.2


@pytest.mark.parametrize(
    ("strategy", "teacher", "student", "own", "offered", "asked"),
    [
        ("always", FLAT, SURE, 0, True, True),
        ("importance", FLAT, SURE, 0, False, False),  # I = 0.3 < t = 1
        ("importance", STEEP, SURE, 0, True, True),
        ("mistake", STEEP, SURE, 1, False, False),  # the student would take the best action
        ("mistake", STEEP, SURE, 0, True, True),
        ("mistake", FLAT, SURE, 0, False, False),  # a mistake, but where it hardly matters
        ("ask_uncertain", FLAT, SURE, 0, False, False),  # range 4.0 ≥ t_S: the student is sure
        ("ask_uncertain", FLAT, UNSURE, 0, True, True),
        ("ask_important", FLAT, UNSURE, 0, False, True),  # asked, and the teacher declines
        ("ask_important", STEEP, UNSURE, 0, True, True),
    ],
)
def test_each_strategy_offers_where_the_spec_says(strategy, teacher, student, own, offered, asked):
    action, got_offered, got_asked = _advise(strategy, teacher, student, own)
    assert (got_offered, got_asked) == (offered, asked)
    assert action == int(np.argmax(teacher))  # ω = 1: the teacher's best action


def test_importance_offers_less_as_the_threshold_rises():
    result = run(drift("importance", n_episodes=20), {"threshold": [0.0, 1.0, 5.0], "rho": [1.0]})
    offered = result.metrics["offered"].sum(axis=(1, 2))
    assert offered[0] > offered[1] > offered[2]


@pytest.mark.parametrize(
    ("kw", "key"),
    [
        ({"advice": {"strategy": "sometimes"}}, "advice.strategy"),
        ({"axes": {"budget": [-1.0]}}, "advice.budget"),
        ({"axes": {"threshold": [float("nan")]}}, "advice.threshold"),
        ({"axes": {"ask_threshold": [float("inf")]}}, "advice.ask_threshold"),
    ],
)
def test_bad_strategy_values_are_refused_with_their_key(kw, key):
    with pytest.raises((ConfigError, ValueError), match=key.replace(".", r"\.")):
        base = drift(**kw.get("advice", {}))
        run(base, kw.get("axes"))
