"""Checkpoints of a grid in progress: after every chunk, what is needed to resume it exactly.

Layout of a checkpoint directory::

    fingerprint.txt            what grid this is (a resume of another grid is refused)
    b00000_e0000000-0000100.npz  metrics of block 0, episodes [0, 100) (one file per chunk)
    b00000_state.npz           block 0's carry (Q-tables, scores) and its episode count

Every file is written to a temporary name and renamed, so an interruption leaves either the
previous or the new file, never half of one; the state file is renamed last, so it never points
at metrics that are not on disk.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import jax
import numpy as np

from mtjax.core.credit import Scores
from mtjax.core.errors import ConfigError
from mtjax.engine.execute import Progress
from mtjax.engine.io import atomic_path
from mtjax.engine.rollout import EpisodeMetrics, RunState

_STATE = jax.tree.structure(RunState(q=0, scores=Scores(0, 0, 0, 0)))
_METRICS = jax.tree.structure(EpisodeMetrics(*[0] * len(EpisodeMetrics._fields)))


def fingerprint(*parts) -> str:
    """A short hash of pytrees and plain values (static fields enter through their repr)."""
    h = hashlib.sha256()
    for part in parts:
        leaves, treedef = jax.tree.flatten(part)
        h.update(repr(treedef).encode())
        for leaf in leaves:
            arr = np.asarray(leaf)
            h.update(f"{arr.dtype}{arr.shape}".encode())
            h.update(arr.tobytes())
    return h.hexdigest()[:16]


def atomic_save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Writes ``arrays`` to ``path`` completely or not at all."""
    with atomic_path(path) as tmp:
        np.savez(tmp, **arrays)


def _arrays(tree) -> dict[str, np.ndarray]:
    return {f"a{i}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(tree))}


def _tree(treedef, npz) -> object:
    return jax.tree.unflatten(treedef, [npz[f"a{i}"] for i in range(treedef.num_leaves)])


class Checkpoint:
    """Saves and restores the progress of every block of one grid in ``directory``.

    Args:
      directory: where the files live (created if missing).
      key: the grid's :func:`fingerprint`; an existing checkpoint of another key is refused.
      fresh: discard whatever the directory holds and start afresh.
    """

    def __init__(self, directory: str | Path, key: str, fresh: bool = False):
        self.dir = Path(directory)
        if fresh and self.dir.exists():
            shutil.rmtree(self.dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        stamp = self.dir / "fingerprint.txt"
        if stamp.exists() and stamp.read_text().strip() != key:
            raise ConfigError(
                "checkpoint",
                str(self.dir),
                "a checkpoint of this same grid; it holds another configuration "
                "(start afresh to discard it, or use another run directory)",
            )
        stamp.write_text(key)

    def _state_path(self, block: int) -> Path:
        return self.dir / f"b{block:05d}_state.npz"

    def save(self, progress: Progress) -> None:
        """Stores one chunk's metrics, then the block's carry."""
        b, end = progress.block, progress.next_episode
        start = end - progress.metrics.ret.shape[1]
        chunk = self.dir / f"b{b:05d}_e{start:07d}-{end:07d}.npz"
        atomic_save_npz(chunk, _arrays(progress.metrics))
        state = _arrays(progress.state) | {"next_episode": np.int64(end)}
        atomic_save_npz(self._state_path(b), state)

    def load(self, block: int) -> Progress | None:
        """The saved progress of ``block`` with every episode's metrics so far, or None."""
        path = self._state_path(block)
        if not path.exists():
            return None
        with np.load(path) as npz:
            state, end = _tree(_STATE, npz), int(npz["next_episode"])
        parts, at = [], 0
        for chunk in sorted(self.dir.glob(f"b{block:05d}_e*-*.npz")):
            start, stop = (int(x) for x in chunk.stem.split("_e")[1].split("-"))
            if stop > end:  # written just before an interruption, never committed by the state
                chunk.unlink()
                continue
            if start != at:
                raise RuntimeError(f"checkpoint {self.dir} misses episodes [{at}, {start})")
            with np.load(chunk) as npz:
                parts.append(_tree(_METRICS, npz))
            at = stop
        metrics = jax.tree.map(lambda *xs: np.concatenate(xs, axis=1), *parts)
        return Progress(block, end, state, metrics)

    def discard(self, block: int) -> None:
        """Removes ``block``'s files (once its results are stored elsewhere); the stamp stays."""
        for path in self.dir.glob(f"b{block:05d}_*.npz"):
            path.unlink()
