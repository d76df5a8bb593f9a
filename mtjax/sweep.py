"""``python -m mtjax.sweep``: the Hydra command line (:mod:`mtjax.cli.sweep`)."""

from mtjax.cli.sweep import leave, main

if __name__ == "__main__":
    main()
    leave()  # only once main returned: an error or a stop has exited with its own code
