"""Counter-based random numbers, bit-identical to ``jax.random``'s threefry, one draw at a time.

With the default ``threefry2x32`` implementation and ``jax_threefry_partitionable`` (on by
default since JAX 0.5), element ``i`` of ``jax.random.uniform(key, shape)`` is a pure function of
the key and the flat index ``i``: ``threefry2x32(key, (0, i))``, its two words xor-ed. So any one
element can be computed alone, and a kernel can draw step ``t``'s numbers when it reaches step
``t`` instead of drawing a whole episode's block up front and paying for the steps it never takes.
Where two numbers are wanted, :func:`block_bits` gives both words of one block (those of
``jax.random.split``) for one hash.

The hash is written out here because JAX lowers its own ``threefry2x32`` on CPU as a rolled
five-iteration loop; unrolled, XLA fuses it with its consumers into one elementwise loop, which
made drawing numbers several times cheaper (docs/PERFORMANCE.md). Keys are raw ``(2,) uint32``
words (``jax.random.key_data``); the functions here never consume a typed key.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from mtjax.core.types import Array, PRNGKey

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = np.uint32(0x1BD11BDA)
_ONE_BITS = np.float32(1.0).view(np.uint32)
_NORMAL_LO = np.nextafter(np.float32(-1.0), np.float32(0.0), dtype=np.float32)


def words(key: PRNGKey) -> Array:
    """(2,) uint32 threefry words of a typed key.

    A threefry key gives its own words, so the numbers drawn from them equal ``jax.random``'s.
    A key of another implementation (e.g. ``rbg``) gives two words drawn from it: a different
    stream, as deterministic as any. Under ``jax_threefry_partitionable=False`` the numbers are
    still these, though ``jax.random`` then numbers its counters differently.
    """
    if str(jax.random.key_impl(key)) == "threefry2x32":
        return jax.random.key_data(key)
    return jax.random.bits(key, (2,), jnp.uint32)


def _rotl(x: Array, d: int) -> Array:
    return (x << np.uint32(d)) | (x >> np.uint32(32 - d))


def _rounds(k0: Array, k1: Array, x0: Array, x1: Array) -> tuple[Array, Array]:
    """The 20 rounds on key words and counters of one shape: NumPy or JAX arrays alike."""
    ks = (k0, k1, k0 ^ k1 ^ _PARITY)
    x0, x1 = x0 + ks[0], x1 + ks[1]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x0 = x0 + x1
            x1 = _rotl(x1, r) ^ x0
        x0 = x0 + ks[(i + 1) % 3]
        x1 = x1 + ks[(i + 2) % 3] + np.uint32(i + 1)
    return x0, x1


@functools.partial(jax.jit, inline=True)
def threefry2x32(key: Array, x0: Array, x1: Array) -> tuple[Array, Array]:
    """The Threefry-2x32 block (20 rounds) of counter ``(x0, x1)`` under ``key`` (2,) uint32.

    Under a ``jax.jit`` that JAX inlines: the hash's ~130 operations are traced (and batched
    under ``vmap``) once per shape, and its program is the caller's. Traced operator by operator
    at every draw, they were about 40% of the time of tracing a step loop.
    """
    return _rounds(*jnp.broadcast_arrays(key[..., 0], key[..., 1], x0, x1))


def host_threefry2x32(key: np.ndarray, x0: np.ndarray, x1: np.ndarray):
    """:func:`threefry2x32` in NumPy, on the host: no program to compile."""
    with np.errstate(over="ignore"):
        return _rounds(*np.broadcast_arrays(key[..., 0], key[..., 1], x0, x1))


def fold_in(key: Array, data: Array) -> Array:
    """``jax.random.fold_in`` on raw words; ``data`` is a non-negative int32 or uint32."""
    x0, x1 = threefry2x32(key, jnp.zeros_like(data, jnp.uint32), data.astype(jnp.uint32))
    return jnp.stack([x0, x1], axis=-1)


def split_one(key: Array, i: int) -> Array:
    """Subkey ``i`` of ``jax.random.split(key, n)`` (any ``n > i``) on raw words."""
    x0, x1 = threefry2x32(key, jnp.uint32(0), jnp.uint32(i))
    return jnp.stack([x0, x1], axis=-1)


def block_bits(key: Array, counter: Array) -> tuple[Array, Array]:
    """Both uint32 words of block ``(0, counter)``: those of ``jax.random.split(key, n)[counter]``.

    XLA on CPU fuses each output of an elementwise expression on its own, so the two words taken
    as two outputs cost two hashes. A variadic reduce over an axis of length 2 whose second row
    is zero puts both words in one loop body, and the hash is computed once for the pair.
    """
    x0, x1 = threefry2x32(key, jnp.zeros_like(counter, jnp.uint32), counter.astype(jnp.uint32))
    first = (jnp.arange(2, dtype=jnp.uint32) == 0).reshape(2, *(1,) * x0.ndim)
    pair = tuple(jnp.where(first, x[None], np.uint32(0)) for x in (x0, x1))
    zero = (np.uint32(0), np.uint32(0))
    return jax.lax.reduce(pair, zero, lambda a, b: (a[0] | b[0], a[1] | b[1]), (0,))


def bits(key: Array, counter: Array) -> Array:
    """uint32 random bits of flat element ``counter`` of ``jax.random.bits(key, shape)``."""
    x0, x1 = threefry2x32(key, jnp.zeros_like(counter, jnp.uint32), counter.astype(jnp.uint32))
    return x0 ^ x1


def to_uniform(b: Array) -> Array:
    """float32 in [0, 1) from uint32 bits, as ``jax.random.uniform`` maps them."""
    mantissa = (b >> np.uint32(9)) | _ONE_BITS
    return jax.lax.bitcast_convert_type(mantissa, jnp.float32) - np.float32(1.0)


def to_normal(b: Array) -> Array:
    """Standard normal float32 from uint32 bits, as ``jax.random.normal`` maps them."""
    lo, hi = _NORMAL_LO, np.float32(1.0)
    floats = to_uniform(b)
    u = jnp.maximum(lo, floats * (hi - lo) + lo)
    return np.float32(np.sqrt(2)) * jax.lax.erf_inv(u)


def uniform(key: Array, counter: Array) -> Array:
    """Element ``counter`` of ``jax.random.uniform(key, shape)`` (float32, flat index)."""
    return to_uniform(bits(key, counter))
