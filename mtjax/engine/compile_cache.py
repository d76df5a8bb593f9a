"""JAX's persistent compilation cache, on by default for the command line.

A study's programs take seconds to compile and are the same from one invocation to the next
(the grid's values are traced, not baked in), so JAX's own disk cache lets a rerun, another seed,
another ``advice.rho`` list of the same length or another job of a multirun load them instead.
The cache holds compiled code only; results are the same with or without it.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax

ENV = "JAX_COMPILATION_CACHE_DIR"
MIN_COMPILE_ENV = "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"  # JAX's own; wins when set
# Programs that compile faster than this are not worth a file. JAX's own default is 1 s; the
# shared teacher training compiles in 0.4-0.6 s here, and under 0.5 s it was compiled again on
# every warm run (0.48 s at the start of a paper run). JAX's small programs take 5-30 ms.
MIN_COMPILE_S = 0.2


def use_compile_cache(directory: str | None) -> Path | None:
    """Stores and looks up compiled programs in ``directory`` (``~`` expanded).

    Args:
      directory: the cache directory; None or empty turns the cache off. The environment
        variable ``JAX_COMPILATION_CACHE_DIR``, when set, wins. Programs that compile in
        under :data:`MIN_COMPILE_S` seconds are not stored, unless
        ``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`` says otherwise.

    Returns:
      The directory in use, or None when off or chosen through the environment.
    """
    if os.environ.get(ENV) or not directory:
        return None
    path = Path(directory).expanduser()
    jax.config.update("jax_compilation_cache_dir", str(path))
    if MIN_COMPILE_ENV not in os.environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    return path
