"""Running a study's experiments and writing its outputs: tables, statistics, figures, report.

Nothing here sees Hydra: the entry point turns the config into :class:`ExperimentSpec` objects
(:func:`mtjax.cli.config.build_experiments`) and calls :func:`run_study`. Every output file is
written atomically (:mod:`mtjax.engine.io`), and only after every experiment has run and passed
the finiteness check, so a failed study leaves no partial result set behind.

A study with ``runs.shards=N runs.shard=i`` runs the i-th share of every experiment's blocks
(:func:`mtjax.engine.study.run_shard`) and writes only what is whole for a share of the runs:
``episodes.parquet``, ``runs.csv``, ``shard.json`` (which blocks of which grid), ``config.yaml``
and ``meta.json``. :func:`write_outputs` then writes the study's ordinary outputs from the
merged shares (``python -m mtjax.collect``, :mod:`mtjax.cli.collect`).
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import logging
import platform
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import jax
import numpy as np
import pandas as pd

from mtjax.analysis.tables import ADVISED_PREFIX, run_table, summary_table, teacher_columns
from mtjax.cli import report
from mtjax.cli.config import ExperimentSpec
from mtjax.cli.workers import Task
from mtjax.engine import io
from mtjax.engine.execute import experiment_keys
from mtjax.engine.results import GridResult
from mtjax.engine.rollout import RANDOM_STREAM
from mtjax.engine.study import Shard, ShardResult, compile_ahead, run_grid, run_shard
from mtjax.engine.training import train_shared
from mtjax.engine.validate import ConfigError, check_finite

log = logging.getLogger(__name__)
SHARD_FILE = "shard.json"

COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)


@dataclasses.dataclass(frozen=True)
class Study:
    """What a study produced: its tables, statistics and where the files are."""

    name: str
    outdir: Path
    specs: tuple[ExperimentSpec, ...]
    runs: pd.DataFrame
    summary: pd.DataFrame
    stats: dict
    meta: dict
    files: tuple[Path, ...]


@contextmanager
def compile_clock() -> Iterator[list[float]]:
    """Collects the seconds JAX spends tracing, lowering and compiling inside the block, in
    this thread."""
    spent: list[float] = []
    mine = threading.get_ident()  # not the compiles of the next experiment, made meanwhile

    def listen(event: str, duration: float, **_) -> None:
        if event in COMPILE_EVENTS and threading.get_ident() == mine:
            spent.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        yield spent
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)


def _shared_teachers(spec: ExperimentSpec):
    """The experiment's teachers, trained once from its seed when they are shared; its
    profiles (trained per run) or None otherwise."""
    if spec.teachers is None or spec.per_run_teachers:
        return spec.teachers
    _, root = experiment_keys(spec.seed)
    return train_shared(root, spec.teachers, spec.base, spec.teacher_episodes)


def _grid_args(spec: ExperimentSpec, teachers) -> dict:
    """The keywords of :func:`mtjax.engine.study.run_grid` (and ``compile_ahead``) a spec sets."""
    return {
        "seeds": spec.seeds,
        "seed": spec.seed,
        "teachers": teachers,
        "teacher_episodes": spec.teacher_episodes,
        "per_run_teachers": spec.per_run_teachers,
        "chunk": spec.chunk,
        "block": spec.block,
    }


def compile_experiment(spec: ExperimentSpec) -> None:
    """Trains the experiment's shared teachers and compiles (or loads) its step loops without
    running them (:func:`mtjax.engine.study.compile_ahead`): :func:`run_study` does so for the
    next experiment while one runs, and :func:`run_grid_of` then starts at once.

    Best effort: a sharded spec is skipped, and an error is left for :func:`run_grid_of` to
    raise where it would have.
    """
    if spec.sharded:
        return
    try:
        compile_ahead(spec.base, spec.axes, **_grid_args(spec, _shared_teachers(spec)))
    except Exception as err:  # noqa: BLE001  run_grid_of meets it again and raises it
        log.debug("%s: not compiled ahead: %s", spec.name, err)


def run_experiment(spec: ExperimentSpec, outdir: Path) -> tuple[pd.DataFrame, dict]:
    """Trains the teachers, runs every configuration × seed, returns the episodes frame.

    :func:`run_grid_of` and the frame of its result.
    """
    result, times = run_grid_of(spec, outdir)
    return result.to_dataframe(**spec.constants), times


def run_grid_of(spec: ExperimentSpec, outdir: Path) -> tuple[GridResult | ShardResult, dict]:
    """Trains the teachers, runs every configuration × seed, returns the result.

    Args:
      spec: the experiment.
      outdir: the study's output directory (checkpoints go to ``outdir/checkpoint/<name>``).

    Returns:
      The result (its ``to_dataframe(**spec.constants)`` is the per-episode frame; of the
      share's runs only, in run order, for a sharded spec) and the wall times in seconds:
      ``teacher_training_s`` (shared teachers only; per-run teachers train inside the run),
      ``compile_run_s`` and its part ``compile_s`` spent compiling; a sharded spec adds
      ``shard``: its :func:`shard_record`.

    Raises:
      mtjax.engine.validate.NumericalError: if a run's Q-table or teacher scores went non-finite.
    """
    times: dict[str, float] = {}
    teachers = spec.teachers
    if teachers is not None and not spec.per_run_teachers:
        start = time.perf_counter()
        teachers = jax.block_until_ready(_shared_teachers(spec))
        times["teacher_training_s"] = time.perf_counter() - start
    log.info(
        "%s: %d configurations x %d seeds x %d episodes",
        spec.name,
        spec.n_configs,
        spec.seeds,
        spec.base.n_episodes,
    )
    checkpoint = outdir / "checkpoint" / spec.name if spec.checkpoint else None
    grid = {**_grid_args(spec, teachers), "progress": None, "checkpoint": checkpoint}
    start = time.perf_counter()
    with compile_clock() as compiling:
        if spec.sharded:
            result = run_shard(spec.base, spec.axes, shard=Shard(spec.shard, spec.shards), **grid)
        else:
            result = run_grid(spec.base, spec.axes, **grid)
    times["compile_run_s"] = time.perf_counter() - start
    times["compile_s"] = sum(compiling)
    if spec.sharded:
        finite = np.ones(len(result.configs) * spec.seeds, bool)
        finite[result.runs] = result.finite
        check_finite(finite.reshape(-1, spec.seeds), result.configs, spec.name)
        times["shard"] = shard_record(spec, result)
    else:
        check_finite(result.finite, result.configs, spec.name)
    return result, times


def shard_record(spec: ExperimentSpec, result) -> dict:
    """What ``shard.json`` says of one experiment's share: enough to merge and check it."""
    return {
        "fingerprint": result.fingerprint,
        "blocks": list(result.blocks),
        "n_blocks": result.n_blocks,
        "block": result.block,
        "n_runs": len(result.configs) * spec.seeds,
        "n_episodes": spec.base.n_episodes,
    }


def align_episodes(frames: Sequence[pd.DataFrame]) -> list[pd.DataFrame]:
    """The frames with the same teacher columns, in the same order: a teacher an experiment
    does not have advised 0 steps in it, as int32 zeros (so pandas never fills millions of rows
    with NaN, as float, to convert them back). No column is copied."""
    cols = dict.fromkeys(c for f in frames for c in teacher_columns(f, ADVISED_PREFIX))
    zeros = lambda f: {c: np.zeros(len(f), np.int32) for c in cols if c not in f}  # noqa: E731
    aligned = [f.assign(**zeros(f)) for f in frames]
    order = list(dict.fromkeys(c for f in aligned for c in f.columns))  # as pd.concat has it
    return [f[order] for f in aligned]


def concat_episodes(frames: Sequence[pd.DataFrame]) -> pd.DataFrame:
    """One episodes frame of every frame's rows, in order (:func:`align_episodes` first)."""
    return pd.concat(align_episodes(frames), ignore_index=True)


def study_runs(
    frames: Sequence[pd.DataFrame], tables: Sequence[pd.DataFrame | None] = ()
) -> pd.DataFrame:
    """:func:`mtjax.analysis.tables.run_table` of the frames' rows taken together.

    Where the frames are alike and no experiment spans two of them (one frame per experiment,
    as a study runs them), each frame's table is made on its own and the tables are put in
    experiment order: the same table, without first copying every episode into one frame.
    ``tables`` may hold a frame's table made already (None: made here), as
    :func:`framed_runs` gives them.
    """
    if len(frames) == 1:
        return tables[0] if tables and tables[0] is not None else run_table(frames[0])
    names = [set(f["experiment"].unique()) for f in frames]
    if not io.alike(frames) or len(set().union(*names)) < sum(map(len, names)):
        return run_table(concat_episodes(frames))
    made = list(tables) or [None] * len(frames)
    runs = pd.concat(
        [run_table(f) if t is None else t for f, t in zip(frames, made, strict=True)],
        ignore_index=True,
    )
    order = np.argsort(runs["experiment"].to_numpy(str), kind="stable")
    return runs.take(order).reset_index(drop=True)


def framed_runs(
    result: GridResult | ShardResult, constants: dict
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """An experiment's episode frame and its :func:`mtjax.analysis.tables.run_table`, made
    while the next experiment runs (the host is mostly waiting for it meanwhile)."""
    frame = result.to_dataframe(**constants)
    return frame, run_table(frame)


def aligned_runs(
    framed: Sequence[tuple[pd.DataFrame, pd.DataFrame]],
) -> tuple[list[pd.DataFrame], list[pd.DataFrame | None]]:
    """The frames of :func:`framed_runs` aligned (:func:`align_episodes`), and each one's run
    table where aligning left its teachers as they were (None: a frame that gained teacher
    columns, whose table :func:`study_runs` makes again). A table does not depend on the order
    of its frame's columns, only on which there are."""
    frames = align_episodes([frame for frame, _ in framed])
    tables = [
        table if teacher_columns(frame) == teacher_columns(aligned) else None
        for (frame, table), aligned in zip(framed, frames, strict=True)
    ]
    return frames, tables


def start_statistics(
    specs: tuple[ExperimentSpec, ...], runs: pd.DataFrame, workers: Executor | None = None
) -> Task[dict]:
    """Starts :func:`mtjax.analysis.stats.study_stats` of every experiment: in a worker while the
    caller goes on, or in this process at ``result()`` (``workers=None``).

    Each experiment's facts (drift, teachers, their rewards) come from its spec
    (:attr:`ExperimentSpec.info`), so Cohen's d finds its baseline and Pearson its rewards.
    """
    return Task(workers, "mtjax.analysis.stats:study_stats", runs, [s.info for s in specs])


def _environment() -> dict:
    return {
        "mtjax": importlib.metadata.version("mtjax"),
        "random_stream": RANDOM_STREAM,
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def run_study(
    specs: list[ExperimentSpec],
    outdir: str | Path,
    *,
    name: str,
    config_yaml: str = "",
    figures: bool = True,
    audit: bool = False,
    advising: bool = False,
    workers: Executor | None = None,
) -> Study:
    """Runs every experiment, then writes the study's outputs into ``outdir``.

    Files: ``episodes.parquet``, ``runs.csv``, ``summary.csv``, ``stats.json``, ``figures/*.png``,
    ``report.md``, ``config.yaml`` and ``meta.json`` (versions, devices, wall times per phase,
    and each experiment's :class:`mtjax.analysis.info.ExperimentInfo` as its ``info``); a share
    of a sharded study writes :func:`write_shard`'s files instead.

    Args:
      specs: the experiments, in the order they run.
      outdir: where the files go (created if missing).
      name: the study's name (an experiment's, or a composite's such as ``paper``).
      config_yaml: the resolved config, written as ``config.yaml``.
      figures: draw the figures whose data exists.
      audit: append ``mtjax.audit.report.audit_markdown`` to the report.
      advising: draw the advising study's figures and add its section to the report.
      workers: processes for the analysis (:func:`write_outputs`).

    Returns:
      The :class:`Study` (with an empty ``summary`` and ``stats`` for a share).
    """
    outdir = Path(outdir)
    specs = tuple(specs)
    started = time.perf_counter()
    framed, experiments = [], {}
    ahead = ThreadPoolExecutor(1, thread_name_prefix="mtjax-compile-ahead")
    framing = ThreadPoolExecutor(1, thread_name_prefix="mtjax-frames")
    compiled = [ahead.submit(compile_experiment, s) for s in specs[1:]]
    try:
        for spec, ready in zip(specs, [None, *compiled], strict=True):
            if ready is not None:
                ready.result()  # its programs are ready (or will compile here)
            result, times = run_grid_of(spec, outdir)
            framed.append(framing.submit(framed_runs, result, spec.constants))
            experiments[spec.name] = {
                **times,
                "n_configs": spec.n_configs,
                "n_runs": spec.n_configs * spec.seeds,
                "overrides": list(spec.overrides),
                "config": spec.config,
                "info": spec.info.to_dict(),
            }
        made = [f.result() for f in framed]
    finally:
        ahead.shutdown(wait=False, cancel_futures=True)
        framing.shutdown(wait=False, cancel_futures=True)
    episodes, tables = aligned_runs(made)  # one frame per experiment: never copied into one
    if any(s.sharded for s in specs):
        return write_shard(outdir, name, specs, episodes, experiments, config_yaml, started, tables)
    return write_outputs(
        outdir,
        name,
        specs,
        episodes,
        experiments,
        config_yaml=config_yaml,
        figures=figures,
        audit=audit,
        advising=advising,
        started=started,
        workers=workers,
        tables=tables,
    )


def _meta(name: str, experiments: dict, **extra) -> dict:
    return {
        "study": name,
        "experiments": experiments,
        "environment": _environment(),
        **extra,
        "wall_s": {
            "teacher_training": sum(e.get("teacher_training_s", 0.0) for e in experiments.values()),
            "compile_run": sum(e["compile_run_s"] for e in experiments.values()),
        },
    }


def write_shard(
    outdir: Path,
    name: str,
    specs: tuple[ExperimentSpec, ...],
    episodes: Sequence[pd.DataFrame],
    experiments: dict,
    config_yaml: str,
    started: float,
    tables: Sequence[pd.DataFrame | None] = (),
) -> Study:
    """Writes one share's files: its episodes and runs, ``shard.json``, config and meta.

    ``shard.json`` holds ``shard``, ``shards`` and per experiment its :func:`shard_record`;
    ``meta.json``, written last, marks the share finished. ``tables``: as for
    :func:`study_runs`.
    """
    runs = study_runs(episodes, tables)
    shard = {
        "shard": specs[0].shard,
        "shards": specs[0].shards,
        "experiments": {n: e.pop("shard") for n, e in experiments.items()},
    }
    files = [
        io.write_parquet(outdir / "episodes.parquet", episodes),
        io.write_csv(outdir / "runs.csv", runs),
        io.write_json(outdir / SHARD_FILE, shard),
        io.write_text(outdir / "config.yaml", config_yaml),
    ]
    meta = _meta(name, experiments, shard={k: shard[k] for k in ("shard", "shards")})
    meta["wall_s"]["total"] = time.perf_counter() - started
    files.append(io.write_json(outdir / "meta.json", meta))
    return Study(name, outdir, specs, runs, pd.DataFrame(), {}, meta, tuple(files))


def write_outputs(
    outdir: str | Path,
    name: str,
    specs: tuple[ExperimentSpec, ...],
    episodes: Sequence[pd.DataFrame],
    experiments: dict,
    *,
    config_yaml: str = "",
    figures: bool = True,
    audit: bool = False,
    advising: bool = False,
    started: float | None = None,
    write_episodes: Callable[[Path, Sequence[pd.DataFrame]], Path] = io.write_parquet,
    extra_meta: dict | None = None,
    workers: Executor | None = None,
    tables: Sequence[pd.DataFrame | None] = (),
) -> Study:
    """Writes a study's outputs from its episodes: tables, statistics, figures, report, meta.

    Args:
      outdir: where the files go.
      name: the study's name.
      specs: its experiments.
      episodes: every episode of every experiment, in run order: frames of the same columns
        (:func:`align_episodes`), each holding whole experiments (one frame per experiment, or
        one of them all).
      experiments: per experiment its wall times, sizes, overrides and config (``meta.json``).
      config_yaml: written as ``config.yaml``.
      figures: draw the figures whose data exists.
      audit: append the audit to the report.
      advising: draw the advising study's figures and add its section to the report.
      started: ``time.perf_counter()`` when the study started (the total wall time).
      write_episodes: writes ``episodes.parquet`` (a file here; a dataset for merged shares).
      extra_meta: more entries of ``meta.json``.
      workers: processes that compute the statistics and the audit and draw the figures
        while the report is written (:func:`mtjax.cli.workers.analysis_workers`); None: all
        of it here.
      tables: each frame's run table where it was made already (:func:`study_runs`).

    Returns:
      The :class:`Study`.
    """
    outdir = Path(outdir)
    started = time.perf_counter() if started is None else started
    start = time.perf_counter()
    # The episodes file is written in a thread while the tables, statistics, figures and report
    # are made: pyarrow encodes and writes it without holding the GIL, and nothing here changes
    # ``episodes``. A failed write raises at ``result()``; leaving the block waits for it.
    with ThreadPoolExecutor(1, thread_name_prefix="mtjax-parquet") as writer:
        parquet = writer.submit(write_episodes, outdir / "episodes.parquet", episodes)
        config_file = io.write_text(outdir / "config.yaml", config_yaml)  # the audit reads it
        runs = study_runs(episodes, tables)
        summary = summary_table(runs)
        statistics = start_statistics(specs, runs, workers)
        audited = report.start_audit(outdir, runs, workers) if audit else None
        drawing = (
            report.start_figures(outdir, specs, episodes, runs, summary, workers)
            if figures
            else report.Drawing([])
        )
        computed = statistics.result()
        stats = {s.name: computed[s.name] for s in specs if s.name in computed}  # specs' order
        files = [
            io.write_csv(outdir / "runs.csv", runs),
            io.write_csv(outdir / "summary.csv", summary),
            io.write_json(outdir / "stats.json", stats),
            config_file,
        ]
        section, drawn = ("", [])
        if advising:
            from mtjax.cli.advising import advising_outputs  # SciPy's statistics: here only

            section, drawn = advising_outputs(outdir, specs, concat_episodes(episodes), runs)
        pictures = [*drawing.paths, *drawn]
        meta = _meta(name, experiments, **(extra_meta or {}))
        meta["wall_s"]["analysis"] = time.perf_counter() - start
        text = report.build_report(
            report.ReportInputs(name, outdir, specs, runs, summary, stats, meta, tuple(pictures)),
            audit=audited.result() if audited is not None else "",
        )
        text = f"{text}\n{section}\n" if section else text
        drawing.wait()
        files = [parquet.result(), *files, *pictures, io.write_text(outdir / "report.md", text)]
        meta["wall_s"]["analysis"] = time.perf_counter() - start
    meta["wall_s"]["total"] = time.perf_counter() - started
    files.append(io.write_json(outdir / "meta.json", meta))
    return Study(name, outdir, specs, runs, summary, stats, meta, tuple(files))


def objective(summary: pd.DataFrame, column: str = "mean_return", over: str = "best") -> float:
    """The value an optimiser sweep maximises or minimises (``report.objective``).

    Args:
      summary: the study's summary table (every experiment's configurations).
      column: a numeric column of it.
      over: ``best``: its value in the configuration of highest mean return (the one
        ``summary_text`` and the report call best); ``mean``: its mean over configurations.

    Returns:
      A float (NaN where the column is NaN, e.g. recovery without drift).

    Raises:
      ConfigError: if the summary has no such column.
    """
    if column not in summary:
        have = [c for c in summary.columns if summary[c].dtype.kind in "iuf"]
        raise ConfigError("report.objective", column, f"a column of summary.csv: {have}")
    values = summary[column].astype(float)
    if over == "mean":
        return float(values.mean())
    return float(values.loc[summary["mean_return"].idxmax()])
