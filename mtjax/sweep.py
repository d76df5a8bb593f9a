"""``python -m mtjax.sweep``: the Hydra command line (:mod:`mtjax.cli.sweep`).

Before it imports the command line, it starts the server its analysis workers are forked from
(:func:`mtjax.cli.workers.start_server`), which imports their modules on another core meanwhile.
It also asks NumPy not to back large arrays with transparent huge pages
(``NUMPY_MADVISE_HUGEPAGE=0``, unless set already): the study's frames and tables are made
once and freed, and each fresh 2 MB page is zeroed when first touched, which cost a paper run
about a second of CPU (docs/PERFORMANCE.md).
"""

if __name__ == "__main__":
    import contextlib
    import os

    os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")  # read when NumPy is imported

    from mtjax.cli.workers import start_server, worker_count
    from mtjax.core.errors import ConfigError

    with contextlib.suppress(ConfigError):  # a bad value is named once the command runs
        if worker_count() >= 2:
            start_server()
    from mtjax.cli.sweep import leave, main

    main()
    leave()  # only once main returned: an error or a stop has exited with its own code
