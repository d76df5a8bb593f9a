"""Running a stack of runs as one compiled program: blocks of runs, chunks of episodes, devices.

The run axis is split into blocks (bounded memory for any number of runs) and sharded over the
local devices with a one-axis mesh; episodes advance in chunks (progress, checkpoints) through one
compiled ``advance`` whose chunk length is static and whose first episode is traced, so nothing
recompiles between chunks or blocks of the same size.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mtjax.rollout import EpisodeMetrics, RunParams, RunState, init_state, run_episodes
from mtjax.teachers import TeacherProfiles, Teachers, train_teachers
from mtjax.types import PRNGKey

PER_RUN_TEACHER_TAG = 0xFFFFFFFF  # folded into a run key for its own teachers; no episode has it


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
    """``(runs_root, teachers_root)``: independent roots of run keys and shared teachers."""
    runs_root, teachers_root = jax.random.split(jax.random.key(seed))
    return runs_root, teachers_root


@functools.partial(jax.jit, static_argnames=("episodes",))
def train_shared(key: PRNGKey, profiles: TeacherProfiles, base: RunParams, episodes: int):
    """Compiled :func:`mtjax.teachers.train_teachers` (one teacher set for an experiment)."""
    return train_teachers(key, profiles, base, episodes)


@functools.partial(jax.jit, static_argnames=("episodes",))
def _train_per_run(keys, profiles: TeacherProfiles, params: RunParams, episodes: int):
    def one(key, p):
        return train_teachers(jax.random.fold_in(key, PER_RUN_TEACHER_TAG), profiles, p, episodes)

    return jax.vmap(one)(keys, params)


@functools.partial(jax.jit, static_argnames=("n", "per_run"))
def _advance(keys, state, first, params, teachers, n: int, per_run: bool):
    t_axis = 0 if per_run else None
    step = functools.partial(run_episodes, n=n)
    return jax.vmap(step, in_axes=(0, 0, None, 0, t_axis))(keys, state, first, params, teachers)


@functools.partial(jax.jit, static_argnames=("n_teachers",))
def _init(params: RunParams, n_teachers: int) -> RunState:
    return jax.vmap(lambda p: init_state(p, n_teachers))(params)


def _take(tree, sl):
    return jax.tree.map(lambda x: x[sl], tree)


def _pad_runs(tree, size: int):
    """Pads the leading run axis to ``size`` by repeating the last run (results discarded)."""

    def pad(x):
        extra = size - x.shape[0]
        return x if extra == 0 else jnp.concatenate([x, jnp.repeat(x[-1:], extra, axis=0)])

    return jax.tree.map(pad, tree)


def _concat(parts: list[EpisodeMetrics]) -> EpisodeMetrics:
    return jax.tree.map(lambda *xs: np.concatenate(xs, axis=1), *parts)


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
) -> tuple[RunState, EpisodeMetrics]:
    """Runs one block of runs to the end, chunk by chunk.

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
      on_chunk: called after every chunk with the block's :class:`Progress`.

    Returns:
      The final state and metrics (host arrays, leading (B, n_episodes) axes).
    """
    n_runs, n_episodes = keys.shape[0], params.n_episodes
    chunk = min(chunk or n_episodes, n_episodes)
    n_teachers = 0 if teachers is None else teachers.q.shape[-3]
    size = n_runs
    if mesh is not None:
        size = -(-n_runs // mesh.size) * mesh.size
    keys_p, params_p = _pad_runs(keys, size), _pad_runs(params, size)
    teachers_p = _pad_runs(teachers, size) if per_run_teachers else teachers
    if resume is None:
        state, first, parts = _init(params_p, n_teachers), 0, []
    else:
        state = _pad_runs(jax.tree.map(jnp.asarray, resume.state), size)
        first, parts = resume.next_episode, [resume.metrics]
    if mesh is not None:
        runs = NamedSharding(mesh, PartitionSpec("runs"))
        keys_p, params_p, state = jax.device_put((keys_p, params_p, state), runs)
        if per_run_teachers:
            teachers_p = jax.device_put(teachers_p, runs)
    while first < n_episodes:
        take = min(chunk, n_episodes - first)  # a shorter last chunk compiles once more
        state, metrics = _advance(
            keys_p, state, jnp.int32(first), params_p, teachers_p, n=take, per_run=per_run_teachers
        )
        parts.append(_take(jax.device_get(metrics), slice(n_runs)))
        first += take
        if on_chunk is not None:
            host_state = _take(jax.device_get(state), slice(n_runs))
            on_chunk(Progress(block, first, host_state, parts[-1]))
    return _take(jax.device_get(state), slice(n_runs)), _concat(parts)
