"""``python -m mtjax.sweep``: the Hydra command line (:mod:`mtjax.cli.sweep`).

Before it imports the command line, it starts the server its analysis workers are forked from
(:func:`mtjax.cli.workers.start_server`), which imports their modules on another core meanwhile.
It also keeps large host arrays off transparent huge pages, unless the environment says
otherwise: NumPy's (``NUMPY_MADVISE_HUGEPAGE=0``) and Arrow's, whose default pool (mimalloc)
asks for them (``ARROW_DEFAULT_MEMORY_POOL=system``: the C heap). A study's frames and tables
are made once and freed, and each fresh 2 MB page is zeroed when first touched: together about
1.5 CPU-s of a warm paper run (docs/PERFORMANCE.md).
"""

if __name__ == "__main__":
    import contextlib
    import os

    os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")  # both read when first imported
    os.environ.setdefault("ARROW_DEFAULT_MEMORY_POOL", "system")

    from mtjax.cli.workers import start_server, worker_count
    from mtjax.core.errors import ConfigError

    with contextlib.suppress(ConfigError):  # a bad value is named once the command runs
        if worker_count() >= 2:
            start_server()
    from mtjax.cli.sweep import leave, main

    main()
    leave()  # only once main returned: an error or a stop has exited with its own code
