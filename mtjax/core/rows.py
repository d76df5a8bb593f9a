"""Writing one row of an array at a traced index: what a step does to its Q-table and ledger.

``put_row(x, index, value)`` is ``x.at[index].set(value, mode="drop")`` and ``add_row`` is the same
with ``.add``: ``index`` is a tuple of () int indices into the leading axes of ``x``, ``value`` has
the shape of the rest, and an index out of range (after the usual wrap of negative ones) writes
nothing. One run writes with ``dynamic_update_slice``. Under ``vmap`` (the engine's lanes) the
write is batched one of two ways, with the same results:

- a loop over the lanes, each writing its own row with ``dynamic_update_slice``, when XLA on CPU
  compiles a step loop free of scatters as one function (:func:`whole_loops_active`). A scatter
  keeps the loop in XLA's thunk executor, whose per-kernel dispatch was a third of a step;
- otherwise the one scatter ``vmap`` makes of ``.at[...]`` (a GPU, or a process whose XLA flags
  lack the setting of :func:`mtjax.engine.devices.whole_loops`): there, the lane loop would be
  dispatched kernel by kernel and cost far more than the scatter.

``put_row(x, index, value, of=f)`` writes ``f(value)`` (``value`` may be a tuple of arrays):
in the lane loop ``f`` is computed for each lane inside the loop, where a lane that writes
nothing skips it. The engine writes so what only an episode's end needs, about one step in
twenty: the ledger's snapshot, and the next episode's row of the episode table.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.custom_batching import custom_vmap

from mtjax.core.types import Array

SMALL_CALL = "xla_cpu_small_call"  # XLA's mark on a loop compiled as one function


def _scatter(x: Array, index: tuple[Array, ...], value: Array, add: bool) -> Array:
    at = x.at[index]
    return at.add(value, mode="drop") if add else at.set(value, mode="drop")


def _in_range(x: Array, first: int, index: tuple[Array, ...]) -> tuple[list[Array], Array]:
    """``index`` into axes ``first, first + 1, ...`` of ``x``: each wrapped (negative counts
    from the end) and clipped into range, and whether all of them were in range. Elementwise,
    so under ``vmap`` it is done for every lane at once, outside the lane loop."""
    start, inside = [], jnp.bool_(True)
    for axis, i in enumerate(index, start=first):
        n = x.shape[axis]
        i = jnp.asarray(i).astype(jnp.int32)
        i = jnp.where(i < 0, i + n, i)
        inside = inside & (i >= 0) & (i < n)
        start.append(jnp.clip(i, 0, n - 1))
    return start, inside


def _write(x: Array, start: list[Array], inside: Array, value: Array, add: bool) -> Array:
    """Writes ``value`` at ``start`` (in range: nothing is wrapped) of ``x`` if ``inside``."""
    rest = x.shape[len(start) :]
    start = start + [jnp.int32(0)] * len(rest)
    sizes = (1,) * (x.ndim - len(rest)) + rest
    old = jax.lax.dynamic_slice(x, start, sizes, allow_negative_indices=False)
    new = jnp.reshape(value, sizes).astype(x.dtype)
    new = old + new if add else new
    new = jnp.where(inside, new, old)
    return jax.lax.dynamic_update_slice(x, new, start, allow_negative_indices=False)


def _dynamic(x: Array, index: tuple[Array, ...], value: Array, add: bool) -> Array:
    """One run's write: one dynamic slice update."""
    start, inside = _in_range(x, 0, index)
    return _write(x, start, inside, value, add)


def _same(value: Array) -> Array:
    return value


def lane_loop(x: Array, index: tuple[Array, ...], value: Array, add: bool, of=_same) -> Array:
    """The batched write of ``of(value)`` as a loop over the leading (lane) axis of every
    argument.

    The indices are wrapped, clipped and checked for every lane before the loop (vector work);
    the loop itself only reads each lane's start and writes its row. Done inside the loop, that
    scalar arithmetic was ~15% of a step of the drift study. ``of`` is applied to each lane's
    ``value`` inside the loop, so a lane that writes nothing need not compute it."""
    start, inside = _in_range(x, 1, index)
    inside = jnp.broadcast_to(inside, x.shape[:1])

    def at(a, k):
        return jax.lax.dynamic_index_in_dim(a, k, keepdims=False, allow_negative_indices=False)

    def lane(k, x):
        row = of(jax.tree.map(lambda a: at(a, k), value))
        return _write(x, [k] + [at(i, k) for i in start], at(inside, k), row, add)

    return jax.lax.fori_loop(0, x.shape[0], lane, x)


def lane_scatter(x: Array, index: tuple[Array, ...], value: Array, add: bool, of=_same) -> Array:
    """The batched write as the one scatter ``vmap`` makes of ``.at[...]``."""
    return jax.vmap(functools.partial(_scatter, add=add))(x, index, jax.vmap(of)(value))


@functools.cache
def _writer(add: bool, of=_same):
    @custom_vmap
    def write(x, index, value):
        return _dynamic(x, index, of(value), add)

    @write.def_vmap
    def _batched(axis_size, in_batched, x, index, value):
        def lanes(a, batched):
            return a if batched else jnp.broadcast_to(a, (axis_size, *a.shape))

        x, value = lanes(x, in_batched[0]), jax.tree.map(lanes, value, in_batched[2])
        index = tuple(map(lanes, index, in_batched[1]))
        batched = lane_loop if whole_loops_active() else lane_scatter
        return batched(x, index, value, add, of), True

    return write


def put_row(x: Array, index: tuple[Array, ...], value: Array, of=_same) -> Array:
    """``x.at[index].set(of(value), mode="drop")``, batched as the module says; ``of`` (a
    function of one row's ``value``, the same object for every call that should share a
    program) is computed only where it is written."""
    return _writer(False, of)(x, tuple(jnp.asarray(i) for i in index), value)


def add_row(x: Array, index: tuple[Array, ...], value: Array) -> Array:
    """``x.at[index].add(value, mode="drop")``, batched as the module says."""
    return _writer(True)(x, tuple(jnp.asarray(i) for i in index), value)


@functools.cache
def whole_loops_active() -> bool:
    """Whether XLA compiles a scatter-free loop of this process's default backend as one function.

    True on CPU when the process started with :func:`mtjax.engine.devices.whole_loops`'s flag.
    Found by compiling a tiny loop (a few ms, once a process): XLA reads its flags once, so the
    answer holds for the life of the process.
    """
    if jax.default_backend() != "cpu":
        return False

    def probe(n, x):  # a body past XLA's default size for such loops (1 KB)
        return jax.lax.fori_loop(0, n, lambda _, y: y * 2.0 + 1.0, x)

    shapes = jax.ShapeDtypeStruct((), jnp.int32), jax.ShapeDtypeStruct((4096,), jnp.float32)
    try:
        compiled = jax.jit(probe).lower(*shapes).compile()
        return SMALL_CALL in compiled.as_text()
    except Exception:  # noqa: BLE001  an executable without its text: take the general path
        return False
