"""The kernels: one GridWorld step, one Q-learning update, one piece of advice, one selection.

Every function here handles one run, unbatched; nothing in this layer imports from another
layer of mtjax.
"""
