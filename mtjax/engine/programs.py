"""Step loops and teacher training kept lowered on disk, so that a warm run does not trace them.

JAX's persistent compilation cache (:mod:`mtjax.engine.compile_cache`) saves the compile, but it
keys a program by its lowered module, so every invocation still traces and lowers each program
before it can look it up: about 1 s per step loop and per teacher training here, most of a warm
``+exp=paper``'s compile time. :class:`Stored` keys a program by what determines it, without
tracing it: the function and its static arguments; its arguments' tree structure with the static
data of every node, and each leaf's shape, dtype, weak type and sharding; the devices; JAX's,
jaxlib's and NumPy's versions, JAX's config, ``XLA_FLAGS`` and the CPU's features; and a digest
of the source of the layers a program is traced from (``mtjax/core``, ``mtjax/engine``).

Under that key it keeps the program exported (:func:`jax.export.export`: its StableHLO module
with the shardings of its inputs and outputs, JAX's own serialisation format) in
``mtjax-programs/<digest>/`` inside JAX's cache directory, so the store is on exactly when JAX's
cache is. A later process reads the module back and compiles it through :func:`jax.jit`, which
finds the compiled code in JAX's cache as it would for any program: the store holds no compiled
code. With the store on, every call runs the exported module, freshly exported or read back, so
a cold and a warm run compile the same module; it computes what the plain ``jax.jit`` of the
function does, bit for bit (``tests/test_programs.py`` and every engine test of the suite, which
runs with a compile cache). The directories of all but the :data:`KEEP` most recently used
digests are removed.

A program whose static data holds anything but plain data and the functions and types of the
layers the digest covers (a selection, advice or credit rule plugged in from elsewhere, a lambda)
is not stored: such a rule's code may change without a change of name. Those programs go through
``jax.jit`` as before. So does every program when the store cannot be read or written, or its
export fails; a file that does not load is exported again and replaced.
"""

from __future__ import annotations

import enum
import functools
import hashlib
import logging
import os
import pickle
import platform
import shutil
import sys
import threading
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jaxlib
import numpy as np

from mtjax.engine.io import write_with

log = logging.getLogger(__name__)

SUBDIR = "mtjax-programs"  # inside JAX's compilation cache directory
DIGEST_CHARS = 16  # of the source digest, naming a code version's directory
KEEP = 3  # code versions whose programs are kept (the most recently used)
PACKAGE = Path(__file__).resolve().parents[1]  # mtjax/
TRACED = ("core", "engine")  # the layers a program is traced from: the source the digest covers
_PLAIN = (type(None), bool, int, float, complex, str, bytes, np.generic)
_DEPTH = 32  # deeper static data is not keyed (a closure that holds itself)


class Foreign(Exception):
    """Static data that the key cannot vouch for: the program is not stored."""


def store_dir() -> Path | None:
    """Where this source's programs are stored: ``mtjax-programs/<source digest>/`` in JAX's
    compilation cache directory, or None while that cache is off.

    The first call for a directory in a process marks it used and removes all but the
    :data:`KEEP` most recently used digests' directories beside it: programs of code that has
    changed since are never loaded again.
    """
    if not jax.config.values.get("jax_enable_compilation_cache", True):
        return None
    root = jax.config.values.get("jax_compilation_cache_dir")
    if not root:
        return None
    where = Path(root).expanduser() / SUBDIR / source_digest()[:DIGEST_CHARS]
    _mark_used(where)
    return where


@functools.cache
def _mark_used(where: Path) -> None:
    """Marks ``where`` used now and prunes the digests beside it (once per process)."""
    try:
        where.mkdir(parents=True, exist_ok=True)
        os.utime(where)
        others = sorted(
            (p for p in where.parent.iterdir() if p.is_dir() and p != where),
            key=lambda p: p.stat().st_mtime,
            reverse=True,
        )
        for old in others[KEEP - 1 :]:
            shutil.rmtree(old, ignore_errors=True)
    except OSError as err:  # a store that cannot be pruned still works
        log.debug("%s: not pruned: %s", where, err)


@functools.cache
def source_digest() -> str:
    """sha256 of every ``.py`` file of the :data:`TRACED` layers, path and content."""
    digest = hashlib.sha256()
    for path in sorted(p for layer in TRACED for p in (PACKAGE / layer).rglob("*.py")):
        digest.update(str(path.relative_to(PACKAGE)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


@functools.cache
def _machine() -> str:
    """What a stored program depends on beyond its source: versions and the CPU's features."""
    flags = ""
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line for line in f if line.startswith("flags")), "")
    except OSError:
        pass
    return repr(
        (
            jax.__version__,
            jaxlib.__version__,
            np.__version__,
            sys.version_info[:2],
            platform.machine(),
            platform.processor(),
            flags,
        )
    )


def describe(x: Any, depth: int = 0) -> str:
    """A canonical text of static data; raises :class:`Foreign` for what it cannot vouch for.

    Plain data (None, numbers, strings, NumPy scalars); tuples, lists and dicts of it; enums and
    named tuples of the types of ``mtjax.core`` and ``mtjax.engine``; their functions and types,
    a closure by the values it closed over and a ``functools.partial`` by its arguments (their
    code is in the digest).
    """
    if depth > _DEPTH:
        raise Foreign("nested too deep")
    d = functools.partial(describe, depth=depth + 1)
    if isinstance(x, _PLAIN):
        return f"{type(x).__name__}:{x!r}"
    if isinstance(x, enum.Enum):
        return f"{_named(type(x))}.{x.name}"
    if isinstance(x, tuple) and hasattr(x, "_fields"):
        return f"{_named(type(x))}({','.join(d(v) for v in x)})"
    if isinstance(x, tuple | list):
        return f"{type(x).__name__}({','.join(d(v) for v in x)})"
    if isinstance(x, dict):
        items = sorted((d(k), d(v)) for k, v in x.items())
        return "dict(" + ",".join(f"{k}={v}" for k, v in items) + ")"
    if isinstance(x, functools.partial):
        return f"partial({d(x.func)},{d(x.args)},{d(x.keywords)})"
    if isinstance(x, types.FunctionType):
        cells = tuple(c.cell_contents for c in x.__closure__ or ())
        bound = (cells, x.__defaults__, x.__kwdefaults__)
        where = f"@{x.__code__.co_firstlineno}"  # two local functions of one name differ here
        return _named(x, local=True) + where + (d(bound) if any(bound) else "")
    if isinstance(x, type) or callable(x):
        return _named(x)
    raise Foreign(repr(x))


def _named(obj: Any, local: bool = False) -> str:
    """``module.qualname`` of a function or type of a module the digest covers (:data:`TRACED`),
    or of a builtin type; a function defined inside another only with ``local`` (its closure is
    described apart); a lambda or anything else is :class:`Foreign`."""
    module = getattr(obj, "__module__", None) or ""
    name = getattr(obj, "__qualname__", None) or ""
    own = any(
        module == f"mtjax.{layer}" or module.startswith(f"mtjax.{layer}.") for layer in TRACED
    )
    inner = "<locals>" in name and local
    if not name or "<lambda>" in name or ("<" in name and not inner):
        raise Foreign(repr(obj))
    if not (own or (module == "builtins" and isinstance(obj, type))):
        raise Foreign(repr(obj))
    return f"{module}.{name}"


def _tree(treedef) -> str:
    """The tree structure with every node's type and static data (:func:`describe`)."""
    data = treedef.node_data()
    if data is None:  # a leaf
        return "*"
    kind, aux = data
    children = ",".join(_tree(c) for c in treedef.children())
    return f"{_named(kind)}[{describe(aux)}]({children})"


def _leaf(x) -> str:
    """A leaf in the key: what its export sees of it (:func:`_spec`)."""
    spec = _spec(x)
    return f"{spec.shape}:{spec.dtype}:{spec.weak_type}:{spec.sharding}"


def program_key(fn: Callable, args: tuple, static: dict) -> str:
    """The store's key of ``fn(*args, **static)``; raises :class:`Foreign` when unkeyable."""
    leaves, treedef = jax.tree.flatten(args)
    parts = (
        _named(fn),
        describe({k: _static(v) for k, v in static.items()}),
        _tree(treedef),
        ";".join(_leaf(x) for x in leaves),
        repr([(d.platform, d.device_kind, d.id, d.process_index) for d in jax.devices()]),
        repr(sorted((k, repr(v)) for k, v in jax.config.values.items())),
        os.environ.get("XLA_FLAGS", ""),
        _machine(),
        source_digest(),
    )
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def _static(value):
    """A static argument as data: a mesh by its axis names and device ids."""
    if isinstance(value, jax.sharding.Mesh):
        return ("Mesh", value.axis_names, tuple(int(d.id) for d in value.devices.flat))
    return value


def stored(jit: Callable = jax.jit, **jit_kwargs) -> Callable[[Callable], Stored]:
    """Decorates a function as :class:`Stored`, jitted by ``jit(fn, **jit_kwargs)``."""
    return lambda fn: Stored(fn, jit, **jit_kwargs)


class Stored:
    """``fn`` jitted, its programs exported to and read back from :func:`store_dir`.

    Calling it runs the stored program of these arguments (read back or exported once per
    process and key, then compiled by ``jit``); :meth:`compile` only readies it; :meth:`lower`
    is the jitted function's. Without a store, for static data that is not keyable
    (:func:`describe`), or where the export fails, both go through the jitted function itself.

    Args:
      fn: the function; its static arguments are passed by keyword.
      jit: ``jit(f, **jit_kwargs)`` -> ``f`` jitted (``jax.jit`` by default); a stored program
        is compiled by ``jit`` without ``jit_kwargs`` (it has no static arguments).
      jit_kwargs: for ``fn``'s own jit: its static argument names.
    """

    def __init__(self, fn: Callable, jit: Callable = jax.jit, **jit_kwargs):
        self.fn = fn
        self.jitted = jit(fn, **jit_kwargs)
        self._jit = jit
        self._programs: dict[str, _Program] = {}
        self._refused: set[str] = set()  # keys whose export failed in this process
        self._lock = threading.Lock()
        self._locks: dict[str, threading.Lock] = {}
        self.__wrapped__ = fn
        self.__name__ = getattr(fn, "__name__", "stored")
        self.__doc__ = fn.__doc__

    def lower(self, *args, **static):
        return self.jitted.lower(*args, **static)

    def cache_size(self) -> int:
        """Programs made in this process: stored ones read back or exported, and jitted ones."""
        return len(self._programs) + self.jitted._cache_size()

    def __call__(self, *args, **static):
        program = self.program(args, static)
        return self.jitted(*args, **static) if program is None else program(*args)

    def compile(self, *args, **static) -> None:
        """Readies the program of these arguments without running it."""
        program = self.program(args, static)
        if program is None:
            self.jitted.lower(*args, **static).compile()
        else:
            program.compile(*args)

    def program(self, args: tuple, static: dict) -> _Program | None:
        """The stored program of ``fn(*args, **static)``, read back or exported (and saved);
        None where it is not stored."""
        root = store_dir()
        if root is None:
            return None
        try:
            key = program_key(self.fn, args, static)
        except Foreign as err:
            log.debug("%s: not stored (%s)", self.__name__, err)
            return None
        with self._lock:  # one lock per key: two threads never export one program twice
            if key in self._refused:
                return None
            lock = self._locks.setdefault(key, threading.Lock())
        with lock:
            if key not in self._programs:
                path = root / f"{key}.jax"
                exported = _load(path) or self._export(path, args, static)
                if exported is None:
                    with self._lock:
                        self._refused.add(key)
                    return None
                self._programs[key] = _Program(self._compiled(exported[0]), *exported[1:])
        return self._programs[key]

    def _compiled(self, exported: jax.export.Exported) -> Callable:
        """``jit`` of the exported program's call, named ``<fn's name>_stored`` (in JAX's logs
        too)."""

        def call(*leaves):
            return exported.call(*leaves)

        call.__name__ = call.__qualname__ = f"{self.__name__}_stored"
        return self._jit(call)

    def _export(self, path: Path, args: tuple, static: dict):
        """``(exported program, output tree, output key implementations)`` of these arguments,
        saved in ``path``; None if the export fails."""
        leaves, in_tree = jax.tree.flatten(args)
        raw, impls = _raw(leaves)
        out_tree = []

        def flat(*raw):
            result = self.fn(*jax.tree.unflatten(in_tree, _typed(raw, impls)), **static)
            out, tree = jax.tree.flatten(result)
            out_raw, out_impls = _raw(out)
            out_tree.append((tree, out_impls))
            return out_raw

        flat.__name__ = flat.__qualname__ = self.__name__
        try:
            exported = jax.export.export(jax.jit(flat))(*map(_spec, raw))
        except Exception as err:  # noqa: BLE001  the jitted function meets it again, or runs
            log.debug("%s: not exported: %s", self.__name__, err)
            return None
        try:
            data = pickle.dumps((bytes(exported.serialize()), *out_tree[-1]))
            write_with(path, lambda tmp: tmp.write_bytes(data))
        except Exception as err:  # noqa: BLE001  a store that cannot be written changes nothing
            log.debug("%s: not saved: %s", path, err)
        return (exported, *out_tree[-1])


class _Program(NamedTuple):
    """A stored program, compiled by ``jit``: called on the function's arguments, it returns
    the function's output tree."""

    run: Callable  # jit of the exported call, on the arguments' leaves (keys as raw data)
    out_tree: Any
    out_impls: tuple  # each output leaf's key implementation (None: not a key)

    def __call__(self, *args):
        out = self.run(*_raw(jax.tree.leaves(args))[0])
        return jax.tree.unflatten(self.out_tree, _typed(out, self.out_impls))

    def compile(self, *args) -> None:
        self.run.lower(*_raw(jax.tree.leaves(args))[0]).compile()


def _spec(x) -> jax.ShapeDtypeStruct:
    """What the export sees of a leaf: its shape, dtype and weak type, and its sharding only
    where the leaf is committed to it (an uncommitted scalar goes wherever the others are)."""
    aval = jax.typeof(x)
    sharding = x.sharding if getattr(x, "committed", False) else None
    weak = getattr(aval, "weak_type", False)
    return jax.ShapeDtypeStruct(aval.shape, aval.dtype, sharding=sharding, weak_type=weak)


def _raw(leaves: list) -> tuple[list, tuple]:
    """Typed key leaves replaced by their raw data, and each leaf's key implementation.

    Stored programs take and return keys as raw data: JAX's key-reuse checker cannot see inside
    an exported call and would count every key passed to it as consumed. Their use inside is
    checked when the function is traced for its export."""
    is_key = lambda x: jax.dtypes.issubdtype(jax.typeof(x).dtype, jax.dtypes.prng_key)  # noqa: E731
    impls = tuple(str(jax.random.key_impl(x)) if is_key(x) else None for x in leaves)
    raw = [x if i is None else jax.random.key_data(x) for x, i in zip(leaves, impls, strict=True)]
    return raw, impls


def _typed(leaves, impls: tuple) -> list:
    """The inverse of :func:`_raw`: raw key data wrapped again as keys of ``impls``."""
    return [
        x if i is None else jax.random.wrap_key_data(x, impl=i)
        for x, i in zip(leaves, impls, strict=True)
    ]


def _load(path: Path):
    """``(exported program, output tree, output key implementations)`` saved in ``path``, or
    None: none there, or it does not load."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as err:
        log.debug("%s: not read: %s", path, err)
        return None
    try:
        blob, out_tree, out_impls = pickle.loads(data)
        return jax.export.deserialize(bytearray(blob)), out_tree, out_impls
    except Exception as err:  # noqa: BLE001  a damaged file: exported again and replaced
        log.debug("%s: not loaded: %s", path, err)
        return None
