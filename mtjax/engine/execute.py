"""Running a stack of runs as one compiled program: blocks of runs, chunks of episodes, devices.

The run axis is split into blocks (bounded memory for any number of runs) and sharded over the
local devices with a one-axis mesh; episodes advance in chunks (progress, checkpoints) through one
compiled ``advance`` whose chunk length is static and whose first episode is traced, so nothing
recompiles between chunks or blocks of the same size.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mtjax.core.teachers import Teachers
from mtjax.core.types import PRNGKey, replace
from mtjax.engine.prng import host_threefry2x32
from mtjax.engine.programs import stored
from mtjax.engine.rollout import (
    EpisodeMetrics,
    Play,
    RunParams,
    RunState,
    goal_noise_needed,
    init_state,
    lane_uniforms,
    play_init,
    play_result,
    play_step,
    stretch_table,
    teacher_lookup,
)


class Progress(NamedTuple):
    """Where a block stands after a chunk: what a checkpoint must hold to resume.

    ``metrics`` holds the episodes of the latest chunk only, ``[next_episode - len, next_episode)``,
    so saving progress after each chunk costs that chunk, not the whole history.
    """

    block: int  # index of the block of runs
    next_episode: int  # episodes done in this block
    state: RunState  # leading (block_runs,) axis, on the host
    metrics: EpisodeMetrics  # (block_runs, chunk, ...) on the host: the latest chunk


def run_mesh(devices=None) -> Mesh:
    """A one-axis mesh ``("runs",)`` over ``devices`` (default: all local devices)."""
    devices = jax.local_devices() if devices is None else devices
    return Mesh(np.asarray(devices), ("runs",))


def experiment_keys(seed: int) -> tuple[PRNGKey, PRNGKey]:
    """``(runs_root, teachers_root)``: independent roots of run keys and shared teachers,
    ``jax.random.split(jax.random.key(seed))``.

    With JAX's default threefry keys (partitionable) and a seed in ``[0, 2**31)``, both are
    hashed on the host (:func:`mtjax.engine.prng.host_threefry2x32`), the same words: JAX's own
    seeding and split compile four small programs, ~0.2 s of a study's start.
    """
    threefry = jax.config.values.get("jax_default_prng_impl") == "threefry2x32"
    partitionable = jax.config.values.get("jax_threefry_partitionable")
    if threefry and partitionable and isinstance(seed, int | np.integer) and 0 <= seed < 2**31:
        words = np.array([0, seed], np.uint32)  # jax.random.key(seed)'s words
        halves = [host_threefry2x32(words, np.uint32(0), np.uint32(i)) for i in (0, 1)]
        runs_root, teachers_root = (jax.random.wrap_key_data(np.stack(h)) for h in halves)
        return runs_root, teachers_root
    runs_root, teachers_root = jax.random.split(jax.random.key(seed))
    return runs_root, teachers_root


GROUP = 50  # runs that step together until the slowest of them finishes its stretch (CPU)
# Lanes of a small block's group: a share of up to 32 runs a device is padded to the first of
# these that holds it (``group`` allowing), so small grids of other sizes share a program. A
# vector of 8 lanes costs what a narrower one does; a padding lane plays a run again, which a
# grid this small costs less than a compile. Larger shares get lanes of their own width.
SHARED_LANES = (8, 16, 32)
# Episodes of a chunk's program up to the last of these: a shorter chunk plays the first
# episodes of the first that holds it (the rows past a chunk cost a table row each), so short
# runs and chunks of other lengths share a program. Longer chunks get programs of their own.
SHARED_EPISODES = (8, 16, 32, 64)


def group_for(mesh: Mesh | None) -> int:
    """The lanes per group for the devices of ``mesh``: :data:`GROUP` on CPU, where a step loop
    over 50 lanes keeps its buffers in cache and lanes idle little; on an accelerator every run
    of a device's share of the block in one group (0), since a wide step costs about what a
    narrow one does there and every group is one more sequential loop."""
    devices = jax.local_devices() if mesh is None else mesh.devices.ravel()
    return GROUP if devices[0].platform == "cpu" else 0


# At most this many episodes per step loop: a chunk of up to 1,000 episodes is one stretch, so
# a group's lanes wait for its slowest once a chunk (see play_stretches).
STRETCH = 1000


def play_lanes(state, tables, stop, *, params, teachers, lookup, goal_noise: bool, per_run: bool):
    """Plays a batch of runs (leading lane axis) through the first ``stop`` (() int32) rows of
    their tables, in one loop.

    The loop runs while any lane still plays; finished lanes idle (``advance`` leaves them
    unchanged). Its predicate is one flag for the batch, so, unlike ``vmap`` of the one-run
    loop, no lane's carry is re-selected every step. The next step's uniforms are drawn for
    all lanes at once, outside the step's ``vmap``, and carried (uniforms, lanes): the hash then
    runs along whole vectors of lanes (drift, one device: +7% steps/s).
    """
    t_axis = 0 if per_run else None
    axes = Play(*[0] * len(Play._fields))._replace(u=1)  # uniforms carried lane-last
    step = jax.vmap(
        functools.partial(play_step, goal_noise=goal_noise, draw_uniforms=False),
        in_axes=(axes, 0, 0, t_axis, t_axis),
        out_axes=axes,
    )
    init = jax.vmap(
        lambda s, tb, p, t, k: play_init(s, tb, p, t, goal_noise, k),
        in_axes=(0, 0, 0, t_axis, None),
    )
    with_teachers = teachers is not None  # the plan reads static fields of params only
    draw = lambda c: c._replace(u=lane_uniforms(c.now, c.t, params, with_teachers))  # noqa: E731
    start = draw(init(state, tables, params, teachers, stop))
    carry = jax.lax.while_loop(
        lambda c: jnp.min(c.ep) < stop,  # a lane still plays
        lambda c: draw(step(c, tables, params, teachers, lookup)),
        start,
    )
    return jax.vmap(play_result, in_axes=(axes, axes))(carry, start)


def play_stretches(state, tables, count, params, teachers, lookup, *, stretch: int, **kw):
    """:func:`play_lanes` over consecutive stretches of at most ``stretch`` episodes, through
    the first ``count`` (() int32) rows of the tables: a stretch past them plays nothing.

    A group's loop runs until its slowest lane has played the stretch, so the longer the
    stretch, the fewer steps its lanes idle: lanes diverge by chance and wait at each stretch's
    end. A chunk of 250 episodes played as five stretches of 50 took 1.245 lane-steps per real
    step for the bias study and 1.159 for drift; as one stretch, 1.138 and 1.077
    (docs/PERFORMANCE.md, "Stretches as long as the chunk"). Stretches remain for chunks of
    more than :data:`STRETCH` episodes.
    """
    n = tables.shape[1]
    size = _stretch_size(n, stretch)
    k, rest = divmod(n, size)
    play = functools.partial(play_lanes, params=params, teachers=teachers, lookup=lookup, **kw)
    parts = []
    stops = lambda first, rows: jnp.clip(count - first, 0, rows).astype(jnp.int32)  # noqa: E731
    if k:
        split = tables[:, : k * size].reshape(tables.shape[0], k, size, tables.shape[2])
        each = stops(jnp.arange(k, dtype=jnp.int32) * size, size)
        state, metrics = jax.lax.scan(lambda s, x: play(s, *x), state, (split.swapaxes(0, 1), each))
        parts.append(jax.tree.map(_merge_stretches, metrics))
    if rest:
        state, metrics = play(state, tables[:, k * size :], stops(k * size, rest))
        parts.append(metrics)
    return state, jax.tree.map(lambda *xs: jnp.concatenate(xs, axis=1), *parts)


def _stretch_size(n: int, stretch: int) -> int:
    """The largest divisor of ``n`` up to ``stretch`` (one loop to compile), unless tiny."""
    best = max(d for d in range(1, min(n, stretch) + 1) if n % d == 0)
    return best if 4 * best >= min(n, stretch) else min(n, stretch)


def _merge_stretches(x):
    """(k, lanes, size, ...) -> (lanes, k * size, ...)."""
    x = jnp.moveaxis(x, 0, 1)
    return x.reshape(x.shape[0], x.shape[1] * x.shape[2], *x.shape[3:])


def _in_groups(fn, n_groups: int, per_run: bool):
    """Runs ``fn`` over consecutive groups of lanes one after another (``lax.map``)."""

    def split(tree):
        return jax.tree.map(
            lambda x: x.reshape(n_groups, x.shape[0] // n_groups, *x.shape[1:]), tree
        )

    def grouped(state, tables, count, params, teachers, lookup):
        lanes = (state, tables, params) + ((teachers, lookup) if per_run else ())
        shared = () if per_run else (teachers, lookup)

        def one(args):
            s, tb, p, *rest = args
            t, lk = rest if per_run else shared
            return fn(s, tb, count, p, t, lk)

        out = jax.lax.map(one, split(lanes))
        return jax.tree.map(lambda x: x.reshape(x.shape[0] * x.shape[1], *x.shape[2:]), out)

    return grouped


# XLA's default copy insertion copies seven small carries of the step loop every step; its
# region analysis sees they can be updated in place (4.8 -> 4.4 us per step of a 50-run group).
# 512-bit vectors where the CPU has them (AVX-512; elsewhere LLVM keeps the widest it has):
# 12.0 -> 13.3 M steps/s on the drift study, one device. Elementwise code, so same results.
CPU_OPTIONS = {
    "xla_cpu_copy_insertion_use_region_analysis": True,
    "xla_cpu_prefer_vector_width": 512,
}


def tuned_jit(fn=None, **jit_kwargs):
    """``jax.jit`` with :data:`CPU_OPTIONS`, or plain ``jax.jit`` where XLA does not know them."""
    if fn is None:
        return functools.partial(tuned_jit, **jit_kwargs)
    tuned = jax.jit(fn, compiler_options=CPU_OPTIONS, **jit_kwargs)
    plain = jax.jit(fn, **jit_kwargs)
    state = {"tuned": True}

    @functools.wraps(fn)
    def call(*args, **kwargs):
        if state["tuned"]:
            try:
                return tuned(*args, **kwargs)
            except jax.errors.JaxRuntimeError as err:
                if "compile option" not in str(err):
                    raise
                state["tuned"] = False
        return plain(*args, **kwargs)

    call.lower = lambda *a, **k: (tuned if state["tuned"] else plain).lower(*a, **k)
    call._cache_size = lambda: tuned._cache_size() + plain._cache_size()
    return call


@stored(tuned_jit, static_argnames=("n", "per_run", "goal_noise", "group", "mesh", "stretch"))
def _advance(
    keys,
    state,
    first,
    count,
    params,
    teachers,
    n: int,
    per_run: bool,
    goal_noise: bool = True,
    group: int = 0,
    mesh: Mesh | None = None,
    stretch: int = STRETCH,
):
    """``count`` (() int32, at most ``n``) episodes of every lane from episode ``first``: groups
    of ``group`` lanes in turn on each device of ``mesh`` (or the default device). The program
    is that of ``n``, so a run's shorter last chunk calls the program of its other chunks; the
    metrics of the episodes from ``count`` on are zeros."""
    t_axis = 0 if per_run else None
    table = lambda k, p, t: stretch_table(k, first, p, n, t)  # noqa: E731
    tables = jax.vmap(table, in_axes=(0, 0, t_axis))(keys, params, teachers)
    rule = params.advice.rule  # static: the same for every lane
    lookup_one = functools.partial(teacher_lookup, rule=rule)
    lookup = jax.vmap(lookup_one)(teachers) if per_run else lookup_one(teachers)
    n_devices = 1 if mesh is None else mesh.size
    n_groups = keys.shape[0] // n_devices // (group or keys.shape[0] // n_devices)
    play = functools.partial(
        play_stretches, stretch=stretch, goal_noise=goal_noise, per_run=per_run
    )
    local = _in_groups(play, n_groups, per_run)
    if mesh is not None:
        runs, shared = PartitionSpec("runs"), PartitionSpec()
        t_spec = runs if per_run else shared
        local = jax.shard_map(
            local,
            mesh=mesh,
            in_specs=(runs, runs, shared, runs, t_spec, t_spec),
            out_specs=runs,
            check_vma=False,  # the step loop mixes per-device lanes with shared constants
        )
    return local(state, tables, count, params, teachers, lookup)


def _init(params: RunParams, n_teachers: int) -> RunState:
    """Every run's :func:`init_state` (zeros), made on the host from its shapes: no program to
    compile or load for it (one per experiment, ~0.1 s each even from the compile cache)."""
    shapes = jax.eval_shape(jax.vmap(lambda p: init_state(p, n_teachers)), params)
    return jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), shapes)


class Layout(NamedTuple):
    """Where each run goes: groups of ``lanes`` consecutive runs, dealt round-robin to devices.

    Consecutive runs of a configuration-major grid are one configuration's seeds, which finish
    at similar times, so they make a group; dealing groups in turn balances the devices (the
    slow configurations come first in the grid). The last run fills the padding.
    """

    order: np.ndarray  # (size,) int: run placed at each lane (padding repeats the last run)
    positions: np.ndarray  # (n_runs,) int: lane of each run
    lanes: int  # runs per group


def layout(n_runs: int, n_devices: int, group: int) -> Layout:
    """The :class:`Layout` of ``n_runs`` runs over ``n_devices`` in groups of up to ``group``,
    a device's share of up to 32 runs padded to 8, 16 or 32 lanes (:data:`SHARED_LANES`) where
    ``group`` allows."""
    lanes = max(1, min(group, _shared(-(-n_runs // n_devices), SHARED_LANES)))
    n_groups = -(-n_runs // lanes)
    n_groups = -(-n_groups // n_devices) * n_devices
    dealt = np.concatenate([np.arange(d, n_groups, n_devices) for d in range(n_devices)])
    order = (dealt[:, None] * lanes + np.arange(lanes)).reshape(-1)
    positions = np.empty(n_runs, np.int64)
    real = order < n_runs
    positions[order[real]] = np.flatnonzero(real)
    return Layout(np.minimum(order, n_runs - 1), positions, lanes)


def _through_keys(fn):
    """``fn`` on an array leaf; a typed key's raw data goes through ``fn`` and is wrapped again."""

    def apply(x):
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            return jax.random.wrap_key_data(fn(jax.random.key_data(x)), impl=jax.random.key_impl(x))
        return fn(x)

    return apply


def _host_take(x, index: np.ndarray):
    """``x[index]`` on the host (NumPy), typed keys included: no small program to compile."""
    return _through_keys(lambda a: np.asarray(a)[index])(x)


def _host_shard(tree, sharding: NamedSharding):
    """``jax.device_put(tree, sharding)`` from host copies, typed keys included: each device's
    share is cut on the host, where a device array would be cut by a small program per leaf."""
    return jax.tree.map(_through_keys(lambda a: jax.device_put(np.asarray(a), sharding)), tree)


def _record(
    out, chunk, positions: np.ndarray, at: int, n_episodes: int, n: int | None = None
) -> EpisodeMetrics:
    """Writes the first ``n`` episodes (default: all) of a chunk's metrics (leading
    (lanes, chunk) axes, runs where the layout put them) into episodes ``[at, at + n)`` of
    ``out`` (leading (runs, n_episodes) axes, runs in grid order), allocated here if None;
    returns ``out``.

    One copy per chunk, straight from each device's buffer into the block's arrays, one slice
    per stretch of runs in consecutive lanes of one device (a group, or a device's share):
    gathering a sharded leaf into one host array first copied the metrics twice. And
    ``np.take`` into the strided slice went through a temporary copy *of the slice*: reading
    the block's untouched pages mapped them to the kernel's zero page, and writing them back
    then faulted every page again, each fault a TLB flush on every core (bias, 2 devices:
    ~0.25 s of 1.3 s).
    """
    if out is None:
        out = _allocate(chunk, len(positions), n_episodes)
    shares = [_pieces(m) for m in jax.tree.leaves(chunk)]
    # cut where any leaf's device share starts (a zero-size leaf can come back unsharded)
    cuts = sorted({start for pieces in shares for start, _ in pieces})
    stretches = _consecutive(positions, cuts)
    for o, pieces in zip(jax.tree.leaves(out), shares, strict=True):
        took = pieces[0][1].shape[1] if n is None else n
        dest = o[:, at : at + took]
        for first, stop, lane in stretches:
            start, piece = next(p for p in reversed(pieces) if p[0] <= lane)
            dest[first:stop] = piece[lane - start : lane - start + stop - first, :took]
    return out


def _pieces(x) -> list[tuple[int, np.ndarray]]:
    """``(first lane, host view)`` of each device's share of ``x`` (a NumPy array: one piece),
    in lane order. On CPU a device buffer is host memory: the views copy nothing."""
    if not isinstance(x, jax.Array) or len(x.addressable_shards) == 1:
        return [(0, np.asarray(x))]
    shards = {s.index[0].start or 0: s.data for s in x.addressable_shards}
    return [(start, np.asarray(shards[start])) for start in sorted(shards)]


def _consecutive(positions: np.ndarray, cuts: Sequence[int] = ()) -> list[tuple[int, int, int]]:
    """``(first run, stop run, first lane)`` of each stretch of runs in consecutive lanes that
    no lane in ``cuts`` starts anew."""
    lanes = np.asarray(positions)
    breaks = (np.diff(lanes) != 1) | np.isin(lanes[1:], np.asarray(cuts, lanes.dtype))
    starts = np.concatenate([[0], np.flatnonzero(breaks) + 1])
    stops = np.concatenate([starts[1:], [len(lanes)]])
    return [(int(a), int(b), int(lanes[a])) for a, b in zip(starts, stops, strict=True)]


def _allocate(like: EpisodeMetrics, n_runs: int, n_episodes: int) -> EpisodeMetrics:
    """Empty host arrays for a block's metrics: leaves of ``like`` with ``(n_runs, n_episodes)``
    leading axes."""
    return jax.tree.map(lambda m: np.empty((n_runs, n_episodes, *m.shape[2:]), m.dtype), like)


def _episodes(metrics: EpisodeMetrics, start: int, stop: int) -> EpisodeMetrics:
    """Episodes ``[start, stop)`` of ``metrics``, copied into contiguous arrays for the
    checkpoint, which serialises them while the next chunk runs (a strided view of a 2.5 MB
    leaf: 5.6 ms to save and hash, against 0.2 ms to copy and 4.8 ms to save and hash)."""
    return jax.tree.map(lambda m: np.ascontiguousarray(m[:, start:stop]), metrics)


def run_block(
    keys: PRNGKey,
    params: RunParams,
    teachers: Teachers | None,
    *,
    per_run_teachers: bool = False,
    chunk: int | None = None,
    mesh: Mesh | None = None,
    block: int = 0,
    resume: Progress | None = None,
    on_chunk: Callable[[Progress], None] | None = None,
    after_chunk: Callable[[int, int], None] | None = None,
    group: int | None = None,
    stretch: int = STRETCH,
) -> tuple[RunState, EpisodeMetrics]:
    """Runs one block of runs to the end, chunk by chunk.

    Each chunk is dispatched before the host takes the one before it (its metrics copied,
    ``on_chunk`` called), so the devices do not wait for that work.

    Args:
      keys: (B,) run keys.
      params: run params with a leading (B,) axis.
      teachers: shared teachers, per-run teachers (leading (B,) axis), or None.
      per_run_teachers: whether ``teachers`` has a run axis.
      chunk: episodes per compiled call (default: the whole run).
      mesh: shard the run axis over this mesh (default: no sharding).
      block: this block's index, passed on to ``on_chunk``.
      resume: a :class:`Progress` of this block to continue from, its ``metrics`` holding every
        episode done so far.
      on_chunk: called after every chunk with the block's :class:`Progress`, while the next
        chunk runs; what it raises drops that next chunk. Making the Progress costs a copy of
        the chunk's metrics and the block's state: pass None where nothing reads it.
      after_chunk: called after every chunk, after ``on_chunk``, with the block's index and
        its next episode; what it raises drops the next chunk, as for ``on_chunk``. It costs
        no copy: for a progress bar or a check for a signal.
      group: runs per device that step together (default :func:`group_for` the devices; 0 is
        every run of a device in one group; consecutive runs: configuration-major grids
        keep a configuration's seeds, which finish at similar times, together).
      stretch: at most this many episodes per step loop inside a chunk (see play_stretches).

    Returns:
      The final state and metrics (host arrays, leading (B, n_episodes) axes).
    """
    n_runs, n_episodes = keys.shape[0], params.n_episodes
    lanes = _lanes(keys, params, teachers, per_run_teachers, mesh, group)
    lay = lanes.layout
    unplace = lambda tree: jax.tree.map(lambda x: _host_take(x, lay.positions), tree)  # noqa: E731
    if resume is None:
        state, first, out = lanes.initial_state(), 0, None
    else:
        state, first = _placed(resume.state, lay), resume.next_episode
        out = _allocate(resume.metrics, n_runs, n_episodes)
        for o, m in zip(jax.tree.leaves(out), jax.tree.leaves(resume.metrics), strict=True):
            o[:, :first] = m
        if mesh is not None:
            state = _host_shard(state, lanes.runs)

    def taken(out, done: _Chunk):
        """The host's share of a finished chunk: its metrics recorded, the callbacks told."""
        out = _record(out, done.metrics, lay.positions, done.first, n_episodes, done.n)
        end = done.first + done.n
        if on_chunk is not None:
            chunk_metrics = _episodes(out, done.first, end)
            on_chunk(Progress(block, end, unplace(jax.device_get(done.state)), chunk_metrics))
        if after_chunk is not None:
            after_chunk(block, end)
        return out

    running, size = None, _program_episodes(n_episodes, chunk)
    for start, take in _chunks(first, n_episodes, chunk):
        state, metrics = lanes.advance(state, start, take, size, stretch)
        if mesh is not None:  # zero-size leaves (no teachers) come back unsharded: recompiles
            state = jax.device_put(state, lanes.runs)
        if running is not None:  # the chunk before, taken while this one runs
            out = taken(out, running)
        running = _Chunk(start, take, state, metrics)
    if running is not None:
        out = taken(out, running)
    return unplace(jax.device_get(state)), out


def chunk_size(n_episodes: int, chunk: int | None) -> int:
    """Episodes per chunk: ``chunk`` (None: all), at most the run's."""
    return min(chunk or n_episodes, n_episodes)


def _shared(size: int, sizes: tuple[int, ...]) -> int:
    """The first of ``sizes`` that holds ``size``; ``size`` itself past the last."""
    return next((s for s in sizes if s >= size), size)


def _program_episodes(n_episodes: int, chunk: int | None) -> int:
    """The episodes of the program every chunk calls: the chunk's, rounded up to one of
    :data:`SHARED_EPISODES` (a chunk plays the first episodes of a longer program)."""
    return _shared(chunk_size(n_episodes, chunk), SHARED_EPISODES)


def _chunks(first: int, n_episodes: int, chunk: int | None) -> list[tuple[int, int]]:
    """(first episode, length) of each chunk from episode ``first``: ``chunk`` episodes each
    (None: all), the last one shorter where they do not divide ``n_episodes`` (it plays the
    first episodes of the others' program)."""
    size = chunk_size(n_episodes, chunk)
    return [(e, min(size, n_episodes - e)) for e in range(first, n_episodes, size)]


class _Chunk(NamedTuple):
    """A chunk dispatched to the devices: its first episode, length and (future) outputs."""

    first: int
    n: int
    state: RunState
    metrics: EpisodeMetrics


def compile_block(
    keys: PRNGKey,
    params: RunParams,
    teachers: Teachers | None,
    *,
    per_run_teachers: bool = False,
    chunk: int | None = None,
    mesh: Mesh | None = None,
    group: int | None = None,
    stretch: int = STRETCH,
) -> None:
    """Compiles (or loads from the compile cache) the step loops :func:`run_block` would run on
    this block, without running them: a later :func:`run_block` of a block of the same shapes
    and statics calls them at once. Arguments as for :func:`run_block`."""
    lanes = _lanes(keys, params, teachers, per_run_teachers, mesh, group)
    size = _program_episodes(params.n_episodes, chunk)  # the one program every chunk calls
    lanes.advance(lanes.initial_state(), 0, size, size, stretch, ready=True)


def compile_first_block(
    keys: PRNGKey,
    params: RunParams,
    teachers: Teachers | None,
    *,
    block: int,
    per_run_teachers: bool = False,
    **compile_kwargs,
) -> None:
    """:func:`compile_block` of the first block :func:`run_blocks` would run (every block but
    perhaps the last has its shapes)."""
    first = block_slices(keys.shape[0], block)[0]
    compile_block(
        *_block_of(keys, params, teachers, first, per_run_teachers),
        per_run_teachers=per_run_teachers,
        **compile_kwargs,
    )


def _block_of(keys, params, teachers, runs: slice, per_run_teachers: bool) -> tuple:
    """The keys, params and teachers of the block of ``runs``, taken on the host."""
    index = np.arange(runs.start, runs.stop)
    take = lambda tree: jax.tree.map(lambda x: _host_take(x, index), tree)  # noqa: E731
    return take(keys), take(params), take(teachers) if per_run_teachers else teachers


class _Lanes(NamedTuple):
    """A block's runs placed on the lanes (and sharded over the mesh): what its calls take."""

    layout: Layout
    keys: PRNGKey
    params: RunParams
    teachers: Teachers | None
    host_params: RunParams  # placed, not sharded: the initial state is made from these
    n_teachers: int
    per_run: bool
    goal_noise: bool
    mesh: Mesh | None
    runs: NamedSharding | None

    def initial_state(self) -> RunState:
        state = _init(self.host_params, self.n_teachers)
        return state if self.mesh is None else _host_shard(state, self.runs)

    def advance(
        self, state: RunState, first: int, take: int, n: int, stretch: int, ready: bool = False
    ):
        """The chunk of ``take`` episodes from ``first`` through the program of ``n`` episodes
        (:func:`_advance`, kept by :mod:`mtjax.engine.programs`); with ``ready``, its program
        made ready, not run. The params it takes say ``n`` episodes, not the run's: the
        program does not read them, and runs of other lengths then share it."""
        call = _advance.compile if ready else _advance
        return call(
            self.keys,
            state,
            jnp.int32(first),
            jnp.int32(take),
            replace(self.params, n_episodes=n),
            self.teachers,
            n=n,
            per_run=self.per_run,
            goal_noise=self.goal_noise,
            group=self.layout.lanes,
            mesh=self.mesh,
            stretch=stretch,
        )


def _placed(tree, lay: Layout):
    """``tree``'s leaves (leading run axis) with the runs where ``lay`` puts them, on the host."""
    return jax.tree.map(lambda x: _host_take(x, lay.order), tree)


def _lanes(keys, params, teachers, per_run_teachers: bool, mesh, group) -> _Lanes:
    n_runs = keys.shape[0]
    n_teachers = 0 if teachers is None else teachers.q.shape[-3]
    n_devices = 1 if mesh is None else mesh.size
    group = group_for(mesh) if group is None else group
    lay = layout(n_runs, n_devices, group or n_runs)
    place = functools.partial(_placed, lay=lay)
    budgeted = bool(np.isfinite(np.asarray(params.advice.budget)).any())
    params = replace(params, advice=replace(params.advice, budgeted=budgeted))
    goal_noise = goal_noise_needed(params, teachers) and bool(
        np.any(np.asarray(params.advice.sigma))
    )
    keys_p, params_p = place(keys), place(params)
    teachers_p = place(teachers) if per_run_teachers else teachers
    host_params, runs = params_p, None
    if mesh is not None:
        runs = NamedSharding(mesh, PartitionSpec("runs"))
        keys_p, params_p = _host_shard((keys_p, params_p), runs)
        # per-run teachers split with their runs; shared ones on every device, placed once
        # for the block rather than moved at each call (a stored program's outputs are
        # committed to its device: mtjax.engine.programs)
        everywhere = NamedSharding(mesh, PartitionSpec())
        teachers_p = _host_shard(teachers_p, runs if per_run_teachers else everywhere)
    return _Lanes(
        lay,
        keys_p,
        params_p,
        teachers_p,
        host_params,
        n_teachers,
        per_run_teachers,
        goal_noise,
        mesh,
        runs,
    )


class Block(NamedTuple):
    """A finished block of runs, as :func:`run_blocks` hands it on."""

    index: int  # 0-based block number
    runs: slice  # the block's runs in the stacked grid (configuration-major)
    state: RunState  # host arrays, leading (block_runs,) axis
    metrics: EpisodeMetrics  # host arrays, (block_runs, n_episodes, ...)

    @property
    def finite(self) -> np.ndarray:
        """(block_runs,) bool: whether each run's Q-table, scores and returns stayed finite."""
        return (
            np.isfinite(self.state.q).all(axis=(1, 2))
            & np.isfinite(self.state.scores.total).all(axis=1)
            & np.isfinite(self.metrics.ret).all(axis=1)
        )


def block_slices(n_runs: int, block: int) -> list[slice]:
    """The runs of each block: consecutive slices of ``block`` runs (the last may be shorter)."""
    return [slice(lo, min(lo + block, n_runs)) for lo in range(0, n_runs, block)]


def run_blocks(
    keys: PRNGKey,
    params: RunParams,
    teachers: Teachers | None,
    *,
    block: int,
    on_block: Callable[[Block], None],
    per_run_teachers: bool = False,
    skip: Callable[[int], bool] | None = None,
    resume: Callable[[int], Progress | None] | None = None,
    **run_block_kwargs,
) -> None:
    """Runs a stacked grid block by block, handing each finished block on and keeping none.

    Memory is bounded by one block, whatever the number of runs: a block's results go to
    ``on_block`` and are dropped here. Every block has the same size but perhaps the last, so
    at most two programs compile.

    Args:
      keys: (R,) run keys.
      params: run params with a leading (R,) axis.
      teachers: shared teachers, per-run teachers (leading (R,) axis), or None.
      block: runs per block.
      on_block: called with each finished :class:`Block`.
      per_run_teachers: whether ``teachers`` has a run axis.
      skip: blocks (by index) not to run, e.g. those already on disk.
      resume: the saved :class:`Progress` of a block, or None to start it afresh.
      **run_block_kwargs: passed on to :func:`run_block` (``chunk``, ``mesh``, ``on_chunk`` ...).
    """
    for b, runs in enumerate(block_slices(keys.shape[0], block)):
        if skip is not None and skip(b):
            continue
        state, metrics = run_block(
            *_block_of(keys, params, teachers, runs, per_run_teachers),
            per_run_teachers=per_run_teachers,
            block=b,
            resume=None if resume is None else resume(b),
            **run_block_kwargs,
        )
        on_block(Block(b, runs, state, metrics))
