"""``run_grid``: every configuration × seed of a study in one compiled, vmapped program.

``run_shard`` runs one of N disjoint shares of the same grid's blocks (one job of a Slurm array,
say): the same runs, bit for bit, as ``run_grid`` would run, since a run's key depends on its
configuration and seed index alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from contextlib import nullcontext
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from mtjax.core.errors import ConfigError
from mtjax.core.teachers import TeacherProfiles, Teachers
from mtjax.core.types import PRNGKey
from mtjax.engine import interrupt
from mtjax.engine.behind import Behind
from mtjax.engine.checkpoint import Checkpoint, grid_key
from mtjax.engine.execute import (
    Block,
    Progress,
    block_slices,
    chunk_size,
    compile_first_block,
    experiment_keys,
    run_blocks,
    run_mesh,
)
from mtjax.engine.footprint import GridSize, check_fits, grid_needs
from mtjax.engine.grid import product, run_keys, stack
from mtjax.engine.mechanisms import check_mechanisms
from mtjax.engine.results import GridResult, episode_frame, named_metrics
from mtjax.engine.rollout import RunParams
from mtjax.engine.training import train_per_run, train_shared
from mtjax.engine.validate import (
    check_axes,
    check_counts,
    check_run_params,
    check_shard,
    check_teachers,
)


def run_grid(
    base: RunParams,
    axes: Mapping[str, Sequence[float]] | None = None,
    *,
    seeds: int = 50,
    seed: int = 0,
    teachers: TeacherProfiles | Teachers | None = None,
    teacher_episodes: int = 1000,
    per_run_teachers: bool = False,
    chunk: int | None = None,
    block: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    progress: bool | None = False,
    checkpoint: str | Path | None = None,
    fresh: bool = False,
    on_chunk: Callable[[Progress], None] | None = None,
) -> GridResult:
    """Runs every configuration of a grid × ``seeds`` seeds.

    Every input is checked before anything is compiled (:class:`mtjax.engine.validate.ConfigError`),
    and so is the grid's size against this machine's memory and disk
    (:class:`mtjax.core.errors.ResourceError`, see :mod:`mtjax.engine.footprint`). Run inside
    :func:`mtjax.engine.interrupt.stop_between_chunks`, SIGTERM and Ctrl-C stop it after the
    chunk in flight, saved (:class:`mtjax.core.errors.Interrupted`).

    Args:
      base: params every run starts from.
      axes: swept values by axis name (see ``mtjax.engine.grid.AXES``), e.g.
        ``{"rho": [0.2, 0.6, 1.0], "omega": [0.2, 0.6, 1.0]}``; their Cartesian product is the
        set of configurations. None runs ``base`` alone.
      seeds: runs per configuration.
      seed: the experiment seed.
      teachers: profiles to train teachers from (once for the experiment from ``seed``, or per
        run with ``per_run_teachers``), already trained teachers, or None for Q-learning alone.
      teacher_episodes: training episodes per teacher.
      per_run_teachers: train fresh teachers for every run from the run's key.
      chunk: episodes per compiled call (default: all).
      block: runs per compiled call (default: all); bounds memory for very large grids.
      devices: shard the run axis over these (default: all local devices).
      progress: show a progress bar over chunks (None: only on a terminal).
      checkpoint: a directory to save progress in after every chunk and resume from; it is
        locked while the grid runs (:class:`mtjax.core.errors.DirectoryInUse`).
      fresh: discard an existing checkpoint instead of resuming it.
      on_chunk: called with a :class:`mtjax.engine.execute.Progress` after every chunk.

    Returns:
      A :class:`GridResult` with (config, seed, episode[, teacher]) arrays. Results do not
      depend on ``chunk``, ``block``, ``devices`` or on resuming.
    """
    grid = prepare(
        base,
        axes,
        seeds,
        seed,
        teachers,
        teacher_episodes,
        per_run_teachers,
        chunk,
        block,
        disk_at=checkpoint,
    )
    blocks = _blocks(grid, checkpoint, fresh, devices=devices, progress=progress, on_chunk=on_chunk)
    budget = np.asarray(grid.params.advice.budget)
    return _result(grid.configs, seeds, blocks, _names(teachers), budget)


def compile_ahead(
    base: RunParams,
    axes: Mapping[str, Sequence[float]] | None = None,
    *,
    seeds: int = 50,
    seed: int = 0,
    teachers: TeacherProfiles | Teachers | None = None,
    teacher_episodes: int = 1000,
    per_run_teachers: bool = False,
    chunk: int | None = None,
    block: int | None = None,
    devices: Sequence[jax.Device] | None = None,
) -> None:
    """Compiles (or loads) the step loops :func:`run_grid` of the same arguments would run,
    without running them, so that its calls start at once. A study compiles its next
    experiment so while one runs (:func:`mtjax.cli.pipeline.run_study`); XLA compiles on about
    one core, and the running experiment's step loops leave little of the other idle.
    """
    grid = prepare(
        base, axes, seeds, seed, teachers, teacher_episodes, per_run_teachers, chunk, block
    )
    compile_first_block(
        grid.keys,
        grid.params,
        grid.teachers,
        block=grid.block,
        per_run_teachers=grid.per_run_teachers,
        chunk=grid.chunk,
        mesh=run_mesh(devices),
    )


def _blocks(grid: Prepared, checkpoint, fresh: bool, **execute_kwargs) -> list[Block]:
    """Every block :func:`execute` runs of ``grid``, checkpointed in ``checkpoint`` (or not),
    holding the checkpoint's lock while they run."""
    store = None if checkpoint is None else Checkpoint(checkpoint, grid.fingerprint, fresh=fresh)
    blocks: list[Block] = []
    with store or nullcontext():
        execute(grid, blocks.append, store=store, **execute_kwargs)
    return blocks


class Shard(NamedTuple):
    """The ``index``-th of ``count`` disjoint shares of a grid: blocks ``b % count == index``.

    Dealing blocks round-robin rather than in contiguous ranges balances the shares, since a
    configuration-major grid puts its slow configurations (low ρ, ω) together.
    """

    index: int
    count: int

    def owns(self, block: int) -> bool:
        return block % self.count == self.index

    def blocks(self, n_blocks: int) -> list[int]:
        """The blocks of a grid of ``n_blocks`` blocks that this share runs."""
        return [b for b in range(n_blocks) if self.owns(b)]


class ShardResult(NamedTuple):
    """Per-episode metrics of the runs of one :class:`Shard`, in run order."""

    configs: pd.DataFrame  # one row per configuration of the whole grid
    runs: np.ndarray  # (r,) int: each run's index in the grid (configuration-major)
    metrics: dict[str, np.ndarray]  # named_metrics arrays, leading (r, n_episodes) axes
    finite: np.ndarray  # (r,) bool: whether each run's values stayed finite
    seeds: int  # runs per configuration
    blocks: tuple[int, ...]  # the grid's blocks this share ran
    n_blocks: int  # blocks of the whole grid
    block: int  # runs per block
    fingerprint: str  # the grid's checkpoint fingerprint: equal for every share of one grid

    def to_dataframe(self, **constants) -> pd.DataFrame:
        """The rows ``GridResult.to_dataframe`` has for these runs, in the same order."""
        runs = self.runs
        return episode_frame(
            self.configs, runs // self.seeds, runs % self.seeds, self.metrics, **constants
        )


def shard_block(n_runs: int, shards: int, block: int | None = None) -> int:
    """Runs per block of a grid of ``n_runs`` runs split into ``shards`` shares.

    Args:
      n_runs: the grid's runs.
      shards: the number of shares.
      block: runs per block as given (None: the runs divided evenly over the shares).

    Raises:
      ConfigError: if the blocks are fewer than the shares (some share would run nothing).
    """
    block = min(block or -(-n_runs // shards), n_runs)
    n_blocks = -(-n_runs // block)
    if n_blocks < shards:
        allowed = f"at most the grid's {n_blocks} blocks ({n_runs} runs in blocks of {block})"
        raise ConfigError("runs.shards", shards, allowed + "; fewer shards or a smaller runs.block")
    return block


def run_shard(
    base: RunParams,
    axes: Mapping[str, Sequence[float]] | None = None,
    *,
    shard: Shard,
    seeds: int = 50,
    seed: int = 0,
    teachers: TeacherProfiles | Teachers | None = None,
    teacher_episodes: int = 1000,
    per_run_teachers: bool = False,
    chunk: int | None = None,
    block: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    progress: bool | None = False,
    checkpoint: str | Path | None = None,
    fresh: bool = False,
) -> ShardResult:
    """Runs the blocks of one :class:`Shard` of the grid :func:`run_grid` would run.

    Args:
      base, axes, seeds, seed, teachers, teacher_episodes, per_run_teachers, chunk, devices,
        progress, checkpoint, fresh: as for :func:`run_grid`.
      shard: which share of the blocks to run.
      block: runs per block (default: the runs divided evenly over the shares). Every share
        of one grid must be given the same value.

    Returns:
      A :class:`ShardResult`; the shares' runs together are the grid's, bit for bit.

    Raises:
      ConfigError: if the grid has fewer blocks than shares, or ``shard`` is out of range.
    """
    check_shard(shard.count, shard.index)
    n_runs = math.prod(len(v) for v in (axes or {}).values()) * seeds
    block = shard_block(n_runs, shard.count, block)
    grid = prepare(
        base,
        axes,
        seeds,
        seed,
        teachers,
        teacher_episodes,
        per_run_teachers,
        chunk,
        block,
        disk_at=checkpoint,
    )
    skip = lambda b: not shard.owns(b)  # noqa: E731
    blocks = _blocks(grid, checkpoint, fresh, devices=devices, progress=progress, skip=skip)
    # One block (the default) is used as it is: concatenating one array would copy it.
    join = lambda *xs: xs[0] if len(xs) == 1 else np.concatenate(xs)  # noqa: E731
    metrics = jax.tree.map(join, *(b.metrics for b in blocks))
    runs = np.concatenate([np.arange(b.runs.start, b.runs.stop) for b in blocks])
    budget = np.asarray(grid.params.advice.budget)[runs]
    return ShardResult(
        configs=grid.configs,
        runs=runs,
        metrics=named_metrics(metrics, budget),
        finite=np.concatenate([b.finite for b in blocks]),
        seeds=seeds,
        blocks=tuple(b.index for b in blocks),
        n_blocks=grid.n_blocks,
        block=grid.block,
        fingerprint=grid.fingerprint,
    )


class Prepared(NamedTuple):
    """A checked grid, stacked, keyed and with its teachers trained: ready to run."""

    configs: pd.DataFrame  # one row per configuration
    params: RunParams  # leading (R,) axis, configuration-major
    keys: PRNGKey  # (R,) run keys
    teachers: Teachers | None  # shared, per-run (leading (R,) axis) or None
    per_run_teachers: bool
    block: int  # runs per block
    chunk: int  # episodes per chunk
    fingerprint: str  # what a checkpoint of this grid is stamped with

    @property
    def n_blocks(self) -> int:
        """Blocks the runs are played in (the last may be shorter)."""
        return len(block_slices(self.keys.shape[0], self.block))


def prepare(
    base,
    axes,
    seeds,
    seed,
    teachers,
    teacher_episodes,
    per_run_teachers,
    chunk,
    block,
    *,
    streaming: bool = False,
    disk_at: str | Path | None = None,
) -> Prepared:
    """Checks every input (before anything compiles), then stacks, keys and trains teachers.

    ``streaming`` (one block's episodes in memory, every block's written) and ``disk_at`` (where
    checkpoints and files go) say what the footprint check counts.
    """
    axes = dict(axes or {})
    check_axes(axes, base)
    check_run_params(base)
    check_counts(
        **{"runs.seeds": seeds, "teachers.episodes": teacher_episodes, "runs.chunk": chunk},
        **{"runs.block": block},
    )
    if isinstance(teachers, TeacherProfiles):
        check_teachers(teachers, base.env.height, base.env.width)
    check_mechanisms(base, _n_teachers(teachers))
    configs = product(axes, base)
    size = GridSize(
        len(configs),
        seeds,
        base.n_episodes,
        base.env.height * base.env.width,
        _n_teachers(teachers),
        per_run_teachers,
        block,
        chunk,
    )
    needs = grid_needs(
        size, holds_all=not streaming, checkpoint=disk_at is not None, files=streaming
    )
    check_fits(
        needs, what=f"the grid ({size.describe()})", key="seeds", value=seeds, disk_at=disk_at
    )
    params, seed_index = stack(base, configs, seeds)
    runs_root, teachers_root = experiment_keys(seed)
    keys = run_keys(runs_root, params, seed_index)
    trained = _teachers(
        teachers, base, teachers_root, keys, params, teacher_episodes, per_run_teachers
    )
    n_runs = keys.shape[0]
    block = min(block or n_runs, n_runs)
    key = grid_key(base, axes, seeds, seed, teachers, teacher_episodes, per_run_teachers, block)
    chunk = chunk_size(base.n_episodes, chunk)
    return Prepared(configs, params, keys, trained, per_run_teachers, block, chunk, key)


def execute(
    grid: Prepared,
    on_block: Callable[[Block], None],
    *,
    devices: Sequence[jax.Device] | None = None,
    progress: bool | None = False,
    store: Checkpoint | None = None,
    on_chunk: Callable[[Progress], None] | None = None,
    skip: Callable[[int], bool] | None = None,
) -> None:
    """Runs a prepared grid block by block, with a progress bar over chunks and checkpoints."""
    n_chunks = -(-grid.params.n_episodes // grid.chunk)
    todo = [b for b in range(grid.n_blocks) if skip is None or not skip(b)]
    bar = tqdm(
        total=len(todo) * n_chunks, disable=_quiet(progress), desc="episode chunks", unit="chunk"
    )

    def resume(b: int) -> Progress | None:
        saved = store.load(b) if store is not None else None
        bar.update(0 if saved is None else -(-saved.next_episode // grid.chunk))
        return saved

    saves = None if store is None else Behind(store.save, "mtjax-checkpoint")

    def told(p: Progress) -> None:
        if saves is not None:
            saves.submit(p)  # saved while the next chunk runs
        if on_chunk is not None:
            on_chunk(p)

    def tick(block: int, next_episode: int) -> None:
        bar.update(1)
        interrupt.check()  # a SIGTERM or Ctrl-C while the chunk ran: stop, it is saved

    def finished(b: Block) -> None:
        if saves is not None:
            saves.wait()  # on_block may discard the block's checkpoint files
        on_block(b)

    interrupt.check()
    with saves or nullcontext():
        run_blocks(
            grid.keys,
            grid.params,
            grid.teachers,
            block=grid.block,
            on_block=finished,
            per_run_teachers=grid.per_run_teachers,
            skip=skip,
            resume=resume,
            chunk=grid.chunk,
            mesh=run_mesh(devices),
            # a Progress copies the chunk: made only where a checkpoint or the caller reads it
            on_chunk=told if saves is not None or on_chunk is not None else None,
            after_chunk=tick,
        )
    bar.close()


def _quiet(progress: bool | None) -> bool | None:
    return None if progress is None else not progress


def _result(configs, seeds, blocks: list[Block], names, budget: np.ndarray) -> GridResult:
    # One block (the default) is used as it is: concatenating one array would copy it.
    join = lambda *xs: xs[0] if len(xs) == 1 else np.concatenate(xs)  # noqa: E731
    metrics = jax.tree.map(join, *(b.metrics for b in blocks))
    shape = (len(configs), seeds)
    named = named_metrics(metrics, budget)
    arrays = {k: v.reshape(*shape, *v.shape[1:]) for k, v in named.items()}
    finite = np.concatenate([b.finite for b in blocks]).reshape(shape)
    return GridResult(configs, arrays, finite, names)


def _n_teachers(teachers) -> int:
    if teachers is None:
        return 0
    if isinstance(teachers, TeacherProfiles):
        return teachers.n_teachers
    return teachers.q.shape[-3]


def _names(teachers) -> tuple[str, ...]:
    if teachers is None:
        return ()
    if isinstance(teachers, TeacherProfiles):
        return teachers.names
    return tuple(f"T{i}" for i in range(teachers.q.shape[0]))


def _teachers(teachers, base, teachers_root, keys, params, episodes, per_run):
    if teachers is None or isinstance(teachers, Teachers):
        if per_run and teachers is not None:
            raise ValueError("per_run_teachers needs TeacherProfiles to train from, not Teachers")
        return teachers
    if per_run:
        return train_per_run(keys, teachers, params, episodes)
    return train_shared(teachers_root, teachers, base, episodes)
