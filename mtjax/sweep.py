"""``python -m mtjax.sweep``: the Hydra command line (:mod:`mtjax.cli.sweep`)."""

from mtjax.cli.sweep import main

if __name__ == "__main__":
    main()
