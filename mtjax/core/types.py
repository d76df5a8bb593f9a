"""Shared type aliases and the pytree-dataclass helper used by every params class.

A params class is a frozen dataclass registered as a pytree: fields are leaves (numbers that one
compiled program can sweep with ``vmap``) unless declared with :func:`static_field`, which marks
fields that set a shape or change the program (grid size, episode count, selection rule). Two
params objects with different static fields compile to different programs.
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

import jax

Array = jax.Array
PRNGKey = jax.Array  # a typed key from ``jax.random.key``

T = TypeVar("T")


def pytree_dataclass(cls: type[T]) -> type[T]:
    """Makes ``cls`` a frozen dataclass and registers it as a pytree node."""
    return jax.tree_util.register_dataclass(dataclasses.dataclass(frozen=True)(cls))


def static_field(default: Any = dataclasses.MISSING) -> Any:
    """A dataclass field that is part of the compiled program, not a swept leaf."""
    return dataclasses.field(default=default, metadata={"static": True})


def replace(obj: T, **changes: Any) -> T:
    """``dataclasses.replace``, re-exported so kernels need one import."""
    return dataclasses.replace(obj, **changes)


def mechanism_repr(value: tuple) -> str:
    """A repr of a mechanism (a NamedTuple of functions and settings) that is the same in every
    process: functions by module and qualified name, not by address. Checkpoints are stamped
    with it, so a resumed run must see the same text."""

    def show(x: Any) -> str:
        if callable(x):
            return f"{getattr(x, '__module__', '?')}.{getattr(x, '__qualname__', repr(x))}"
        return repr(x)

    fields = ", ".join(f"{k}={show(v)}" for k, v in zip(value._fields, value, strict=True))
    return f"{type(value).__name__}({fields})"
