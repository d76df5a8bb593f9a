"""One JAX device per CPU core, so the run axis shards over every core of a CPU-only host.

XLA's CPU backend runs one device's program on one thread; a study's runs are independent, so
``n`` host devices run ``n`` shards of the run axis at once. The setting must be made before
JAX initialises its backends (the first array or device query), which the command line does
first thing; on a GPU host it changes nothing (the mesh is built over the default backend's
devices).
"""

from __future__ import annotations

import os

import jax

FLAG = "xla_force_host_platform_device_count"


def use_cpu_cores(n: int | None = None) -> int | None:
    """Asks JAX for ``n`` CPU devices (default: one per core) unless the user chose already.

    Returns:
      The count asked for, or None when ``XLA_FLAGS`` already sets it, ``JAX_NUM_CPU_DEVICES``
      is set, or the backends are already initialised.
    """
    if FLAG in os.environ.get("XLA_FLAGS", "") or os.environ.get("JAX_NUM_CPU_DEVICES"):
        return None
    n = n or os.cpu_count() or 1
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # backends already initialised: keep what they have
        return None
    return n
