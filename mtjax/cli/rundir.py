"""The run directory's life cycle: claim it, resume into it, refuse what would lose work.

A study writes ``<run dir>/checkpoint/config.yaml`` before its first run and ``meta.json`` last,
so a directory is either new, in progress (a checkpoint of some config), or finished. Rerunning
the same command in the same ``hydra.run.dir`` resumes an interrupted study; a finished one or
one of another config is refused, so nothing is overwritten silently; ``runs.fresh=true``
discards what is there and starts afresh.
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from mtjax.cli.config import ExperimentSpec
from mtjax.core.errors import ConfigError
from mtjax.engine import footprint, io

log = logging.getLogger(__name__)

# Keys that change neither what a study computes nor its results.
IGNORED = ("runs.fresh", "runs.chunk", "runs.compile_cache", "debug", "report")
FINISHED = "meta.json"


def comparable(cfg: DictConfig) -> dict:
    """The resolved config without the keys in :data:`IGNORED` (and without ``hydra``)."""
    data = OmegaConf.to_container(cfg, resolve=True)
    data.pop("hydra", None)
    for key in IGNORED:
        *parents, leaf = key.split(".")
        node = data
        for p in parents:
            node = node.get(p, {})
        node.pop(leaf, None)
    return data


def _flat(data, prefix: str = "") -> dict[str, object]:
    if not isinstance(data, dict):
        return {prefix: data}
    out = {}
    for k, v in data.items():
        out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def differences(old: dict, new: dict) -> list[str]:
    """``key: old -> new`` for every key whose value differs."""
    a, b = _flat(old), _flat(new)
    return [
        f"{k}: {a.get(k, '<unset>')} -> {b.get(k, '<unset>')}"
        for k in sorted(a.keys() | b.keys())
        if a.get(k) != b.get(k)
    ]


def checkpoint_dir(outdir: str | Path) -> Path:
    return Path(outdir) / "checkpoint"


def claim(outdir: str | Path, cfg: DictConfig, fresh: bool = False) -> bool:
    """Prepares ``outdir`` for the study ``cfg``; True when it resumes an interrupted one.

    Raises:
      ConfigError: the directory holds a finished study, or a checkpoint of another config.
    """
    outdir, ckpt = Path(outdir), checkpoint_dir(outdir)
    stamp = ckpt / "config.yaml"
    if fresh:
        shutil.rmtree(ckpt, ignore_errors=True)
        (outdir / FINISHED).unlink(missing_ok=True)
    if (outdir / FINISHED).exists():
        raise ConfigError(
            "hydra.run.dir",
            str(outdir),
            "a directory without a finished study; this one is finished (rerun with "
            "runs.fresh=true to overwrite it, or pick another hydra.run.dir)",
        )
    mine = comparable(cfg)
    if stamp.exists():
        changed = differences(OmegaConf.to_container(OmegaConf.load(stamp)), mine)
        if changed:
            raise ConfigError(
                "hydra.run.dir",
                str(outdir),
                "a checkpoint of this same config; it holds another one, differing in "
                + "; ".join(changed)
                + " (rerun with runs.fresh=true to discard it)",
            )
        log.info("resuming the interrupted study in %s", outdir)
        return True
    ckpt.mkdir(parents=True, exist_ok=True)
    io.write_text(stamp, OmegaConf.to_yaml(OmegaConf.create(mine)))
    return False


def release(outdir: str | Path) -> None:
    """After a finished study: its checkpoint is no longer needed."""
    shutil.rmtree(checkpoint_dir(outdir), ignore_errors=True)


def check_fits(specs: list[ExperimentSpec], outdir: str | Path) -> None:
    """Refuses a study whose memory or disk estimate exceeds this machine's.

    Raises:
      mtjax.core.errors.ResourceError: with the estimate, what is available and the ways out.
    """
    sizes = [
        footprint.GridSize(
            s.n_configs,
            s.seeds,
            s.base.n_episodes,
            s.base.env.height * s.base.env.width,
            0 if s.teachers is None else s.teachers.n_teachers,
            s.per_run_teachers,
            s.block,
            s.chunk,
        )
        for s in specs
    ]
    needs = footprint.study_needs(sizes, checkpoint=any(s.checkpoint for s in specs))
    parts = "; ".join(f"{s.name}: {size.describe()}" for s, size in zip(specs, sizes, strict=True))
    seeds = sorted({s.seeds for s in specs})
    footprint.check_fits(
        needs,
        what=f"the study ({parts})",
        key="runs.seeds",
        value=seeds[0] if len(seeds) == 1 else seeds,
        disk_at=outdir,
    )
