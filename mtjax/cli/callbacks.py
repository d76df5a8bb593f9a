"""Hydra callbacks: every multirun ends with its jobs collected (:mod:`mtjax.cli.collect`).

``conf/config.yaml`` registers :class:`CollectSweep` under ``hydra.callbacks``. Each job records
its status in ``<job dir>/job.json`` when it ends (in the job's own process, whatever the
launcher); when the multirun ends, the sweep directory gets ``sweep_summary.csv``,
``figures/sweep_<key>.png`` and ``sweep_report.md``, and the shards of a sharded grid are merged.
Hydra skips ``on_multirun_end`` when a job failed (its sweeper re-raises the job's error), so the
collection also runs on the way out of the process, once: a failed job never hides the others.
"""

from __future__ import annotations

import atexit
import logging
import traceback
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn, JobStatus
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig

from mtjax.cli.collect import JOB_FILE, REPORT_FILE, CollectError, collect, count_jobs
from mtjax.engine import io

log = logging.getLogger(__name__)


class CollectSweep(Callback):
    """Writes each job's ``job.json``; collects the sweep directory when the multirun ends."""

    def __init__(self) -> None:
        self.sweep_dir: Path | None = None

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        if config.hydra.mode != RunMode.MULTIRUN:
            return
        failed = job_return.status == JobStatus.FAILED
        error = job_return._return_value if failed else None
        record = {
            "num": config.hydra.job.num,
            "overrides": list(job_return.overrides or ()),
            "status": "failed" if failed else "finished",
            "error": None if error is None else _error_text(error),
        }
        io.write_json(Path(config.hydra.runtime.output_dir) / JOB_FILE, record)

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        self.sweep_dir = Path(config.hydra.sweep.dir)
        atexit.register(self.finish)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        self.finish()

    def finish(self) -> None:
        """Collects the sweep directory, once."""
        root, self.sweep_dir = self.sweep_dir, None
        if root is None or not root.is_dir():
            return
        try:
            done = collect(root)
        except CollectError as err:  # no job ran (the sweep failed before its first job)
            log.debug("mtjax: nothing to collect: %s", err)
            return
        for problem in done.problems:
            log.error("mtjax: error: %s", problem)
        failed = sum(e.error is not None for e in done.entries)
        jobs = count_jobs(done.entries)
        print(f"sweep collected ({jobs} jobs, {failed} failed): {root / REPORT_FILE}")


def _error_text(error: BaseException) -> str:
    lines = traceback.format_exception_only(type(error), error)
    return "".join(lines).strip()
