"""``python -m benchmarks``: the benchmark (:mod:`benchmarks.bench`)."""

from benchmarks.bench import main

if __name__ == "__main__":
    main()
