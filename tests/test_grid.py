"""Sweeps: named axes, stacked params, run keys, and ``run_grid`` equal to runs done one by one."""

import contextlib
import functools
import logging

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from conftest import DRIFT_SEED, TEACHER_EPISODES, drift_base, drift_teachers

import mtjax
from mtjax.engine.execute import experiment_keys
from mtjax.engine.grid import get_axis, run_keys, set_axis, stack
from mtjax.engine.results import METRICS, constant_column, episode_frame, named_metrics
from mtjax.engine.rollout import EpisodeMetrics

BASE = drift_base()
PROFILES = mtjax.drift_specialists()
AXES = {"rho": [0.2, 1.0], "omega": [0.3, 0.9]}
METRIC_FIELDS = {
    "return": "ret",
    "success": "success",
    "length": "length",
    "advised": "advised",
    "scores": "scores",
}


def grid_of(base=BASE, axes=AXES, seeds=3, **kw):
    kw.setdefault("teachers", PROFILES)
    return mtjax.run_grid(
        base, axes, seeds=seeds, seed=DRIFT_SEED, teacher_episodes=TEACHER_EPISODES, **kw
    )


@functools.cache
def small_grid() -> mtjax.GridResult:
    """2 ρ × 2 ω × 3 seeds × 20 episodes, teachers trained from the experiment seed."""
    return grid_of()


RUN = jax.jit(mtjax.run)


class _Messages(logging.Handler):
    def __init__(self):
        super().__init__()
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


@contextlib.contextmanager
def jax_log():
    """Collects JAX's tracing and compilation log messages."""
    handler, logger = _Messages(), logging.getLogger("jax")
    logger.addHandler(handler)
    try:
        with jax.log_compiles(True):
            yield handler.messages
    finally:
        logger.removeHandler(handler)


@functools.cache
def chunked_grid():
    """The small grid again in blocks of 2 runs and chunks of 5 episodes: 6 × 4 compiled calls.

    Returns the result, the chunks seen and how often ``_advance`` was traced and compiled.
    """
    seen = []
    with jax_log() as messages:
        result = grid_of(
            chunk=5, block=2, on_chunk=lambda p: seen.append((p.block, p.next_episode))
        )
        jax.jit(lambda x: x + 1)(1.0)  # a compile that the log must show
    assert any(m.startswith("Compiling jit(<lambda>)") for m in messages)
    traces = sum(m.startswith("Finished tracing _advance for") for m in messages)
    compiles = sum(m.startswith("Finished XLA compilation of jit(_advance") for m in messages)
    return result, seen, traces, compiles


def config_params(rho, omega):
    return set_axis(set_axis(BASE, "rho", rho), "omega", omega)


def assert_same_metrics(a: dict, b: dict):
    assert a.keys() == b.keys()
    for name in a:
        assert a[name].shape == b[name].shape, name
        assert np.array_equal(a[name], b[name]), name


def rows(result: mtjax.GridResult, configs, seeds) -> dict:
    return {k: v[np.ix_(configs, seeds)] for k, v in result.metrics.items()}


# --- axes, product, stack, keys -----------------------------------------------------------------


def test_product_lists_later_axes_fastest():
    frame = mtjax.product({"rho": [0.1, 0.2], "omega": [0.3, 0.4, 0.5]})
    assert list(frame.columns) == ["rho", "omega"]
    assert frame.to_numpy().tolist() == [
        [0.1, 0.3],
        [0.1, 0.4],
        [0.1, 0.5],
        [0.2, 0.3],
        [0.2, 0.4],
        [0.2, 0.5],
    ]


def test_product_of_no_axes_is_one_configuration():
    frame = mtjax.product({})
    assert len(frame) == 1 and list(frame.columns) == []


@pytest.mark.parametrize(
    "call",
    [
        lambda: mtjax.product({"rho": [0.1], "learning_rate": [0.1]}),
        lambda: get_axis(BASE, "learning_rate"),
        lambda: set_axis(BASE, "learning_rate", 0.1),
    ],
)
def test_unknown_axis_raises_key_error_naming_the_known_axes(call):
    with pytest.raises(KeyError, match="learning_rate") as info:
        call()
    message = str(info.value)
    assert "known axes" in message
    assert all(name in message for name in mtjax.AXES)


def test_run_grid_rejects_an_unknown_axis_naming_the_known_axes():
    # run_grid validates before compiling (mtjax.engine.validate: ConfigError, a ValueError).
    with pytest.raises((KeyError, ValueError), match="learning_rate") as info:
        mtjax.run_grid(BASE, {"learning_rate": [0.1]}, seeds=1)
    assert all(name in str(info.value) for name in mtjax.AXES)


@pytest.mark.parametrize("name", sorted(mtjax.AXES))
def test_set_axis_then_get_axis_round_trips(name):
    old = get_axis(BASE, name)
    value = 7 if jnp.issubdtype(old.dtype, jnp.integer) else 0.375
    params = set_axis(BASE, name, value)
    got = get_axis(params, name)
    assert got.dtype == old.dtype and got.shape == old.shape
    assert float(got) == value
    for other in mtjax.AXES:  # every other axis is untouched
        if other != name:
            assert np.array_equal(
                np.asarray(get_axis(params, other)), np.asarray(get_axis(BASE, other))
            )


def test_axes_point_at_the_documented_fields():
    params = set_axis(set_axis(BASE, "r_step", -0.5), "rho", 0.25)
    assert float(params.env.reward.step) == -0.5
    assert float(params.advice.rho) == 0.25
    assert float(set_axis(BASE, "eps_decay", 0.5).agent.eps_decay) == 0.5


def test_stack_is_configuration_major():
    configs = mtjax.product({"rho": [0.1, 0.2], "omega": [0.3, 0.4, 0.5]})
    params, seed_index = stack(BASE, configs, 2)
    assert seed_index.tolist() == [0, 1] * 6
    assert np.allclose(np.asarray(params.advice.rho), [0.1] * 6 + [0.2] * 6)
    assert np.allclose(np.asarray(params.advice.omega), [0.3, 0.3, 0.4, 0.4, 0.5, 0.5] * 2)
    assert params.env.goal.shape == (12, 2) and params.goals.shape == (12, 5, 2)
    assert np.array_equal(np.asarray(params.goals[11]), np.asarray(BASE.goals))


def test_run_keys_do_not_depend_on_the_batch():
    configs = mtjax.product({"rho": [0.1, 0.2], "omega": [0.3, 0.4, 0.5]})
    params, seed_index = stack(BASE, configs, 2)
    root = jax.random.key(0)
    batch = np.asarray(jax.random.key_data(run_keys(root, params, seed_index)))
    assert len({tuple(k) for k in batch.tolist()}) == 12  # every run has its own stream
    for i, (rho, omega) in enumerate(configs.itertuples(index=False)):
        for s in range(2):
            alone = mtjax.run_key(root, config_params(rho, omega), s)
            assert np.array_equal(np.asarray(jax.random.key_data(alone)), batch[2 * i + s])


# --- run_grid ---------------------------------------------------------------------------------


def test_grid_result_shapes_and_names():
    result = small_grid()
    assert result.metrics["return"].shape == (4, 3, 20)
    assert result.metrics["advised"].shape == (4, 3, 20, 5)
    assert result.metrics["scores"].shape == (4, 3, 20, 5)
    assert result.metrics["success"].dtype == bool
    assert result.teacher_names == PROFILES.names
    assert result.finite.shape == (4, 3) and result.finite.all()
    assert result.configs.to_numpy().tolist() == [[0.2, 0.3], [0.2, 0.9], [1.0, 0.3], [1.0, 0.9]]
    advised = result.metrics["advised"].sum(axis=-1)
    assert np.all(advised <= result.metrics["length"])
    assert np.array_equal(advised[2:], result.metrics["length"][2:])  # ρ = 1: every step advised


def test_run_grid_equals_runs_done_one_by_one():
    result = small_grid()
    runs_root, _ = experiment_keys(DRIFT_SEED)
    teachers = drift_teachers()
    for c, (rho, omega) in enumerate(result.configs.itertuples(index=False)):
        params = config_params(rho, omega)
        for s in range(3):
            _, m = RUN(mtjax.run_key(runs_root, params, s), params, teachers)
            for name, field in METRIC_FIELDS.items():
                got = result.metrics[name][c, s]
                assert np.array_equal(got, np.asarray(getattr(m, field))), (name, c, s)


def test_trained_teachers_passed_in_equal_teachers_trained_from_the_seed():
    # drift_teachers() trains from experiment_keys(DRIFT_SEED)[1] outside run_grid.
    assert_same_metrics(grid_of(teachers=drift_teachers()).metrics, small_grid().metrics)


def test_a_run_alone_equals_the_same_run_in_a_bigger_grid_with_other_seeds():
    # ρ = 1, ω = 0.3 is configuration 2 of the small grid (3 seeds); run it alone with 12 seeds:
    # its first 3 seeds are the same runs.
    alone = grid_of(base=config_params(1.0, 0.3), axes=None, seeds=12, teachers=drift_teachers())
    assert alone.metrics["return"].shape == (1, 12, 20)
    assert_same_metrics(rows(alone, [0], [0, 1, 2]), rows(small_grid(), [2], [0, 1, 2]))
    assert len({tuple(r) for r in alone.metrics["return"][0].tolist()}) == 12  # distinct seeds


def test_chunk_and_block_sizes_do_not_change_results():
    # Blocks of 2 runs and chunks of 5 episodes against one block and one chunk.
    chunked, seen, _, _ = chunked_grid()
    assert seen == [(b, e) for b in range(6) for e in (5, 10, 15, 20)]
    assert_same_metrics(chunked.metrics, small_grid().metrics)


def test_nothing_retraces_across_chunks_and_blocks_of_equal_size():
    _, seen, traces, compiles = chunked_grid()
    assert len(seen) == 24
    assert traces <= 1 and compiles <= 1  # one program for 24 calls (0 if already compiled)


def test_run_episodes_traces_once_for_any_first_episode():
    params = mtjax.run_params(
        goals=[(0, 1)], height=1, width=2, random_start=False, max_steps=5, n_episodes=30
    )
    advance = jax.jit(chex.assert_max_traces(mtjax.run_episodes, n=1), static_argnums=(4, 5))
    state = mtjax.engine.rollout.init_state(params, 0)
    for first in (0, 10, 20):
        state, _ = advance(jax.random.key(0), state, jnp.int32(first), params, None, 10)
    with pytest.raises(AssertionError):  # a new static chunk length is a new trace
        advance(jax.random.key(0), state, jnp.int32(0), params, None, 3)


def test_to_dataframe_has_one_row_per_run_and_episode():
    result = small_grid()
    frame = result.to_dataframe(experiment="drift")
    names = [f"advised_T{i}" for i in range(5)]
    assert list(frame.columns) == [
        "experiment",
        "rho",
        "omega",
        "seed",
        "episode",
        "return",
        "success",
        "length",
        "advised",
        *names,
        "wrong_advice",
        "offered",
        "budget_left",
    ]
    assert len(frame) == 4 * 3 * 20
    assert not frame.duplicated(["rho", "omega", "seed", "episode"]).any()
    assert (frame["experiment"] == "drift").all()
    for c, s, e in [(0, 0, 0), (1, 2, 7), (3, 1, 19), (2, 0, 13)]:
        row = frame.iloc[c * 60 + s * 20 + e]
        assert (row["rho"], row["omega"]) == tuple(result.configs.iloc[c])
        assert (row["seed"], row["episode"]) == (s, e)
        assert row["return"] == result.metrics["return"][c, s, e]
        assert row["length"] == result.metrics["length"][c, s, e]
        assert row["success"] == result.metrics["success"][c, s, e]
        assert row[names].tolist() == result.metrics["advised"][c, s, e].tolist()
    assert np.array_equal(frame["advised"], frame[names].sum(axis=1))


def test_columns_of_one_value_and_string_keys_are_as_numpy_would_give_them():
    """Strings are built as Arrow arrays; the frame equals the one built from NumPy arrays."""
    n = 7
    for value in ("drift", 0.5, 3, np.float32(2.0), True):
        got = pd.DataFrame({"c": constant_column(value, n)})
        pd.testing.assert_frame_equal(got, pd.DataFrame({"c": np.full(n, value)}))
    configs = pd.DataFrame({"rho": [0.2, 0.4, 0.6], "strategy": ["always", "mistake", "ask"]})
    config = np.array([2, 0, 1, 1])
    metrics = {name: np.arange(8, dtype=np.float32).reshape(4, 2) for name in METRICS}
    metrics["advised"] = np.ones((4, 2, 3), np.int32)
    frame = episode_frame(configs, config, np.arange(4), metrics, experiment="advising")
    assert frame["strategy"].tolist() == ["ask", "ask", "always", "always", *["mistake"] * 4]
    assert frame["strategy"].dtype == frame["experiment"].dtype == pd.Series(["x"]).dtype
    assert frame["rho"].tolist() == [0.6, 0.6, 0.2, 0.2, 0.4, 0.4, 0.4, 0.4]


@pytest.mark.parametrize("budget", [[np.inf, np.inf], [np.inf, 3.0]])
def test_budget_left_is_the_budget_less_the_advised_steps_so_far(budget):
    rng = np.random.default_rng(0)
    advised = rng.integers(0, 4, (2, 6, 5)).astype(np.int32)  # runs × episodes × teachers
    metrics = EpisodeMetrics(
        ret=np.zeros((2, 6), np.float32),
        success=np.zeros((2, 6), bool),
        length=np.ones((2, 6), np.int32),
        advised=advised,
        scores=np.zeros((2, 6, 5), np.float32),
        counts=np.zeros((2, 6, 2), np.int32),
    )
    left = named_metrics(metrics, np.asarray(budget))["budget_left"]
    want = np.asarray(budget)[:, None] - np.cumsum(advised.sum(axis=-1), axis=-1)
    assert left.dtype == np.float32
    np.testing.assert_array_equal(left, want.astype(np.float32))
