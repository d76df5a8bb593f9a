"""Compiled programs kept whole on disk, so that a warm run neither traces nor lowers them.

JAX's persistent compilation cache (:mod:`mtjax.engine.compile_cache`) saves the compile, but it
keys a program by its lowered module, so every invocation still traces and lowers each program
before it can look it up: about 1 s per step loop and per teacher training here, most of a warm
``+exp=paper``'s compile time. :class:`Stored` keys a program by what determines it, without
tracing it: the function and its static arguments; its arguments' tree structure with the static
data of every node, and each leaf's shape, dtype, weak type and sharding; the devices; JAX's,
jaxlib's and NumPy's versions, JAX's config, ``XLA_FLAGS`` and the CPU's features; and a digest
of the source of the layers a program is traced from (``mtjax/core``, ``mtjax/engine``). The
compiled executable is stored under that key (``jax.experimental.serialize_executable``) in
``mtjax-programs/<digest>/`` inside JAX's cache directory, so the store is on exactly when JAX's
cache is; it holds compiled code only, and a program loaded from it is the one the same call
compiles. The directories of all but the :data:`KEEP` most recently used digests are removed.

A program is stored only as freshly compiled: XLA's CPU executables that JAX loaded from its own
cache serialise into files that fail to run ("Function ... not found"). So the store compiles
its own copy of the function, under a name of its own in each process (JAX's cache never holds
it), and stores nothing should even that come from JAX's cache.

A program whose static data holds anything but plain data and the functions and types of the
layers the digest covers (a selection, advice or credit rule plugged in from elsewhere, a lambda)
is not stored: such a rule's code may change without a change of name. Those programs go through
``jax.jit`` as before. So does every program when the store cannot be read
or written, or its compile fails; a file that does not load is compiled again and replaced.
"""

from __future__ import annotations

import contextlib
import enum
import functools
import hashlib
import logging
import os
import pickle
import platform
import secrets
import shutil
import sys
import threading
import types
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import jax
import jaxlib
import numpy as np
from jax.experimental import serialize_executable

from mtjax.engine.io import write_with

log = logging.getLogger(__name__)

SUBDIR = "mtjax-programs"  # inside JAX's compilation cache directory
DIGEST_CHARS = 16  # of the source digest, naming a code version's directory
KEEP = 3  # code versions whose programs are kept (the most recently used)
PACKAGE = Path(__file__).resolve().parents[1]  # mtjax/
TRACED = ("core", "engine")  # the layers a program is traced from: the source the digest covers
CACHE_HIT = "/jax/compilation_cache/cache_hits"  # JAX's event for a program loaded from its cache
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
    """What the compiled code depends on beyond the program: versions and the CPU's features."""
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
    aval = jax.typeof(x)
    sharding = getattr(x, "sharding", None) if getattr(x, "committed", False) else None
    return f"{aval.str_short()}:{getattr(aval, 'weak_type', False)}:{sharding}"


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
    return lambda fn: Stored(fn, functools.partial(jit, **jit_kwargs))


class Stored:
    """``fn`` jitted, its compiled programs kept in :func:`store_dir`.

    Calling it calls the stored program of these arguments (loaded or compiled once per process
    and key); :meth:`compile` only readies it; :meth:`lower` is the jitted function's. Without a
    store, for static data that is not keyable (:func:`describe`), or where the store fails, both
    go through the jitted function itself.

    Args:
      fn: the function; its static arguments are passed by keyword.
      jit: ``jit(f)`` -> ``f`` jitted with ``fn``'s static arguments (``jax.jit`` by default).
    """

    def __init__(self, fn: Callable, jit: Callable = jax.jit):
        self.fn = fn
        self.jitted = jit(fn)
        self._jit = jit
        self._fresh: Callable | None = None  # the store's own copy (see the module's doc)
        self._loaded: dict[str, Callable] = {}
        self._refused: set[str] = set()  # keys whose loaded program failed to launch
        self._lock = threading.Lock()
        self._locks: dict[str, threading.Lock] = {}
        self.__wrapped__ = fn
        self.__name__ = getattr(fn, "__name__", "stored")
        self.__doc__ = fn.__doc__

    def lower(self, *args, **static):
        return self.jitted.lower(*args, **static)

    def cache_size(self) -> int:
        """Programs made in this process: stored ones loaded or compiled, and the jitted ones."""
        return len(self._loaded) + self.jitted._cache_size()

    def __call__(self, *args, **static):
        entry = self._entry(args, static)
        if entry is None:
            return self.jitted(*args, **static)
        key, path, program = entry
        try:
            return program(*args)
        except jax.errors.JaxRuntimeError as err:
            if "not found" not in str(err):
                raise
        # A loaded program that fails to launch ("Function ... not found": a file written from
        # an executable that XLA had not compiled whole in that process): nothing ran, so the
        # jitted function runs instead, and the file is removed for good.
        log.warning("%s: a stored program did not run; removed, compiled again", path)
        with self._lock:
            self._refused.add(key)
        path.unlink(missing_ok=True)
        return self.jitted(*args, **static)

    def compile(self, *args, **static) -> None:
        """Readies the program of these arguments without running it."""
        if self.program(args, static) is None:
            self.jitted.lower(*args, **static).compile()

    def program(self, args: tuple, static: dict) -> Callable | None:
        """The stored program of ``fn(*args, **static)``, loaded or compiled (and saved); None
        where it is not stored."""
        entry = self._entry(args, static)
        return None if entry is None else entry[2]

    def _entry(self, args: tuple, static: dict) -> tuple[str, Path, Callable] | None:
        """``(key, file, program)`` of these arguments, or None where they are not stored."""
        root = store_dir()
        if root is None:
            return None
        try:
            key = program_key(self.fn, args, static)
        except Foreign as err:
            log.debug("%s: not stored (%s)", self.__name__, err)
            return None
        with self._lock:  # one lock per key: two threads never compile one program twice
            if key in self._refused:
                return None
            lock = self._locks.setdefault(key, threading.Lock())
        path = root / f"{key}.bin"
        with lock:
            if key not in self._loaded:
                in_tree = jax.tree.structure((tuple(args), {}))
                program = _load(path, in_tree) or self._compile_and_save(path, args, static)
                if program is None:
                    return None
                self._loaded[key] = program
        return key, path, self._loaded[key]

    def _compile_and_save(self, path: Path, args: tuple, static: dict):
        """The store's fresh compile of these arguments, saved in ``path``; None if it fails."""
        try:
            if self._fresh is None:
                self._fresh = self._jit(_renamed(self.fn, f"_{secrets.token_hex(8)}"))
            lowered = self._fresh.lower(*args, **static)
            with _watching_cache() as hits:
                compiled = lowered.compile()
        except Exception as err:  # noqa: BLE001  the jitted function meets it again, or runs
            log.debug("%s: not compiled for the store: %s", self.__name__, err)
            return None
        if hits:  # from JAX's cache: would not run once stored (see the module's doc)
            log.debug("%s: compiled from JAX's cache, not stored", path)
            return compiled
        try:
            blob, _, out_tree = serialize_executable.serialize(compiled)
            devices = [d.id for d in _devices(compiled)]
            data = zlib.compress(pickle.dumps((blob, out_tree, devices)), 1)  # ~5x smaller
            write_with(path, lambda tmp: tmp.write_bytes(data))
        except Exception as err:  # noqa: BLE001  a store that cannot be written changes nothing
            log.debug("%s: not saved: %s", path, err)
        return compiled


def _renamed(fn: Callable, suffix: str) -> Callable:
    """``fn`` under the name ``fn.__name__ + suffix``, the same signature (static arguments)."""

    @functools.wraps(fn)
    def renamed(*args, **kwargs):
        return fn(*args, **kwargs)

    renamed.__name__ = renamed.__qualname__ = fn.__name__ + suffix
    return renamed


_watch = threading.local()


def _on_event(event: str, **_) -> None:
    if event == CACHE_HIT and getattr(_watch, "hits", None) is not None:
        _watch.hits.append(1)


jax.monitoring.register_event_listener(_on_event)


@contextlib.contextmanager
def _watching_cache() -> Iterator[list]:
    """Collects, in a list, the programs this thread loads from JAX's cache inside the block."""
    _watch.hits = hits = []
    try:
        yield hits
    finally:
        _watch.hits = None


def _devices(compiled) -> list:
    """The devices a compiled program runs on, in its order."""
    shardings = jax.tree.leaves(compiled.input_shardings)
    return list(shardings[0]._device_assignment) if shardings else [jax.devices()[0]]


def _load(path: Path, in_tree) -> Callable | None:
    """The program saved in ``path`` for inputs of structure ``in_tree``, or None: none there,
    or it does not load."""
    try:
        blob, out_tree, device_ids = pickle.loads(zlib.decompress(path.read_bytes()))
    except FileNotFoundError:
        return None
    except Exception as err:  # noqa: BLE001  a damaged file: compiled again and replaced
        log.debug("%s: not loaded: %s", path, err)
        return None
    try:
        by_id = {d.id: d for d in jax.devices()}
        devices = [by_id[i] for i in device_ids]
        return serialize_executable.deserialize_and_load(
            blob, in_tree, out_tree, execution_devices=devices
        )
    except Exception as err:  # noqa: BLE001
        log.debug("%s: not loaded: %s", path, err)
        return None
