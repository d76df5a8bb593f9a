"""Settings of XLA's CPU backend made before JAX starts: a device per core, loops compiled whole.

XLA's CPU backend runs one device's program on one thread; a study's runs are independent, so
``n`` host devices run ``n`` shards of the run axis at once. The setting must be made before
JAX initialises its backends (the first array or device query), which the command line does
first thing; on a GPU host it changes nothing (the mesh is built over the default backend's
devices).

:func:`whole_loops` lets XLA compile every loop free of scatters, custom calls and collectives
as one function, as it already does for loops that touch under 1 KB: the step loop then runs
without XLA's thunk executor, whose dispatch of the body's ~24 kernels cost about a third of a
step (docs/PERFORMANCE.md). The engine writes its rows without scatters when the setting is on
(:mod:`mtjax.core.rows`); results are the same either way.
"""

from __future__ import annotations

import os

import jax

FLAG = "xla_force_host_platform_device_count"
EXTRA = "xla_backend_extra_options"
WHOLE_LOOPS = f"--{EXTRA}=xla_cpu_small_while_loop_byte_threshold={1 << 40}"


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


def whole_loops() -> bool:
    """Adds :data:`WHOLE_LOOPS` to ``XLA_FLAGS`` unless the user set ``xla_backend_extra_options``.

    XLA reads its flags once, at the process's first compile, so call this first thing (the
    command line and the benchmark do). Afterwards it changes nothing, and the engine keeps the
    general path (:func:`mtjax.core.rows.whole_loops_active`).

    Returns:
      Whether ``XLA_FLAGS`` now asks for it.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if WHOLE_LOOPS in flags.split():
        return True
    if EXTRA in flags:
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {WHOLE_LOOPS}".strip()
    return True
