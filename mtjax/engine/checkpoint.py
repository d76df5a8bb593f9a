"""Checkpoints of a grid in progress: after every chunk, what is needed to resume it exactly.

Layout of a checkpoint directory::

    fingerprint.txt                  what grid this is (a resume of another grid is refused)
    .mtjax.lock                      held while a process uses the directory (mtjax.engine.lock)
    b00000_e0000000-0000100.npz      metrics of block 0, episodes [0, 100) (one file per chunk)
    b00000_s0000100.npz              block 0's carry (Q-tables, scores) after episode 100
    b00000_e0000000-0000100.sha256   the chunk's commit record: the SHA-256 of both files

Every file is written to a temporary name, synced and renamed (:mod:`mtjax.engine.io`), so an
interruption leaves either the previous or the new file, never half of one. The commit record is
written last: a chunk counts only once its record is on disk, and its files are read back only
if their checksums match it. A damaged file (truncated, bytes flipped) is named in a warning and
the block resumes from the last sound state before it, recomputing what follows (the same
episodes, bit for bit, since a run depends on its key alone); with no sound state left, the
block starts afresh. The carry of the two latest chunks is kept, the older ones removed.
"""

from __future__ import annotations

import hashlib
import io as bytes_io
import logging
import re
import shutil
from pathlib import Path

import jax
import numpy as np

from mtjax.core.credit import Scores
from mtjax.core.errors import ConfigError
from mtjax.engine import io
from mtjax.engine.execute import Progress
from mtjax.engine.lock import LOCK_NAME, DirectoryLock
from mtjax.engine.rollout import RANDOM_STREAM, EpisodeMetrics, RunState

log = logging.getLogger(__name__)

_STATE = jax.tree.structure(RunState(q=0, scores=Scores(*[0] * len(Scores._fields))))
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


def grid_key(*parts) -> str:
    """A checkpoint's key: the random streams' version, a colon, and the :func:`fingerprint` of
    ``parts``. A checkpoint of another version holds runs that cannot go on with these numbers."""
    return f"{RANDOM_STREAM}:{fingerprint(*parts)}"


def _stream_of(key: str) -> str:
    """The random streams' version a :func:`grid_key` begins with; keys without one are 1's."""
    head, colon, _ = key.rpartition(":")
    return head if colon else "1"


def _other(held: str, key: str) -> str:
    """Why a checkpoint keyed ``held`` cannot be continued by a grid keyed ``key``."""
    way_out = "start afresh to discard it, or use another run directory"
    was, now = _stream_of(held), _stream_of(key)
    if was != now:
        return (
            f"a checkpoint of this mtjax's random streams; its runs drew stream {was} and this "
            f"mtjax draws stream {now}, so they cannot go on with the same numbers ({way_out})"
        )
    return f"a checkpoint of this same grid; it holds another configuration ({way_out})"


def npz_bytes(arrays: dict[str, np.ndarray]) -> memoryview:
    """``arrays`` as the bytes of an ``.npz`` file (a view of its buffer: not copied again)."""
    buf = bytes_io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getbuffer()


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _arrays(tree) -> dict[str, np.ndarray]:
    """A tree's leaves as ``a0, a1, ...``, each integer leaf in the narrowest integer dtype that
    holds its values (a step count or advised steps fit a byte: ~40% of a chunk's metrics), its
    own dtype listed in ``dtypes`` for :func:`_restored`."""
    arrays, dtypes = {}, []
    for i, x in enumerate(jax.tree.leaves(tree)):
        x = np.asarray(x)
        if x.dtype.kind in "iu" and x.size:
            narrow = _narrowest(int(x.min()), int(x.max()))
            if narrow.itemsize < x.dtype.itemsize:
                dtypes.append(f"a{i}:{x.dtype.str}")
                x = x.astype(narrow)
        arrays[f"a{i}"] = x
    return arrays | ({"dtypes": np.array(dtypes)} if dtypes else {})


def _narrowest(lo: int, hi: int) -> np.dtype:
    """The smallest integer dtype that holds ``lo`` and ``hi`` (unsigned where ``lo >= 0``)."""
    kinds = "uint8 uint16 uint32 uint64" if lo >= 0 else "int8 int16 int32 int64"
    fits = (np.dtype(k) for k in kinds.split())
    return next((d for d in fits if np.iinfo(d).min <= lo and hi <= np.iinfo(d).max), np.int64)


def _restored(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The arrays of :func:`_arrays` in their own dtypes again (a file without ``dtypes``, as
    written before integers were narrowed, is read as it is)."""
    arrays = dict(arrays)
    for entry in arrays.pop("dtypes", ()):
        name, dtype = str(entry).split(":")
        arrays[name] = arrays[name].astype(dtype)
    return arrays


def _tree(treedef, npz) -> object:
    return jax.tree.unflatten(treedef, [npz[f"a{i}"] for i in range(treedef.num_leaves)])


_EPISODE = re.compile(r"^b(\d{5})_(?:e\d{7}-|s)(\d{7})$")  # block and last episode of a file


class Checkpoint:
    """Saves and restores the progress of every block of one grid in ``directory``.

    Holds the directory's lock from construction to :meth:`close` (also a context manager).

    Args:
      directory: where the files live (created if missing).
      key: the grid's :func:`grid_key`; an existing checkpoint of another key is refused,
        saying whether its random streams or its configuration differ.
      fresh: discard whatever the directory holds and start afresh.

    Raises:
      DirectoryInUse: another live process uses the directory.
    """

    def __init__(self, directory: str | Path, key: str, fresh: bool = False):
        self.dir = Path(directory)
        self.lock = DirectoryLock(self.dir).acquire()
        try:
            if fresh:
                _clear(self.dir)
            stamp = self.dir / "fingerprint.txt"
            held = stamp.read_text().strip() if stamp.exists() else None
            if held is None:
                io.write_text(stamp, key)
            elif held != key:
                raise ConfigError("checkpoint", str(self.dir), _other(held, key))
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> Checkpoint:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Releases the directory's lock."""
        self.lock.release()

    def _chunk(self, block: int, start: int, end: int) -> Path:
        return self.dir / f"b{block:05d}_e{start:07d}-{end:07d}.npz"

    def _state(self, block: int, end: int) -> Path:
        return self.dir / f"b{block:05d}_s{end:07d}.npz"

    def save(self, progress: Progress) -> None:
        """Stores one chunk's metrics and the block's carry, then their commit record."""
        b, end = progress.block, progress.next_episode
        start = end - progress.metrics.ret.shape[1]
        files = {
            self._chunk(b, start, end): _arrays(progress.metrics),
            self._state(b, end): _arrays(progress.state) | {"next_episode": np.int64(end)},
        }
        lines = []
        for path, arrays in files.items():
            data = npz_bytes(arrays)
            io.write_bytes(path, data)
            lines.append(f"{sha256(data)}  {path.name}\n")
        io.write_text(self._chunk(b, start, end).with_suffix(".sha256"), "".join(lines))
        for old in sorted(self.dir.glob(f"b{b:05d}_s*.npz"))[:-2]:
            old.unlink(missing_ok=True)

    def load(self, block: int) -> Progress | None:
        """The saved progress of ``block`` with every episode's metrics so far, or None.

        Reads only files whose checksum matches their commit record; see the module docstring
        for what happens to a damaged one. Files past the point it resumes from are removed.
        """
        parts, at = [], 0
        records = sorted(self.dir.glob(f"b{block:05d}_e*-*.sha256"))
        for record in records:
            start, stop = (int(x) for x in record.stem.split("_e")[1].split("-"))
            if start != at:
                break
            digests = _read_record(record)
            metrics = self._read(self._chunk(block, start, stop), digests)
            if metrics is None:
                break
            parts.append((stop, _tree(_METRICS, metrics), digests))
            at = stop
        resumed = None
        while parts and resumed is None:
            stop, _, digests = parts[-1]
            saved = self._read(self._state(block, stop), digests, missing_ok=True)
            if saved is not None:
                resumed = Progress(block, stop, _tree(_STATE, saved), None)
            else:
                parts.pop()
        end = 0 if resumed is None else resumed.next_episode
        where = (self.dir, block)
        self._drop_after(block, end)
        if resumed is None:
            if records:
                log.warning("checkpoint %s: no sound state of block %d, it starts afresh", *where)
            return None
        if len(parts) < len(records):
            log.warning("checkpoint %s: block %d resumes from episode %d", *where, end)
        metrics = jax.tree.map(lambda *xs: np.concatenate(xs, axis=1), *(p[1] for p in parts))
        return resumed._replace(metrics=metrics)

    def _read(self, path: Path, digests: dict[str, str], missing_ok: bool = False):
        """The arrays of ``path`` if its checksum matches ``digests``, else None (and a warning)."""
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            if not missing_ok:
                log.warning("checkpoint file %s is missing; recomputing from there", path)
            return None
        if sha256(data) != digests.get(path.name):
            log.warning("checkpoint file %s is damaged (checksum mismatch); recomputing it", path)
            return None
        npz = np.load(bytes_io.BytesIO(data))
        return _restored({k: npz[k] for k in npz.files})

    def _drop_after(self, block: int, end: int) -> None:
        """Removes ``block``'s files that reach past episode ``end`` (never committed, or
        damaged and to be recomputed)."""
        for path in self.dir.glob(f"b{block:05d}_*"):
            match = _EPISODE.match(path.name.split(".")[0])
            if match is None or int(match.group(2)) > end:
                path.unlink(missing_ok=True)
        for tmp in self.dir.glob(f".b{block:05d}_*"):  # a write a kill cut short
            tmp.unlink(missing_ok=True)

    def discard(self, block: int) -> None:
        """Removes ``block``'s files (once its results are stored elsewhere); the stamp stays."""
        for path in self.dir.glob(f"b{block:05d}_*"):
            path.unlink()


def _read_record(path: Path) -> dict[str, str]:
    """``{file name: sha256}`` of a commit record (``sha256sum`` format); {} if unreadable."""
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError):
        return {}
    pairs = (line.split("  ", 1) for line in lines)
    return {name: digest for digest, name in (p for p in pairs if len(p) == 2)}


def _clear(directory: Path) -> None:
    """Removes everything in ``directory`` but its lock file."""
    for path in directory.iterdir():
        if path.name == LOCK_NAME:
            continue
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
