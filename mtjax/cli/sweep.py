"""The command line: ``python -m mtjax.sweep +exp=<name> [key=value ...]``.

Hydra composes the config from ``conf/``; :func:`run` turns it into experiments once
(:func:`mtjax.cli.config.build_experiments`), runs them (:func:`mtjax.cli.pipeline.run_study`)
and prints a short summary. Outputs land in Hydra's run directory (``hydra.run.dir``). ``-m``
sweeps what changes the compiled program, e.g. ``-m +exp=drift env.drift_interval=5,10,20``;
lists of numbers (``advice.rho=[0.2,0.6]``) stay inside one vmapped program. A job returns
``report.objective`` (:func:`mtjax.cli.pipeline.objective`), the value an optimiser sweeper such
as ``hydra/sweeper=optuna`` works on; when a multirun ends, ``mtjax.cli.callbacks`` collects
its jobs (``sweep_summary.csv``, ``sweep_report.md``, merged shards).

What a user meets ends in one ``mtjax: error:`` line, no traceback (``debug=true`` shows it):
exit 2 for a study that cannot run as asked (a bad value, too large for this machine, runs gone
non-finite), exit 1 for one the machine stopped (disk full, the run directory in use). SIGTERM
and Ctrl-C stop after the chunk in flight, print the command that resumes, and exit 143 / 130.
Inside a multirun the error line is printed and the error raised instead, so Hydra records the
job as failed and runs the others.
"""

from __future__ import annotations

import logging
import os
import shlex
import signal
import sys
import threading
from collections.abc import Sequence
from concurrent.futures import Executor
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from mtjax.analysis.tables import config_labels
from mtjax.cli import rundir
from mtjax.cli.config import CONF_DIR, build_experiments, register_schema
from mtjax.cli.pipeline import Study, objective, run_study
from mtjax.cli.workers import analysis_workers
from mtjax.core.errors import DirectoryInUse, StorageError
from mtjax.engine import interrupt
from mtjax.engine.compile_cache import use_compile_cache
from mtjax.engine.devices import use_cpu_cores, whole_loops
from mtjax.engine.lock import DirectoryLock
from mtjax.engine.validate import ConfigError, NumericalError


def run(
    cfg: DictConfig,
    outdir: str | Path,
    overrides: Sequence[str] = (),
    workers: Executor | None = None,
) -> Study:
    """Runs the study a composed config describes and writes its outputs into ``outdir``.

    Args:
      cfg: the composed config (from ``hydra.main`` or the compose API).
      outdir: where the outputs go.
      overrides: the overrides ``cfg`` was composed with; a composite experiment composes each
        part with them.
      workers: processes for the analysis (:func:`mtjax.cli.workers.analysis_workers`).

    Returns:
      The :class:`mtjax.cli.pipeline.Study`.
    """
    specs = build_experiments(cfg, tuple(overrides))
    rundir.check_fits(specs, outdir)
    header = "\n".join(f"# {s.name}: {' '.join(s.overrides)}" for s in specs if s.overrides)
    with DirectoryLock(outdir):
        rundir.claim(outdir, cfg, fresh=cfg.runs.fresh)
        study = run_study(
            specs,
            outdir,
            name=cfg.experiment,
            config_yaml=(header + "\n" if header else "") + OmegaConf.to_yaml(cfg, resolve=True),
            figures=cfg.report.figures,
            audit=cfg.report.audit,
            advising=cfg.report.advising,
            workers=workers,
        )
        rundir.release(outdir)
    return study


def resume_command(outdir: str | Path, argv: Sequence[str] | None = None) -> str:
    """The command line that resumes the study in ``outdir``: this one, with its run directory."""
    args = list(sys.argv[1:] if argv is None else argv)
    key, where = "hydra.run.dir", Path(outdir)
    if "-m" in args or "--multirun" in args:  # every job of the sweep resumes in its own dir
        key, where = "hydra.sweep.dir", where.parent
    if not any(a.startswith(f"{key}=") for a in args):
        args.append(f"{key}={where}")
    return shlex.join(["python", *_program(), *args])


def _program() -> list[str]:
    """How this process was started: ``-m mtjax.sweep``, ``-m mtjax.cli.sweep`` or a script."""
    path = Path(sys.argv[0])
    for module in ("mtjax.cli.sweep", "mtjax.sweep"):
        if path.with_suffix("").parts[-len(module.split(".")) :] == tuple(module.split(".")):
            return ["-m", module]
    return [sys.argv[0]]


def interrupted_text(signum: int, outdir: str | Path, checkpoint: bool) -> str:
    """What an interrupted study prints: what is kept and the command that resumes it."""
    name = signal.Signals(signum).name
    if not checkpoint:
        return f"mtjax: interrupted by {name}; nothing was saved (runs.checkpoint=false)"
    return (
        f"mtjax: interrupted by {name}; every finished chunk is saved in "
        f"{rundir.checkpoint_dir(outdir)}\n"
        f"mtjax: to resume, run the same command: {resume_command(outdir)}"
    )


def summary_text(study: Study) -> str:
    """The closing summary: per experiment its size and best configuration, then the outputs."""
    if "shard" in study.meta:
        share = study.meta["shard"]
        runs = len(study.runs)
        return (
            f"shard {share['shard']} of {share['shards']}: {runs} runs (a multirun merges the "
            f"shards when it ends; by hand: python -m mtjax.collect <sweep dir>)\n"
            f"outputs: {study.outdir}"
        )
    rows = []
    for s in study.specs:
        exp = study.summary[study.summary["experiment"] == s.name].reset_index(drop=True)
        best = exp.loc[exp["mean_return"].idxmax()]
        label = config_labels(exp).iloc[int(exp["mean_return"].idxmax())]
        rows.append(
            (s.name, len(exp), int(exp["n_runs"].sum()), label, best.mean_return, best.success_rate)
        )
    width = max(10, *(len(r[3]) for r in rows))
    head = f"{'experiment':<12} {'configs':>7} {'runs':>6}  {'best config':<{width}} "
    lines = [head + f"{'return':>8} {'success':>8}"]
    for name, n_cfg, n_runs, label, ret, success in rows:
        lines.append(
            f"{name:<12} {n_cfg:>7} {n_runs:>6}  {label:<{width}} {ret:>8.2f} {success:>8.1%}"
        )
    total = study.meta["wall_s"]["total"]
    lines.append(f"outputs ({total:.1f} s): {study.outdir}")
    return "\n".join(lines)


register_schema()


# An absolute path: relative to this file, Hydra resolves it as a package when the entry point is
# the shim ``python -m mtjax.sweep``, and finds no conf/ there.
@hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    """The Hydra entry point: one job of a run or multirun.

    Returns:
      ``report.objective`` of the study (None for one shard of a grid), for optimiser sweeps.
    """
    use_cpu_cores()
    whole_loops()
    use_compile_cache(cfg.runs.compile_cache)
    hc = HydraConfig.get()
    outdir = hc.runtime.output_dir
    workers = None
    try:
        workers = analysis_workers()  # forked from their server when there is work for them
        with interrupt.stop_between_chunks():
            study = run(cfg, outdir, list(hc.overrides.task), workers)
    except KeyboardInterrupt as err:  # mtjax.core.errors.Interrupted, or a Ctrl-C outside a grid
        signum = getattr(err, "signum", signal.SIGINT)
        print(interrupted_text(signum, outdir, cfg.runs.checkpoint), file=sys.stderr)
        sys.exit(128 + signum)
    except (ConfigError, NumericalError, StorageError, DirectoryInUse) as err:
        if cfg.debug:
            raise
        print(f"mtjax: error: {err}", file=sys.stderr)  # no traceback (debug=true shows it)
        if isinstance(err, StorageError):
            print(f"mtjax: to resume: {resume_command(outdir)}", file=sys.stderr)
        if hc.mode == RunMode.MULTIRUN:
            raise  # Hydra records the job as failed and goes on with the others
        sys.exit(1 if isinstance(err, StorageError | DirectoryInUse) else 2)
    finally:
        if workers is not None:  # idle by now: they leave at once, and nothing waits at exit
            workers.shutdown(wait=True, cancel_futures=True)
    print(summary_text(study))
    if study.summary.empty:
        return None
    return objective(study.summary, cfg.report.objective, cfg.report.objective_over)


def leave() -> None:
    """Ends the process at once once the command is done, everything it wrote flushed: the
    interpreter's teardown (freeing the study's frames and arrays object by object, JAX's
    backend, the analysis workers' pool) took 0.7-1.1 s here after a paper run. The
    workers leave by themselves when this process is gone. Returns instead, leaving the exit
    to Python, while a thread other than this one is still running."""
    if any(
        t.is_alive() and not t.daemon
        for t in threading.enumerate()
        if t is not threading.current_thread()
    ):
        return
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
    leave()
