"""Checks that a run's mechanisms (selection, advice and credit rules) fit the engine.

Each rule is traced once on abstract values of the shapes the engine will give it
(``jax.eval_shape``: nothing is compiled or run), and what it returns is checked with chex's
shape and dtype assertions. A misfit raises :class:`mtjax.core.errors.ConfigError` naming the
rule and the function, before anything long is compiled.
"""

from __future__ import annotations

from collections.abc import Callable

import chex
import jax
import jax.numpy as jnp

from mtjax.core.advice import AdviceInputs, Advised
from mtjax.core.credit import CreditInputs, Scores
from mtjax.core.env import N_ACTIONS
from mtjax.core.errors import ConfigError
from mtjax.core.selection import SelectionInputs
from mtjax.engine.rollout import RunParams

_F32, _I32, _BOOL = jnp.float32, jnp.int32, jnp.bool_


def _abstract(shape: tuple[int, ...], dtype) -> jax.ShapeDtypeStruct:
    return jax.ShapeDtypeStruct(shape, dtype)


def _traced(key: str, what: str, fn: Callable, *args):
    """``jax.eval_shape(fn, *args)``, any failure reported as the rule's own."""
    try:
        return jax.eval_shape(fn, *args)
    except Exception as err:  # the user's code: anything it raises is its misfit
        raise ConfigError(key, what, f"a function the engine can trace ({err})") from err


def _expect(key: str, what: str, value, shape: tuple[int, ...], dtype) -> None:
    try:
        chex.assert_shape(value, shape)
        chex.assert_type(value, dtype)
    except AssertionError as err:
        got = f"{what} returned {getattr(value, 'shape', '?')} {getattr(value, 'dtype', '?')}"
        want = f"{what} must return shape {shape} of {jnp.dtype(dtype).name}"
        raise ConfigError(key, got, f"{want} ({str(err).splitlines()[0]})") from err


def _count(key: str, n) -> None:
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ConfigError(f"{key}.uniforms", n, "a whole number >= 0")


def check_mechanisms(params: RunParams, n_teachers: int) -> None:
    """Traces the selection, advice and credit rules of ``params`` for ``n_teachers`` teachers.

    Args:
      params: one run's params (unbatched).
      n_teachers: how many teachers advise (0: nothing to check).

    Raises:
      ConfigError: naming the rule, e.g. ``selection.rule=mine``, and what it returned.
    """
    if n_teachers == 0:
        return
    sel, adv = params.selection, params.advice
    n = n_teachers
    key = f"selection.rule={sel.rule.name}"
    _count(key, sel.rule.uniforms)
    scores = Scores(*(_abstract((n,), _F32) for _ in Scores._fields))
    inputs = SelectionInputs(scores, _abstract((2,), _F32), _abstract((n, 2), _I32))
    u = _abstract((sel.rule.uniforms,), _F32)
    chosen = _traced(key, "select", sel.rule.select, sel, inputs, u)
    _expect(key, "select", chosen, (), _I32)

    key = f"advice.rule={adv.rule.name}"
    _count(key, adv.rule.uniforms)
    summary = _traced(key, "prepare", adv.rule.prepare, _abstract((N_ACTIONS,), _F32))
    inputs = AdviceInputs(summary, _abstract((N_ACTIONS,), _F32), _abstract((), _I32))
    u = _abstract((adv.rule.uniforms,), _F32)
    ties = params.agent.random_ties
    advised = _traced(key, "advise", lambda *a: adv.rule.advise(*a, ties), adv, inputs, u)
    if not isinstance(advised, Advised):
        raise ConfigError(key, type(advised).__name__, "advise must return an mtjax.Advised")
    _expect(key, "advise (action)", advised.action, (), _I32)
    _expect(key, "advise (offered)", advised.offered, (), _BOOL)
    _expect(key, "advise (wrong)", advised.wrong, (), _BOOL)

    key = f"selection.credit={sel.credit.name}"
    inputs = CreditInputs(_abstract((), _F32), _abstract((), _F32), _abstract((), _BOOL))
    out = _traced(key, "amount", sel.credit.amount, inputs)
    if not (isinstance(out, tuple) and len(out) == 2):
        raise ConfigError(key, out, "amount must return a pair (amount, booked)")
    _expect(key, "amount (amount)", out[0], (), _F32)
    _expect(key, "amount (booked)", out[1], (), _BOOL)
