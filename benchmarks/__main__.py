"""``python -m benchmarks``: the benchmark (:mod:`benchmarks.bench`), in a process whose large
host arrays stay off transparent huge pages, as the command line's (:mod:`mtjax.engine.pages`;
``--stream`` runs here, the studies in processes of their own)."""

from mtjax.engine.pages import small_pages

small_pages()  # before NumPy is imported

from benchmarks.bench import main  # noqa: E402

if __name__ == "__main__":
    main()
