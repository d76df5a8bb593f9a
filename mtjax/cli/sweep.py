"""The command line: ``python -m mtjax.sweep +exp=<name> [key=value ...]``.

Hydra composes the config from ``conf/``; :func:`run` turns it into experiments once
(:func:`mtjax.cli.config.build_experiments`), runs them (:func:`mtjax.cli.pipeline.run_study`)
and prints a short summary. Outputs land in Hydra's run directory (``hydra.run.dir``). ``-m``
sweeps what changes the compiled program, e.g. ``-m +exp=drift env.drift_interval=5,10,20``;
lists of numbers (``advice.rho=[0.2,0.6]``) stay inside one vmapped program. A job returns
``report.objective`` (:func:`mtjax.cli.pipeline.objective`), the value an optimiser sweeper such
as ``hydra/sweeper=optuna`` works on; when a multirun ends, ``mtjax.cli.callbacks`` collects
its jobs (``sweep_summary.csv``, ``sweep_report.md``, merged shards).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from mtjax.analysis.tables import config_labels
from mtjax.cli import rundir
from mtjax.cli.config import CONF_DIR, build_experiments, register_schema
from mtjax.cli.pipeline import Study, objective, run_study
from mtjax.engine.compile_cache import use_compile_cache
from mtjax.engine.devices import use_cpu_cores
from mtjax.engine.validate import ConfigError, NumericalError


def run(cfg: DictConfig, outdir: str | Path, overrides: Sequence[str] = ()) -> Study:
    """Runs the study a composed config describes and writes its outputs into ``outdir``.

    Args:
      cfg: the composed config (from ``hydra.main`` or the compose API).
      outdir: where the outputs go.
      overrides: the overrides ``cfg`` was composed with; a composite experiment composes each
        part with them.

    Returns:
      The :class:`mtjax.cli.pipeline.Study`.
    """
    specs = build_experiments(cfg, tuple(overrides))
    header = "\n".join(f"# {s.name}: {' '.join(s.overrides)}" for s in specs if s.overrides)
    rundir.claim(outdir, cfg, fresh=cfg.runs.fresh)
    study = run_study(
        specs,
        outdir,
        name=cfg.experiment,
        config_yaml=(header + "\n" if header else "") + OmegaConf.to_yaml(cfg, resolve=True),
        figures=cfg.report.figures,
        audit=cfg.report.audit,
    )
    rundir.release(outdir)
    return study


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


@hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    """The Hydra entry point: one job of a run or multirun.

    Returns:
      ``report.objective`` of the study (None for one shard of a grid), for optimiser sweeps.
    """
    use_cpu_cores()
    use_compile_cache(cfg.runs.compile_cache)
    hc = HydraConfig.get()
    try:
        study = run(cfg, hc.runtime.output_dir, list(hc.overrides.task))
    except (ConfigError, NumericalError) as err:
        if cfg.debug:
            raise
        print(f"mtjax: error: {err}", file=sys.stderr)  # no traceback (debug=true shows it)
        if hc.mode == RunMode.MULTIRUN:
            raise  # Hydra records the job as failed and goes on with the others
        sys.exit(2)
    print(summary_text(study))
    if study.summary.empty:
        return None
    return objective(study.summary, cfg.report.objective, cfg.report.objective_over)


if __name__ == "__main__":
    main()
