"""Atomic writes: a results file is on disk completely or not at all.

Every writer here goes through a temporary file in the target's directory (so the final
``os.replace`` is a rename on one file system) whose name keeps the target's suffix, so writers
that pick a format from the suffix (matplotlib, pandas) still see ``.png`` or ``.parquet``.
The temporary file is synced to disk before the rename and its directory after it, so a crash
of the machine (not only of the process) leaves the old file or the new one, never an empty
one. A write that fails (no space left, quota, I/O error) raises
:class:`mtjax.core.errors.StorageError` naming the target and leaves the target as it was.
"""

from __future__ import annotations

import errno
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mtjax.core.errors import StorageError


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yields a temporary path to write; syncs and renames it to ``path`` when the block succeeds.

    Args:
      path: the final file; its directory is created if missing.

    Yields:
      A path in the same directory, with the same suffix. On an exception it is removed and
      ``path`` is left as it was.

    Raises:
      StorageError: an ``OSError`` while writing, syncing or renaming (it names ``path``).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
        os.close(fd)
    except OSError as err:
        raise StorageError(path, err) from err
    tmp = Path(name)
    try:
        yield tmp
        fsync_file(tmp)
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException as err:
        tmp.unlink(missing_ok=True)
        if isinstance(err, OSError) and not isinstance(err, StorageError):
            raise StorageError(path, err) from err
        raise


def fsync_file(path: str | Path) -> None:
    """Flushes a file's data to disk (where a full quota on a network file system shows)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# File systems that cannot sync a directory say so with one of these; there is nothing to do.
_NO_DIR_SYNC = (errno.EINVAL, errno.ENOTSUP, errno.EBADF, errno.EISDIR)


def fsync_dir(path: str | Path) -> None:
    """Flushes a directory's entries (a rename into it) to disk."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    except OSError as err:
        if err.errno not in _NO_DIR_SYNC:
            raise
    finally:
        os.close(fd)


def write_with(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Calls ``write(tmp)`` and moves ``tmp`` to ``path`` atomically; returns ``path``."""
    with atomic_path(path) as tmp:
        write(tmp)
    return Path(path)


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Writes ``data`` atomically."""
    return write_with(path, lambda tmp: tmp.write_bytes(data))


def write_text(path: str | Path, text: str) -> Path:
    """Writes UTF-8 text atomically."""
    return write_with(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def write_json(path: str | Path, value: object) -> Path:
    """Writes ``value`` as indented JSON. Infinite floats (a config's ``budget: inf``) are
    written as the strings ``"inf"`` / ``"-inf"``; NaN is not allowed (convert it to None)."""
    return write_text(path, json.dumps(_infinite_as_text(value), indent=2, allow_nan=False) + "\n")


def _infinite_as_text(value: object) -> object:
    if isinstance(value, dict):
        return {k: _infinite_as_text(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_infinite_as_text(v) for v in value]
    if isinstance(value, float) and value in (math.inf, -math.inf):
        return "inf" if value > 0 else "-inf"
    return value


def write_csv(path: str | Path, frame: pd.DataFrame) -> Path:
    """Writes ``frame`` as CSV without its index; missing values are empty cells."""
    return write_with(path, lambda tmp: frame.to_csv(tmp, index=False))


def write_parquet(path: str | Path, frame: pd.DataFrame | Iterable[pd.DataFrame]) -> Path:
    """Writes ``frame`` as Parquet (pyarrow) without its index.

    Given frames, writes their rows in order as one file, which reads back as their
    concatenation; frames of the same columns and dtypes are written one after another,
    without first being copied into one frame. Frames given by an iterator are made one at a
    time, each once the one before is written (they must be alike: a row group each), so a
    file of many rows never holds them all in memory at once.
    """
    frames = [frame] if isinstance(frame, pd.DataFrame) else frame
    return write_with(path, lambda tmp: _write_frames(tmp, frames))


def alike(frames: Sequence[pd.DataFrame]) -> bool:
    """Whether the frames have the same columns, in the same order, with the same dtypes."""
    return all(f.dtypes.equals(frames[0].dtypes) for f in frames[1:])


def _write_frames(path: Path, frames: Iterable[pd.DataFrame]) -> None:
    if isinstance(frames, Sequence) and (len(frames) == 1 or not alike(frames)):
        whole = frames[0] if len(frames) == 1 else pd.concat(frames, ignore_index=True)
        whole.to_parquet(path, index=False)
        return
    frames = iter(frames)
    first = pa.Table.from_pandas(next(frames), preserve_index=False)
    with pq.ParquetWriter(path, first.schema) as writer:
        writer.write_table(first)
        for frame in frames:
            writer.write_table(pa.Table.from_pandas(frame, first.schema, preserve_index=False))
