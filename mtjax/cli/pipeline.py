"""Running a study's experiments and writing its outputs: tables, statistics, figures, report.

Nothing here sees Hydra: the entry point turns the config into :class:`ExperimentSpec` objects
(:func:`mtjax.cli.config.build_experiments`) and calls :func:`run_study`. Every output file is
written atomically (:mod:`mtjax.engine.io`), and only after every experiment has run and passed
the finiteness check, so a failed study leaves no partial result set behind.
"""

from __future__ import annotations

import dataclasses
import logging
import platform
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import jax
import numpy as np
import pandas as pd

from mtjax.analysis.stats import study_stats
from mtjax.analysis.tables import ADVISED_PREFIX, run_table, summary_table, teacher_columns
from mtjax.cli import report
from mtjax.cli.config import ExperimentSpec
from mtjax.engine import io
from mtjax.engine.execute import experiment_keys
from mtjax.engine.study import run_grid
from mtjax.engine.training import train_shared
from mtjax.engine.validate import check_finite

log = logging.getLogger(__name__)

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
    """Collects the seconds JAX spends tracing, lowering and compiling inside the block."""
    spent: list[float] = []

    def listen(event: str, duration: float, **_) -> None:
        if event in COMPILE_EVENTS:
            spent.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        yield spent
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)


def run_experiment(spec: ExperimentSpec, outdir: Path) -> tuple[pd.DataFrame, dict]:
    """Trains the teachers, runs every configuration × seed, returns the episodes frame.

    Args:
      spec: the experiment.
      outdir: the study's output directory (checkpoints go to ``outdir/checkpoint/<name>``).

    Returns:
      The per-episode frame (``GridResult.to_dataframe`` with the spec's constants) and the
      wall times in seconds: ``teacher_training_s`` (shared teachers only; per-run teachers
      train inside the run), ``compile_run_s`` and its part ``compile_s`` spent compiling.

    Raises:
      mtjax.engine.validate.NumericalError: if a run's Q-table or teacher scores went non-finite.
    """
    times: dict[str, float] = {}
    teachers = spec.teachers
    if teachers is not None and not spec.per_run_teachers:
        start = time.perf_counter()
        _, root = experiment_keys(spec.seed)
        teachers = train_shared(root, spec.teachers, spec.base, spec.teacher_episodes)
        teachers = jax.block_until_ready(teachers)
        times["teacher_training_s"] = time.perf_counter() - start
    log.info(
        "%s: %d configurations x %d seeds x %d episodes",
        spec.name,
        spec.n_configs,
        spec.seeds,
        spec.base.n_episodes,
    )
    checkpoint = outdir / "checkpoint" / spec.name if spec.checkpoint else None
    start = time.perf_counter()
    with compile_clock() as compiling:
        result = run_grid(
            spec.base,
            spec.axes,
            seeds=spec.seeds,
            seed=spec.seed,
            teachers=teachers,
            teacher_episodes=spec.teacher_episodes,
            per_run_teachers=spec.per_run_teachers,
            chunk=spec.chunk,
            block=spec.block,
            progress=None,
            checkpoint=checkpoint,
        )
    times["compile_run_s"] = time.perf_counter() - start
    times["compile_s"] = sum(compiling)
    check_finite(result.finite, result.configs, spec.name)
    return result.to_dataframe(**spec.constants), times


def concat_episodes(frames: list[pd.DataFrame]) -> pd.DataFrame:
    """One episodes frame; a teacher an experiment does not have advised 0 steps in it.

    The missing columns are added as int32 zeros before concatenating, so pandas never fills
    millions of rows with NaN (float) to convert them back.
    """
    cols = dict.fromkeys(c for f in frames for c in teacher_columns(f, ADVISED_PREFIX))
    zeros = lambda f: {c: np.zeros(len(f), np.int32) for c in cols if c not in f}  # noqa: E731
    return pd.concat([f.assign(**zeros(f)) for f in frames], ignore_index=True)


def study_statistics(specs: tuple[ExperimentSpec, ...], runs: pd.DataFrame) -> dict:
    """:func:`mtjax.analysis.stats.study_stats` of every experiment, in the order of ``specs``.

    Each experiment's facts (drift, teachers, their rewards) come from its spec
    (:attr:`ExperimentSpec.info`), so Cohen's d finds its baseline and Pearson its rewards.
    """
    stats = study_stats(runs, [s.info for s in specs])
    return {s.name: stats[s.name] for s in specs if s.name in stats}


def _environment() -> dict:
    return {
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
) -> Study:
    """Runs every experiment, then writes the study's outputs into ``outdir``.

    Files: ``episodes.parquet``, ``runs.csv``, ``summary.csv``, ``stats.json``, ``figures/*.png``,
    ``report.md``, ``config.yaml`` and ``meta.json`` (versions, devices, wall times per phase,
    and each experiment's :class:`mtjax.analysis.info.ExperimentInfo` as its ``info``).

    Args:
      specs: the experiments, in the order they run.
      outdir: where the files go (created if missing).
      name: the study's name (an experiment's, or a composite's such as ``paper``).
      config_yaml: the resolved config, written as ``config.yaml``.
      figures: draw the figures whose data exists.
      audit: append ``mtjax.audit.report.audit_markdown`` to the report.

    Returns:
      The :class:`Study`.
    """
    outdir = Path(outdir)
    specs = tuple(specs)
    started = time.perf_counter()
    frames, experiments = [], {}
    for spec in specs:
        frame, times = run_experiment(spec, outdir)
        frames.append(frame)
        experiments[spec.name] = {
            **times,
            "n_configs": spec.n_configs,
            "n_runs": spec.n_configs * spec.seeds,
            "overrides": list(spec.overrides),
            "config": spec.config,
            "info": spec.info.to_dict(),
        }
    start = time.perf_counter()
    episodes = concat_episodes(frames)
    runs = run_table(episodes)
    summary = summary_table(runs)
    stats = study_statistics(specs, runs)
    files = [
        io.write_parquet(outdir / "episodes.parquet", episodes),
        io.write_csv(outdir / "runs.csv", runs),
        io.write_csv(outdir / "summary.csv", summary),
        io.write_json(outdir / "stats.json", stats),
        io.write_text(outdir / "config.yaml", config_yaml),
    ]
    pictures = report.draw_figures(outdir, specs, episodes, runs, summary) if figures else []
    meta = {
        "study": name,
        "experiments": experiments,
        "environment": _environment(),
        "wall_s": {
            "teacher_training": sum(e.get("teacher_training_s", 0.0) for e in experiments.values()),
            "compile_run": sum(e["compile_run_s"] for e in experiments.values()),
            "analysis": time.perf_counter() - start,
        },
    }
    text = report.build_report(
        report.ReportInputs(name, outdir, specs, runs, summary, stats, meta, tuple(pictures)),
        audit=audit,
    )
    files += [*pictures, io.write_text(outdir / "report.md", text)]
    meta["wall_s"]["analysis"] = time.perf_counter() - start
    meta["wall_s"]["total"] = time.perf_counter() - started
    files.append(io.write_json(outdir / "meta.json", meta))
    return Study(name, outdir, specs, runs, summary, stats, meta, tuple(files))
