"""``put_row`` / ``add_row``: ``.at[...].set/.add(mode="drop")`` one run at a time and batched
both ways (lane loop, scatter); the suite's process compiles step loops whole."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mtjax.core import rows
from mtjax.core.rows import add_row, lane_loop, lane_scatter, put_row, whole_loops_active
from mtjax.engine.execute import _advance

RNG = np.random.default_rng(7)
X = jnp.asarray(RNG.normal(size=(6, 5, 4, 3)), jnp.float32)  # (lanes, rows, cols, rest)
ROWS = jnp.asarray([0, 4, 5, -1, 2, 9])  # 5 and 9 are out of range (dropped), -1 wraps
COLS = jnp.asarray([1, 3, 0, 2, 4, 0])  # 4 is out of range
VALUES = jnp.asarray(RNG.normal(size=(6, 3)), jnp.float32)


def _expected(add: bool):
    one = lambda x, i, j, v: (x.at[i, j].add if add else x.at[i, j].set)(v, mode="drop")  # noqa: E731
    return jax.vmap(one)(X, ROWS, COLS, VALUES)


@pytest.mark.parametrize("add", [False, True])
@pytest.mark.parametrize("batched", [lane_loop, lane_scatter])
def test_each_batching_writes_what_at_writes(add, batched):
    got = jax.jit(lambda x, i, j, v: batched(x, (i, j), v, add))(X, ROWS, COLS, VALUES)
    np.testing.assert_array_equal(got, _expected(add))
    assert not np.array_equal(got, X)  # something was written


@pytest.mark.parametrize("add", [False, True])
def test_one_run_and_vmap_write_what_at_writes(add):
    write = add_row if add else put_row
    vmapped = jax.jit(jax.vmap(lambda x, i, j, v: write(x, (i, j), v)))(X, ROWS, COLS, VALUES)
    np.testing.assert_array_equal(vmapped, _expected(add))
    for lane in range(X.shape[0]):
        one = write(X[lane], (ROWS[lane], COLS[lane]), VALUES[lane])
        np.testing.assert_array_equal(one, _expected(add)[lane], err_msg=f"lane {lane}")


def _summary(source):  # a row computed from a lane's source: what ``of`` does in the engine
    return jnp.concatenate([source[:2] * 2.0, source[2:].sum(keepdims=True)])


@pytest.mark.parametrize("batched", [lane_loop, lane_scatter])
def test_a_row_computed_where_it_is_written_equals_the_row_written(batched):
    source = jnp.asarray(RNG.normal(size=(6, 5)), jnp.float32)  # 5 words -> 3 words per lane
    got = jax.jit(lambda x, i, j, s: batched(x, (i, j), s, False, _summary))(X, ROWS, COLS, source)
    np.testing.assert_array_equal(got, _at(source))
    assert not np.array_equal(got, X)
    one = put_row(X[0], (ROWS[0], COLS[0]), source[0], of=_summary)
    np.testing.assert_array_equal(one, _at(source)[0])


def _at(source):
    values = jax.vmap(_summary)(source)
    return jax.vmap(lambda x, i, j, v: x.at[i, j].set(v, mode="drop"))(X, ROWS, COLS, values)


def _picked(table_and_row):  # a lane's own table row, as the engine copies the next episode's
    table, row = table_and_row
    return table[row]


@pytest.mark.parametrize("batched", [lane_loop, lane_scatter])
def test_a_row_computed_from_several_sources_is_written_where_asked(batched):
    tables = jnp.asarray(RNG.normal(size=(6, 7, 3)), jnp.float32)  # a table of 7 rows per lane
    picks = jnp.asarray([0, 6, 3, 2, 5, 1])
    got = jax.jit(lambda x, i, j, tb, r: batched(x, (i, j), (tb, r), False, _picked))(
        X, ROWS, COLS, tables, picks
    )
    values = jax.vmap(lambda tb, r: tb[r])(tables, picks)
    want = jax.vmap(lambda x, i, j, v: x.at[i, j].set(v, mode="drop"))(X, ROWS, COLS, values)
    np.testing.assert_array_equal(got, want)
    vmapped = jax.vmap(lambda x, i, j, tb, r: put_row(x, (i, j), (tb, r), of=_picked))
    np.testing.assert_array_equal(vmapped(X, ROWS, COLS, tables, picks), want)


def test_shared_operands_are_broadcast_to_the_lanes():
    # a table shared by every lane, per-lane rows: each lane gets its own copy, written
    table = X[0]
    got = jax.vmap(lambda i, v: put_row(table, (i,), v[None].repeat(4, 0)))(ROWS, VALUES)
    want = jax.vmap(lambda i, v: table.at[i].set(v[None].repeat(4, 0), mode="drop"))(ROWS, VALUES)
    np.testing.assert_array_equal(got, want)


def test_the_suite_compiles_step_loops_whole():
    # conftest calls mtjax.whole_loops() before the first compile; the probe sees it, and the
    # engine's step loop compiles as one function (no scatter left in it)
    assert whole_loops_active()
    assert rows.SMALL_CALL in _compiled_step_loop()


def _compiled_step_loop() -> str:
    import mtjax
    from mtjax.engine.execute import _init
    from mtjax.engine.training import train_shared

    base = mtjax.bias_run(n_episodes=4)
    params = jax.tree.map(lambda x: jnp.broadcast_to(x, (2, *jnp.shape(x))), base)
    teachers = train_shared(jax.random.key(0), mtjax.bias_profiles(), base, 5)
    keys = jax.random.split(jax.random.key(1), 2)
    state = _init(params, 5)
    first, count = jnp.int32(0), jnp.int32(4)
    lowered = _advance.lower(keys, state, first, count, params, teachers, n=4, per_run=False)
    return lowered.compile().as_text()
