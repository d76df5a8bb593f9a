"""``run_grid``: every configuration × seed of a study in one compiled, vmapped program."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import jax
import numpy as np
from tqdm.auto import tqdm

from mtjax.checkpoint import Checkpoint, fingerprint
from mtjax.execute import (
    Progress,
    _train_per_run,
    experiment_keys,
    run_block,
    run_mesh,
    train_shared,
)
from mtjax.grid import product, run_keys, stack
from mtjax.results import GridResult
from mtjax.rollout import RunParams
from mtjax.teachers import TeacherProfiles, Teachers
from mtjax.validate import check_axes, check_counts, check_run_params, check_teachers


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

    Every input is checked before anything is compiled (:class:`mtjax.validate.ConfigError`).

    Args:
      base: params every run starts from.
      axes: swept values by axis name (see ``mtjax.grid.AXES``), e.g.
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
      checkpoint: a directory to save progress in after every chunk and resume from.
      fresh: discard an existing checkpoint instead of resuming it.
      on_chunk: called with a :class:`mtjax.execute.Progress` after every chunk.

    Returns:
      A :class:`GridResult` with (config, seed, episode[, teacher]) arrays. Results do not
      depend on ``chunk``, ``block``, ``devices`` or on resuming.
    """
    axes = dict(axes or {})
    check_axes(axes)
    check_run_params(base)
    check_counts(
        **{"runs.seeds": seeds, "teachers.episodes": teacher_episodes, "runs.chunk": chunk},
        **{"runs.block": block},
    )
    if isinstance(teachers, TeacherProfiles):
        check_teachers(teachers, base.env.height, base.env.width)
    configs = product(axes)
    params, seed_index = stack(base, configs, seeds)
    runs_root, teachers_root = experiment_keys(seed)
    keys = run_keys(runs_root, params, seed_index)
    trained = _teachers(
        teachers, base, teachers_root, keys, params, teacher_episodes, per_run_teachers
    )
    n_runs = keys.shape[0]
    block = min(block or n_runs, n_runs)
    chunk = min(chunk or base.n_episodes, base.n_episodes)
    store = None
    if checkpoint is not None:
        key = fingerprint(
            base, axes, seeds, seed, teachers, teacher_episodes, per_run_teachers, block
        )
        store = Checkpoint(checkpoint, key, fresh=fresh)
    starts = range(0, n_runs, block)
    bar = tqdm(
        total=len(starts) * -(-base.n_episodes // chunk),
        disable=_quiet(progress),
        desc="episode chunks",
        unit="chunk",
    )
    mesh = run_mesh(devices)
    parts, finite = [], []
    for b, lo in enumerate(starts):
        sub = lambda tree, sl=slice(lo, lo + block): jax.tree.map(lambda x: x[sl], tree)  # noqa: E731
        resume = store.load(b) if store is not None else None
        bar.update(0 if resume is None else -(-resume.next_episode // chunk))

        def tick(p: Progress):
            bar.update(1)
            if store is not None:
                store.save(p)
            if on_chunk is not None:
                on_chunk(p)

        state, metrics = run_block(
            keys[lo : lo + block],
            sub(params),
            sub(trained) if per_run_teachers else trained,
            per_run_teachers=per_run_teachers,
            chunk=chunk,
            mesh=mesh,
            block=b,
            resume=resume,
            on_chunk=tick,
        )
        parts.append(metrics)
        finite.append(
            np.isfinite(state.q).all(axis=(1, 2))
            & np.isfinite(state.scores.total).all(axis=1)
            & np.isfinite(metrics.ret).all(axis=1)
        )
    bar.close()
    return _result(configs, seeds, parts, finite, _names(teachers))


def _quiet(progress: bool | None) -> bool | None:
    return None if progress is None else not progress


def _result(configs, seeds, parts, finite, names) -> GridResult:
    metrics = jax.tree.map(lambda *xs: np.concatenate(xs), *parts)
    shape = (len(configs), seeds)
    arrays = {
        "return": metrics.ret,
        "success": metrics.success,
        "length": metrics.length,
        "advised": metrics.advised,
        "scores": metrics.scores,
    }
    arrays = {k: v.reshape(*shape, *v.shape[1:]) for k, v in arrays.items()}
    return GridResult(configs, arrays, np.concatenate(finite).reshape(shape), names)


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
        return _train_per_run(keys, teachers, params, episodes)
    return train_shared(teachers_root, teachers, base, episodes)
