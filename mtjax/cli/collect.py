"""``python -m mtjax.collect DIR``: a multirun's jobs side by side, a sharded grid merged.

``DIR`` is a multirun's sweep directory (``hydra.sweep.dir``) or any directory holding job
directories gathered by hand; a job directory is one with Hydra's ``.hydra/overrides.yaml``. The
collection writes into ``DIR``:

- ``sweep_summary.csv``: one row per job × configuration: ``job``, each of the job's overrides as
  a column (``env.drift_interval``, ``selection``, ...), then the columns of its ``summary.csv``;
- ``figures/sweep_<key>.png`` for every swept key (an override whose value differs between
  jobs): mean return and success rate against the key, with 95% confidence bands over runs;
- ``sweep_report.md`` linking them and each job's report, with the jobs that failed listed as
  failed (a failed job never hides the others).

Jobs of a sharded grid (``runs.shards=N``, ``-m runs.shard=range(0,N)``) are merged first into
the study's ordinary outputs (``episodes.parquet`` as a dataset, ``runs.csv``, ``summary.csv``,
``stats.json``, figures, ``report.md``), equal to one process's outputs: at the top of ``DIR``
when the sweep is that one grid, else in ``DIR/grid_<first job>``. A grid with a share absent,
unfinished or of another grid (its checkpoint fingerprint differs) is not merged, and the
collection names what is missing. :mod:`mtjax.cli.callbacks` runs this when a multirun ends.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import pandas as pd
import yaml
from omegaconf import DictConfig, OmegaConf

from mtjax.analysis.tables import DEFAULT_KEYS, config_labels
from mtjax.cli import pipeline
from mtjax.cli.config import build_experiments
from mtjax.cli.report import markdown_table
from mtjax.engine import io

JOB_FILE = "job.json"  # the job's status and error, written by mtjax.cli.callbacks
SHARD_KEY = "runs.shard"
SUMMARY_FILE = "sweep_summary.csv"
REPORT_FILE = "sweep_report.md"


class CollectError(ValueError):
    """Shards that cannot be merged, or a directory without jobs: the message says why."""


@dataclasses.dataclass(frozen=True)
class Job:
    """One job directory of a multirun."""

    num: int  # hydra.job.num
    path: Path
    overrides: tuple[str, ...]  # the job's task overrides (``.hydra/overrides.yaml``)
    config: DictConfig  # its task config (``.hydra/config.yaml``)
    error: str | None  # why it failed; None when it finished

    @property
    def finished(self) -> bool:
        return self.error is None

    @property
    def shards(self) -> int:
        return int(OmegaConf.select(self.config, "runs.shards", default=1) or 1)

    @property
    def shard(self) -> int:
        return int(OmegaConf.select(self.config, "runs.shard", default=0) or 0)


@dataclasses.dataclass(frozen=True)
class Entry:
    """A row group of the sweep summary: one plain job, or the merged shards of one grid."""

    label: str  # the job number, or "0,1,..." for merged shards
    overrides: dict[str, object]  # override key -> value (``runs.shard`` left out)
    raw: tuple[str, ...]  # the overrides as given
    path: Path | None  # the directory with its summary.csv and report.md
    error: str | None = None  # why it has no results


@dataclasses.dataclass(frozen=True)
class Collection:
    """What :func:`collect` wrote, and what it could not merge."""

    files: tuple[Path, ...]
    entries: tuple[Entry, ...]
    problems: tuple[str, ...]  # one line per grid whose shards were not merged


def _override_key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def override_value(override: str) -> object:
    """The value of ``key=value`` as YAML reads it (numbers stay numbers), lists as text."""
    text = override.split("=", 1)[1] if "=" in override else ""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return value if isinstance(value, (int, float, str, bool)) or value is None else text


def _job_error(path: Path) -> str | None:
    if (path / "meta.json").exists():
        return None
    status = path / JOB_FILE
    if status.exists():
        error = json.loads(status.read_text()).get("error")
        if error:
            return error
    return "unfinished: no meta.json (still running, killed or crashed)"


def _job_num(path: Path, fallback: int) -> int:
    hydra_yaml = path / ".hydra" / "hydra.yaml"
    if hydra_yaml.exists():
        num = OmegaConf.select(OmegaConf.load(hydra_yaml), "hydra.job.num", default=None)
        if isinstance(num, int):
            return num
    return int(path.name) if path.name.isdigit() else fallback


def find_jobs(root: str | Path) -> list[Job]:
    """The job directories under ``root`` (any depth), by job number."""
    root = Path(root)
    found = sorted(p.parent.parent for p in root.rglob(".hydra/overrides.yaml"))
    jobs = []
    for i, path in enumerate(p for p in found if p != root):
        overrides = tuple(str(o) for o in OmegaConf.load(path / ".hydra" / "overrides.yaml"))
        config = OmegaConf.load(path / ".hydra" / "config.yaml")
        jobs.append(Job(_job_num(path, i), path, overrides, config, _job_error(path)))
    return sorted(jobs, key=lambda j: (j.num, str(j.path)))


def _grid_key(job: Job) -> tuple[str, ...]:
    return tuple(o for o in job.overrides if _override_key(o) != SHARD_KEY)


def check_shards(jobs: Sequence[Job]) -> list[dict]:
    """The ``shard.json`` of each share of one grid, in shard order.

    Raises:
      CollectError: naming the share that is absent, unfinished or of another grid.
    """
    n = jobs[0].shards
    what = f"the {n} shards of {' '.join(_grid_key(jobs[0])) or 'the grid'}"
    by_index: dict[int, Job] = {}
    for job in jobs:
        if job.shards != n:
            raise CollectError(f"{what}: {job.path} is one of {job.shards} shards, not of {n}")
        if job.shard in by_index:
            raise CollectError(
                f"{what}: shard {job.shard} twice, {by_index[job.shard].path} and {job.path}"
            )
        by_index[job.shard] = job
    absent = [i for i in range(n) if i not in by_index]
    if absent:
        names = ", ".join(f"{SHARD_KEY}={i}" for i in absent)
        raise CollectError(f"{what}: missing shard {names} (no job directory holds it)")
    records = []
    for i in range(n):
        job = by_index[i]
        if not job.finished or not (job.path / pipeline.SHARD_FILE).exists():
            raise CollectError(f"{what}: shard {i} in {job.path} is unfinished ({job.error})")
        records.append(json.loads((job.path / pipeline.SHARD_FILE).read_text()))
    first = records[0]["experiments"]
    for i, rec in enumerate(records[1:], start=1):
        for name, e in first.items():
            other = rec["experiments"].get(name, {}).get("fingerprint")
            if other != e["fingerprint"]:
                raise CollectError(
                    f"{what}: shard {i} in {by_index[i].path} is of another grid "
                    f"({name}: fingerprint {other}, shard 0 has {e['fingerprint']})"
                )
    return records


def _pieces(specs, records: list[dict], frames: list[pd.DataFrame]) -> list[pd.DataFrame]:
    """Every block of every experiment, in run order (one process's order)."""
    pieces = []
    for spec in specs:
        blocks: dict[int, pd.DataFrame] = {}
        for rec, frame in zip(records, frames, strict=True):
            e = rec["experiments"][spec.name]
            rows = frame[frame["experiment"] == spec.name]
            at = 0
            for b in e["blocks"]:
                n_runs = min((b + 1) * e["block"], e["n_runs"]) - b * e["block"]
                size = n_runs * e["n_episodes"]
                blocks[b] = rows.iloc[at : at + size]
                at += size
        pieces += [blocks[b] for b in range(len(blocks))]
    return pieces


def write_dataset(path: Path, pieces: Sequence[pd.DataFrame]) -> Path:
    """Writes ``path`` as a Parquet dataset, one file per piece (``part-00000.parquet``, ...).

    The files are written into a temporary directory that replaces ``path`` at the end, so
    ``path`` is complete or as it was. ``pd.read_parquet(path)`` reads the pieces in order.
    """
    tmp = path.with_name(f".{path.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for i, piece in enumerate(pieces):
        io.write_parquet(tmp / f"part-{i:05d}.parquet", piece)
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
    os.replace(tmp, path)
    return path


def merge_shards(jobs: Sequence[Job], outdir: str | Path) -> pipeline.Study:
    """Merges the shares of one grid into the study's ordinary outputs in ``outdir``.

    Raises:
      CollectError: if a share is absent, unfinished or of another grid.
    """
    started = time.perf_counter()
    records = check_shards(jobs)
    jobs = sorted(jobs, key=lambda j: j.shard)
    first = jobs[0]
    specs = tuple(build_experiments(first.config, first.overrides))
    frames = [pd.read_parquet(j.path / "episodes.parquet") for j in jobs]
    pieces = _pieces(specs, records, frames)
    metas = [json.loads((j.path / "meta.json").read_text()) for j in jobs]
    experiments = {}
    for name, e in metas[0]["experiments"].items():
        merged = dict(e)
        for key in ("teacher_training_s", "compile_run_s", "compile_s"):
            if key in e:
                merged[key] = sum(m["experiments"][name].get(key, 0.0) for m in metas)
        experiments[name] = merged
    return pipeline.write_outputs(
        outdir,
        metas[0]["study"],
        specs,
        [pd.concat(pieces, ignore_index=True)],
        experiments,
        config_yaml=(first.path / "config.yaml").read_text(),
        figures=bool(first.config.report.figures),
        audit=bool(first.config.report.audit),
        advising=bool(first.config.report.get("advising", False)),
        started=started,
        write_episodes=lambda path, _: write_dataset(path, pieces),
        extra_meta={"merged_shards": [str(j.path) for j in jobs]},
    )


def _entry(jobs: Sequence[Job], path: Path | None, error: str | None) -> Entry:
    overrides = {_override_key(o): override_value(o) for o in _grid_key(jobs[0])}
    return Entry(",".join(str(j.num) for j in jobs), overrides, _grid_key(jobs[0]), path, error)


def _entries(root: Path, jobs: list[Job]) -> tuple[list[Entry], list[Path], list[str]]:
    """One entry per plain job and per sharded grid (merged here when it can be)."""
    grids: dict[tuple[str, ...], list[Job]] = {}
    for job in jobs:
        if job.shards > 1:
            grids.setdefault(_grid_key(job), []).append(job)
    plain = [j for j in jobs if j.shards <= 1]
    entries = [_entry([j], j.path if j.finished else None, j.error) for j in plain]
    files, problems = [], []
    for grid in grids.values():
        outdir = root if len(grids) == 1 and not plain else root / f"grid_{grid[0].num}"
        try:
            study = merge_shards(grid, outdir)
        except CollectError as err:
            problems.append(str(err))
            entries.append(_entry(grid, None, f"not merged: {err}"))
            continue
        files += study.files
        entries.append(_entry(grid, outdir, None))
    return sorted(entries, key=_entry_order), files, problems


def _entry_order(entry: Entry) -> int:
    return int(entry.label.split(",")[0])


def count_jobs(entries: Sequence[Entry]) -> int:
    """The job directories behind the entries (a merged grid counts each of its shares)."""
    return sum(len(e.label.split(",")) for e in entries)


def sweep_summary(entries: Sequence[Entry]) -> pd.DataFrame:
    """``job``, the override columns, then ``summary.csv``'s, for every entry with results."""
    keys = list(dict.fromkeys(k for e in entries for k in e.overrides))
    frames = []
    for e in entries:
        if e.path is None or not (e.path / "summary.csv").exists():
            continue
        summary = pd.read_csv(e.path / "summary.csv")
        head = {"job": e.label, **{k: e.overrides.get(k) for k in keys}}
        frames.append(pd.concat([pd.DataFrame([head] * len(summary)), summary], axis=1))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=["job", *keys])


def swept_keys(entries: Sequence[Entry]) -> list[str]:
    """The override keys whose value differs between entries."""
    keys = list(dict.fromkeys(k for e in entries for k in e.overrides))
    return [k for k in keys if len({repr(e.overrides.get(k)) for e in entries}) > 1]


def _link(root: Path, path: Path) -> str:
    return os.path.relpath(path, root)


def sweep_report(root: Path, entries: Sequence[Entry], summary: pd.DataFrame, figures) -> str:
    """The markdown of ``sweep_report.md``."""
    rows = []
    for e in entries:
        best = summary[summary["job"] == e.label] if len(summary) else summary
        row = {"job": e.label, **{k: e.overrides.get(k, "") for k in swept_keys(entries)}}
        if e.error is None and len(best):
            top = best.loc[best["mean_return"].idxmax()]
            label = config_labels(best.reset_index(drop=True), DEFAULT_KEYS)
            report = e.path / "report.md"
            row |= {
                "status": "finished",
                "best configuration": label.iloc[int(best["mean_return"].argmax())],
                "mean return": float(top["mean_return"]),
                "success": float(top["success_rate"]),
                "report": f"[report]({_link(root, report)})" if report.exists() else "",
            }
        else:
            row |= {"status": "**failed**"}
        rows.append(row)
    failed = [e for e in entries if e.error is not None]
    grids = sum("," in e.label for e in entries)
    of = f" ({grids} sharded grid{'s' * (grids > 1)})" if grids else ""
    lines = [
        f"# Sweep `{root}`",
        "",
        f"{count_jobs(entries)} jobs{of}, {len(failed)} failed. "
        f"Every configuration of every job: [{SUMMARY_FILE}]({SUMMARY_FILE}).",
        "",
    ]
    table = pd.DataFrame(rows).astype(object)
    lines += [markdown_table(table.where(table.notna(), "")), ""]
    if failed:
        lines += ["## Failed jobs", ""]
        for e in failed:
            first = (e.error or "").strip().splitlines() or [""]
            lines.append(f"- job {e.label} (`{' '.join(e.raw)}`): {first[-1]}")
        lines.append("")
    if figures:
        lines += ["## Against each swept key", ""]
        lines += [f"![{p.stem}](figures/{p.name})" for p in figures]
    return "\n".join(lines).rstrip() + "\n"


def collect(root: str | Path) -> Collection:
    """Collects the jobs under ``root``: merges sharded grids, then the sweep summary, figures
    and report (see the module docstring).

    Raises:
      CollectError: if ``root`` holds no job directory.
    """
    root = Path(root)
    jobs = find_jobs(root)
    if not jobs:
        raise CollectError(f"{root} holds no job directories (none has .hydra/overrides.yaml)")
    from mtjax.analysis import figures as fig  # matplotlib: loaded to collect, not by each job

    entries, files, problems = _entries(root, jobs)
    summary = sweep_summary(entries)
    files.append(io.write_csv(root / SUMMARY_FILE, summary))
    pictures = []
    for key in swept_keys(entries):
        if len(summary) and key in summary and summary[key].notna().any():
            path = root / "figures" / f"sweep_{_file_name(key)}.png"
            pictures.append(io.write_with(path, lambda p, k=key: fig.sweep_curves(summary, p, k)))
    files += pictures
    text = sweep_report(root, entries, summary, pictures)
    files.append(io.write_text(root / REPORT_FILE, text))
    return Collection(tuple(files), tuple(entries), tuple(problems))


def _file_name(key: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in key)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mtjax.collect DIR``: prints what it wrote; 2 when something was refused."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1 or args[0] in ("-h", "--help"):
        print("usage: python -m mtjax.collect DIR  (a multirun's sweep directory)", file=sys.stderr)
        return 0 if args and args[0] in ("-h", "--help") else 2
    try:
        done = collect(args[0])
    except CollectError as err:
        print(f"mtjax: error: {err}", file=sys.stderr)
        return 2
    failed = sum(e.error is not None for e in done.entries)
    print(
        f"collected {count_jobs(done.entries)} jobs ({failed} failed) into {Path(args[0])}: "
        f"{REPORT_FILE}, {SUMMARY_FILE}"
    )
    for problem in done.problems:
        print(f"mtjax: error: {problem}", file=sys.stderr)
    return 2 if done.problems else 0
