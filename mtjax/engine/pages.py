"""Large host arrays kept off transparent huge pages: settings read when NumPy and Arrow load.

Where the system's transparent huge pages are ``madvise`` (a common default), NumPy asks for
them for every array of 4 MB or more, and Arrow's default pool (mimalloc) for its segments. A
study's episode frames, tables and transfers are large arrays made once and freed, so each
fresh 2 MB page is zeroed when first touched, again and again: about 1.5 CPU-s of a warm paper
run on this project's 2-core VM (docs/PERFORMANCE.md). :data:`SETTINGS` are the libraries' own
switches; they act only in a process that has not imported NumPy or Arrow yet, so the command
lines (``python -m mtjax.sweep``, ``python -m mtjax.collect``) set them first thing, and the
benchmark in the processes that run its studies. Not the benchmark's ``stream_grid``: the
100,000-run stream ran 194 s at 766 MB peak with them against 177 s and 693 MB without (one
pair; a long process writing Parquet from a thread, where the C heap keeps more). Results do
not depend on them.

This module imports nothing outside the standard library.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping

SETTINGS = {
    "NUMPY_MADVISE_HUGEPAGE": "0",  # NumPy: no madvise(MADV_HUGEPAGE) for large arrays
    "ARROW_DEFAULT_MEMORY_POOL": "system",  # Arrow: the C heap instead of mimalloc
}


def small_pages(environ: MutableMapping[str, str] = os.environ) -> MutableMapping[str, str]:
    """Sets each of :data:`SETTINGS` in ``environ`` that is not set already (a user's own value
    stays); returns ``environ``."""
    for name, value in SETTINGS.items():
        environ.setdefault(name, value)
    return environ
