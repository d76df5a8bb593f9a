"""``python -m mtjax.collect DIR``: a multirun's jobs collected (:mod:`mtjax.cli.collect`), its
large host arrays kept off transparent huge pages as ``python -m mtjax.sweep``'s are
(:func:`mtjax.engine.pages.small_pages`, before NumPy is imported)."""

import sys

from mtjax.engine.pages import small_pages

if __name__ == "__main__":
    small_pages()
    from mtjax.cli.collect import main

    sys.exit(main())
