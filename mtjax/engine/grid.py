"""Grids of runs: named numeric axes, stacked params, and each run's key.

A run is identified by (experiment seed, its params, seed index). Its key folds the bit pattern
of every leaf of its params (but the advising strategies' budget and thresholds, :data:`UNKEYED`)
into the experiment's root key, then the seed index, so it never depends on what else is batched
with it: the same configuration gives the same stream in a one-run grid, in the full study, or in
another experiment that shares it.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from mtjax.core.types import Array, PRNGKey, replace
from mtjax.engine import prng
from mtjax.engine.rollout import RunParams

# Axis name -> path of the leaf it sets inside RunParams.
AXES: dict[str, tuple[str, ...]] = {
    "rho": ("advice", "rho"),
    "omega": ("advice", "omega"),
    "sigma": ("advice", "sigma"),
    "drift_interval": ("drift_interval",),
    "alpha": ("agent", "alpha"),
    "gamma": ("agent", "gamma"),
    "eps_start": ("agent", "eps_start"),
    "eps_final": ("agent", "eps_final"),
    "eps_decay": ("agent", "eps_decay"),
    "r_goal": ("env", "reward", "goal"),
    "r_step": ("env", "reward", "step"),
    "r_timeout": ("env", "reward", "timeout"),
    "temperature": ("selection", "temperature"),
    "ucb_c": ("selection", "ucb_c"),
    "risk_lambda": ("selection", "risk_lambda"),
    "budget": ("advice", "budget"),
    "threshold": ("advice", "threshold"),
    "ask_threshold": ("advice", "ask_threshold"),
}
# Leaves a run's key does not fold in: the advising strategies' numbers. Runs that differ only in
# them draw the same random numbers, so budgets and thresholds are compared pair by pair, and a
# run with no budget is the run of the paper's mechanism, bit for bit. The start rule is a leaf
# only so that one program serves both rules (mtjax.core.env.EnvParams); runs that differ in it
# alone draw the same numbers, as they did when it was static.
UNKEYED = frozenset(
    {
        ("advice", "budget"),
        ("advice", "threshold"),
        ("advice", "ask_threshold"),
        ("env", "random_start"),
    }
)


PLUGIN_GROUPS = ("selection", "advice")  # whose ``extra`` numbers are axes of their own name


def axis_path(name: str, params: RunParams | None = None) -> tuple[str, ...]:
    """Where axis ``name`` lives in :class:`RunParams`: a built-in axis of :data:`AXES`, or a
    number in ``params.selection.extra`` / ``params.advice.extra`` (a user rule's own)."""
    if name in AXES:
        return AXES[name]
    for group in PLUGIN_GROUPS if params is not None else ():
        extra = getattr(params, group).extra
        if isinstance(extra, Mapping) and name in extra:
            return (group, "extra", name)
    mine = [] if params is None else plugin_axes(params)
    raise KeyError(f"unknown sweep axis {name!r}; known axes: {sorted(AXES) + mine}")


def plugin_axes(params: RunParams) -> list[str]:
    """The axis names that ``params``' selection and advice rules bring (their ``extra``)."""
    names = []
    for group in PLUGIN_GROUPS:
        extra = getattr(params, group).extra
        names += list(extra) if isinstance(extra, Mapping) else []
    return names


def _child(node, part: str):
    return node[part] if isinstance(node, Mapping) else getattr(node, part)


def get_axis(params: RunParams, name: str) -> Array:
    """The value of axis ``name`` in ``params``."""
    node = params
    for part in axis_path(name, params):
        node = _child(node, part)
    return node


def set_axis(params: RunParams, name: str, value) -> RunParams:
    """A copy of ``params`` with axis ``name`` set to ``value`` (any leading batch shape)."""

    def put(node, path):
        child = _child(node, path[0])
        new = jnp.asarray(value, child.dtype) if len(path) == 1 else put(child, path[1:])
        if isinstance(node, Mapping):
            return {**node, path[0]: new}
        return replace(node, **{path[0]: new})

    return put(params, axis_path(name, params))


def product(axes: Mapping[str, Sequence[float]], base: RunParams | None = None) -> pd.DataFrame:
    """The Cartesian product of named axis values: one row per configuration.

    Later axes vary fastest, so ``{"rho": ..., "omega": ...}`` lists ω within each ρ. Axes of a
    user rule's own numbers need the ``base`` params that carry the rule.
    """
    for name in axes:
        axis_path(name, base)
    rows = list(itertools.product(*[list(v) for v in axes.values()]))
    return pd.DataFrame(rows, columns=list(axes)) if axes else pd.DataFrame(index=[0])


def stack(base: RunParams, configs: pd.DataFrame, n_seeds: int) -> tuple[RunParams, np.ndarray]:
    """Params of every run, each leaf with a leading run axis, and each run's seed index.

    Runs are ordered configuration-major: run ``c * n_seeds + s`` is seed ``s`` of config ``c``.
    """
    n_runs = len(configs) * n_seeds
    # on the host, as the executor takes each device's runs there: no program per leaf shape
    params = jax.tree.map(lambda x: np.broadcast_to(x, (n_runs, *np.shape(x))), base)
    for name in configs.columns:
        params = set_axis(params, name, np.repeat(configs[name].to_numpy(), n_seeds))
    seed_index = np.tile(np.arange(n_seeds, dtype=np.int32), len(configs))
    return params, seed_index


def _leaf_bits(leaf: Array) -> Array:
    flat = jnp.ravel(leaf)
    if jnp.issubdtype(flat.dtype, jnp.floating):
        return jax.lax.bitcast_convert_type(flat.astype(jnp.float32), jnp.uint32)
    return flat.astype(jnp.uint32)


def keyed_leaves(params: RunParams) -> list[Array]:
    """The leaves of ``params`` a run key folds in: all but those of :data:`UNKEYED`."""
    leaves = jax.tree_util.tree_leaves_with_path(params)
    names = lambda path: tuple(getattr(k, "name", getattr(k, "key", None)) for k in path)  # noqa: E731
    return [leaf for path, leaf in leaves if names(path) not in UNKEYED]


def run_key(root: PRNGKey, params: RunParams, seed_index: Array) -> PRNGKey:
    """The key of one run: the :func:`keyed_leaves` of ``params`` and the seed index folded into
    root."""
    key = root
    for leaf in keyed_leaves(params):
        for bits in _leaf_bits(leaf):
            key = jax.random.fold_in(key, bits)
    return jax.random.fold_in(key, seed_index)


def run_keys(root: PRNGKey, params: RunParams, seed_index: np.ndarray) -> PRNGKey:
    """Keys of a stack of runs (leading run axis) under the experiment's root key.

    Equal to ``jax.vmap(run_key, in_axes=(None, 0, 0))``, computed with NumPy on the host for a
    threefry root: the chain of some forty fold-ins took XLA seconds to compile for every grid
    shape, and takes NumPy milliseconds.
    """
    if str(jax.random.key_impl(root)) != "threefry2x32":
        return jax.jit(jax.vmap(run_key, in_axes=(None, 0, 0)))(root, params, seed_index)
    n_runs = len(seed_index)
    key = np.broadcast_to(np.asarray(jax.random.key_data(root)), (n_runs, 2))
    with np.errstate(over="ignore"):
        for leaf in keyed_leaves(params):
            for bits in _host_bits(np.asarray(leaf), n_runs).T:
                key = _host_fold_in(key, bits)
        key = _host_fold_in(key, np.asarray(seed_index).astype(np.uint32))
    return jax.random.wrap_key_data(key, impl=jax.random.key_impl(root))


def _host_bits(leaf: np.ndarray, n_runs: int) -> np.ndarray:
    """(n_runs, size) uint32: each run's leaf values as :func:`_leaf_bits` sees them."""
    flat = np.broadcast_to(leaf, (n_runs, *leaf.shape[1:])).reshape(n_runs, -1)
    if np.issubdtype(flat.dtype, np.floating):
        return flat.astype(np.float32).view(np.uint32)
    return flat.astype(np.uint32)


def _host_fold_in(key: np.ndarray, data: np.ndarray) -> np.ndarray:
    x0, x1 = prng.host_threefry2x32(key, np.zeros_like(data), data)
    return np.stack([x0, x1], axis=-1)
