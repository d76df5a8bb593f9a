"""``python -m mtjax.collect DIR``: a multirun's jobs collected (:mod:`mtjax.cli.collect`)."""

import sys

from mtjax.cli.collect import main

if __name__ == "__main__":
    sys.exit(main())
