"""``python -m mtjax.sweep``: the Hydra command line (:mod:`mtjax.cli.sweep`).

Before it imports the command line, it keeps large host arrays off transparent huge pages
(:func:`mtjax.engine.pages.small_pages`, which acts only before NumPy is imported), then starts
the server its analysis workers are forked from (:func:`mtjax.cli.workers.start_server`), which
imports their modules on another core meanwhile.
"""

if __name__ == "__main__":
    import contextlib

    from mtjax.engine.pages import small_pages

    small_pages()
    from mtjax.cli.workers import start_server, worker_count
    from mtjax.core.errors import ConfigError

    with contextlib.suppress(ConfigError):  # a bad value is named once the command runs
        if worker_count() >= 2:
            start_server()
    from mtjax.cli.sweep import leave, main

    main()
    leave()  # only once main returned: an error or a stop has exited with its own code
