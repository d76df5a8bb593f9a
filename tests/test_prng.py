"""mtjax.engine.prng draws, an element or a block at a time, what jax.random draws in bulk."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mtjax.engine import prng
from mtjax.engine.execute import experiment_keys

SHAPE = (13, 7)


@pytest.fixture(params=[0, 7, 2**31 - 1])
def key(request):
    return jax.random.key(request.param)


def _flat_index():
    return jnp.arange(np.prod(SHAPE), dtype=jnp.uint32)


def test_uniform_equals_jax_random_uniform_element_by_element(key):
    want = np.asarray(jax.random.uniform(key, SHAPE)).reshape(-1)
    got = np.asarray(prng.uniform(prng.words(key), _flat_index()))
    np.testing.assert_array_equal(got, want)


def test_normal_equals_jax_random_normal_element_by_element(key):
    want = np.asarray(jax.random.normal(key, SHAPE)).reshape(-1)
    got = np.asarray(prng.to_normal(prng.bits(prng.words(key), _flat_index())))
    np.testing.assert_array_equal(got, want)


def test_bits_equal_jax_random_bits(key):
    want = np.asarray(jax.random.bits(key, SHAPE, jnp.uint32)).reshape(-1)
    got = np.asarray(prng.bits(prng.words(key), _flat_index()))
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("data", [0, 1, 12345, 2**32 - 1])
def test_fold_in_equals_jax_random_fold_in(key, data):
    want = jax.random.key_data(jax.random.fold_in(key, data))
    got = prng.fold_in(prng.words(key), jnp.uint32(data))
    np.testing.assert_array_equal(np.asarray(got), np.asarray(want))


@pytest.mark.parametrize("n", [3, 5])
def test_split_one_equals_jax_random_split(key, n):
    want = jax.random.key_data(jax.random.split(key, n))
    for i in range(n):
        np.testing.assert_array_equal(np.asarray(prng.split_one(prng.words(key), i)), want[i])


@pytest.mark.parametrize("shape", [(1,), (8,), (3, 4)])
def test_block_bits_are_the_words_of_jax_randoms_split(key, shape):
    n = int(np.prod(shape))
    want = np.asarray(jax.random.key_data(jax.random.split(key, n))).reshape(*shape, 2)
    counter = jnp.arange(n, dtype=jnp.uint32).reshape(shape)
    x0, x1 = jax.jit(prng.block_bits)(prng.words(key), counter)
    np.testing.assert_array_equal(np.stack([x0, x1], axis=-1), want)


def test_a_key_of_another_implementation_gives_a_deterministic_stream():
    key = jax.random.key(3, impl="rbg")
    a, b = prng.words(key), prng.words(jax.random.key(3, impl="rbg"))
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert a.shape == (2,) and a.dtype == jnp.uint32


def test_the_host_hash_is_numpy_and_equals_the_traced_one(key):
    words = np.asarray(jax.random.key_data(key))
    keys = np.stack([words, words ^ np.uint32(0x9E3779B9)])  # (2, 2): one key per row
    x0 = np.arange(2, dtype=np.uint32)[:, None] * np.ones(5, np.uint32)  # (2, 5)
    x1 = np.arange(10, dtype=np.uint32).reshape(2, 5)
    host = prng.host_threefry2x32(keys[:, None, :], x0, x1)
    traced = jax.jit(prng.threefry2x32)(keys[:, None, :], x0, x1)
    assert all(type(h) is np.ndarray and h.dtype == np.uint32 for h in host)  # no program
    for h, t in zip(host, traced, strict=True):
        np.testing.assert_array_equal(h, np.asarray(t))


@pytest.mark.parametrize("seed", [0, 1, 7, 12345, 2**31 - 1, 2**31, 2**40])
def test_experiment_keys_are_jax_randoms_split_of_the_seed(seed):
    """Hashed on the host below 2**31, by jax.random above: the same keys either way."""
    want = jax.random.split(jax.random.key(seed))
    got = experiment_keys(seed)
    for a, b in zip(got, want, strict=True):
        assert jax.random.key_impl(a) == jax.random.key_impl(b)
        np.testing.assert_array_equal(jax.random.key_data(a), jax.random.key_data(b))
