"""Benchmarks and the loops mtjax is compared with; run from a checkout, not installed."""
