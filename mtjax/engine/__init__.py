"""The engine: random numbers, one run's rollout, grids of runs, the sharded executor, checkpoints.

It composes the kernels of :mod:`mtjax.core` and imports nothing from the layers above it.
"""
