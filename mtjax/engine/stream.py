"""``stream_grid``: a grid of any size, block by block, each block's episodes written to disk.

``run_grid`` returns every episode of every run in memory; a grid of 100,000 runs holds several
GB of per-episode metrics. ``stream_grid`` runs the same grid (the same runs, bit for bit: a run
depends on its seed and configuration alone) one block at a time and writes each finished block
as one Parquet file, so memory is bounded by a block whatever the number of runs::

    out/
      configs.csv                 one row per configuration (its index is the ``config`` column)
      episodes/block_00000.parquet  one row per run and episode of block 0 (atomic write)
      checkpoint/                 the unfinished block's chunks (see mtjax.engine.checkpoint)
      .mtjax.lock                 held while a process writes here (mtjax.engine.lock)

``pd.read_parquet(out / "episodes")`` reads every block as one frame. Running the same call
again resumes: finished blocks are skipped, the unfinished one continues from its last chunk,
and a directory that holds another grid, or that another live process writes, is refused.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from mtjax.core.teachers import TeacherProfiles, Teachers
from mtjax.engine import io
from mtjax.engine.behind import Behind
from mtjax.engine.checkpoint import Checkpoint
from mtjax.engine.execute import Block
from mtjax.engine.lock import DirectoryLock
from mtjax.engine.results import episode_frame, named_metrics
from mtjax.engine.rollout import RunParams
from mtjax.engine.study import execute, prepare

PART_RUNS = 250  # runs per Parquet row group: a block's frame is made a part at a time


class Streamed(NamedTuple):
    """What :func:`stream_grid` wrote."""

    configs: pd.DataFrame  # one row per configuration
    files: tuple[Path, ...]  # the block files, in run order
    finite: np.ndarray  # (n_configs, n_seeds) bool, as GridResult.finite
    steps: int  # real environment steps of the runs this call ran (skipped blocks: 0)


def block_file(out: str | Path, index: int) -> Path:
    """The Parquet file of block ``index`` under ``out``."""
    return Path(out) / "episodes" / f"block_{index:05d}.parquet"


def stream_grid(
    base: RunParams,
    axes: Mapping[str, Sequence[float]] | None = None,
    *,
    out: str | Path,
    seeds: int = 50,
    seed: int = 0,
    teachers: TeacherProfiles | Teachers | None = None,
    teacher_episodes: int = 1000,
    per_run_teachers: bool = False,
    block: int = 1250,
    chunk: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    progress: bool | None = False,
    fresh: bool = False,
    **constants,
) -> Streamed:
    """Runs a grid like :func:`mtjax.run_grid`, writing each block's episodes to ``out``.

    Args:
      base, axes, seeds, seed, teachers, teacher_episodes, per_run_teachers, chunk, devices,
        progress: as for :func:`mtjax.run_grid`.
      out: the output directory (layout in the module docstring).
      block: runs per block: what memory is bounded by.
      fresh: discard what ``out`` holds instead of resuming it.
      **constants: extra columns of one value in every block file (e.g. ``experiment="drift"``).

    Returns:
      :class:`Streamed`. Each block file has the columns of ``GridResult.to_dataframe`` plus
      ``config`` (the row of ``configs``) and ``finite`` (the run's values stayed finite).
    """
    out = Path(out)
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
        streaming=True,
        disk_at=out,
    )
    with DirectoryLock(out), Checkpoint(out / "checkpoint", grid.fingerprint, fresh) as store:
        return _stream(grid, out, store, seeds, fresh, devices, progress, constants)


def _stream(grid, out: Path, store: Checkpoint, seeds, fresh, devices, progress, constants):
    if fresh:
        for old in out.glob("episodes/block_*.parquet"):
            old.unlink()
    io.write_csv(out / "configs.csv", grid.configs.rename_axis("config").reset_index())
    finite, steps = {}, {}  # of the blocks this call runs

    def save(b: Block) -> None:
        run = np.arange(b.runs.start, b.runs.stop)
        metrics = named_metrics(b.metrics, np.asarray(grid.params.advice.budget)[run])
        finite[b.index], steps[b.index] = b.finite, int(metrics["length"].sum())

        def part(runs: slice) -> pd.DataFrame:  # the block's rows of these runs
            config, n_episodes = run[runs] // seeds, b.metrics.ret.shape[1]
            taken = {k: v[runs] for k, v in metrics.items()}
            frame = episode_frame(grid.configs, config, run[runs] % seeds, taken, **constants)
            frame.insert(len(constants), "config", np.repeat(config, n_episodes))
            frame["finite"] = np.repeat(b.finite[runs], n_episodes)
            return frame

        parts = (slice(i, i + PART_RUNS) for i in range(0, len(run), PART_RUNS))
        io.write_parquet(block_file(out, b.index), map(part, parts))
        store.discard(b.index)

    done = lambda b: block_file(out, b).exists()  # noqa: E731
    # each block's file is written while the next block runs
    with Behind(save, "mtjax-block-files") as files:
        execute(grid, files.submit, devices=devices, progress=progress, store=store, skip=done)
    files = tuple(block_file(out, b) for b in range(grid.n_blocks))
    flags = [finite[b] if b in finite else _finite_runs(f) for b, f in enumerate(files)]
    shape = (len(grid.configs), seeds)
    return Streamed(grid.configs, files, np.concatenate(flags).reshape(shape), sum(steps.values()))


def _finite_runs(path: Path) -> np.ndarray:
    """Each run's ``finite`` flag of a block file, in run order."""
    table = pq.read_table(path, columns=["config", "seed", "finite"]).to_pandas()
    return table.groupby(["config", "seed"], sort=True)["finite"].all().to_numpy()
