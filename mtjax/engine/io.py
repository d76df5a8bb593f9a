"""Atomic writes: a results file is on disk completely or not at all.

Every writer here goes through a temporary file in the target's directory (so the final
``os.replace`` is a rename on one file system) whose name keeps the target's suffix, so writers
that pick a format from the suffix (matplotlib, pandas) still see ``.png`` or ``.parquet``.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yields a temporary path to write; renames it to ``path`` when the block succeeds.

    Args:
      path: the final file; its directory is created if missing.

    Yields:
      A path in the same directory, with the same suffix. On an exception it is removed and
      ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_with(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Calls ``write(tmp)`` and moves ``tmp`` to ``path`` atomically; returns ``path``."""
    with atomic_path(path) as tmp:
        write(tmp)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Writes UTF-8 text atomically."""
    return write_with(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def write_json(path: str | Path, value: object) -> Path:
    """Writes ``value`` as indented JSON (NaN is not allowed: convert it to None first)."""
    return write_text(path, json.dumps(value, indent=2, allow_nan=False) + "\n")


def write_csv(path: str | Path, frame: pd.DataFrame) -> Path:
    """Writes ``frame`` as CSV without its index; missing values are empty cells."""
    return write_with(path, lambda tmp: frame.to_csv(tmp, index=False))


def write_parquet(path: str | Path, frame: pd.DataFrame) -> Path:
    """Writes ``frame`` as Parquet (pyarrow) without its index."""
    return write_with(path, lambda tmp: frame.to_parquet(tmp, index=False))
