"""The program store: keyed by what sets a program, read back without tracing, same results.

The suite's own runs go through the store (conftest sets a compile cache directory), so every
engine test also checks that stored programs compute what the reference does; these tests check
the store itself: its key, what it refuses to key, reading back (in a new process too), damaged
files and pruning.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mtjax
from mtjax.cli.config import build_experiments  # a layer the digest does not cover
from mtjax.core.selection import argmax_rule, builtin_rule
from mtjax.core.types import replace
from mtjax.engine import programs, training
from mtjax.engine.programs import Foreign, Stored, describe, program_key


@pytest.fixture
def store(tmp_path):
    """JAX's cache directory (and so the store's) moved to ``tmp_path`` for one test."""
    before = jax.config.values["jax_compilation_cache_dir"]
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    try:
        yield tmp_path / programs.SUBDIR / programs.source_digest()[: programs.DIGEST_CHARS]
    finally:
        jax.config.update("jax_compilation_cache_dir", before)


def _values_a(params, scores):
    return scores.total


def _values_b(params, scores):
    return -scores.total


def _train_args(episodes: int = 5):
    base = mtjax.drift_run()
    profiles = mtjax.drift_specialists()
    return (jax.random.key(3), profiles, base), {"episodes": episodes}


def _fresh() -> Stored:
    """The teacher training's store as a fresh process sees it: nothing loaded yet."""
    return Stored(training._train_shared.fn, jax.jit, static_argnames=("episodes",))


def _refuse(*args, **kwargs):
    raise AssertionError("exported again although the program is stored")


def _same(a, b) -> None:
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)


def test_describe_names_own_functions_and_closures_by_what_they_hold():
    cumulative = describe(builtin_rule("cumulative"))
    assert "mtjax.core.selection.argmax_rule.<locals>.select" in cumulative
    assert cumulative == describe(builtin_rule("cumulative"))
    assert cumulative != describe(builtin_rule("mean"))
    assert cumulative != describe(builtin_rule("cumulative", random_ties=True))
    # a closure of mtjax's over a function that is not mtjax's is not keyable
    with pytest.raises(Foreign):
        describe(argmax_rule("mine", _values_a))
    assert describe(functools.partial(builtin_rule, "mean")).startswith("partial(")
    assert describe((1, 2.5, "x", None, np.float32(0.5))) != describe((1, 2.5, "x", None, 0.5))


@pytest.mark.parametrize(
    "foreign",
    [
        lambda x: x,
        _values_a,
        functools.partial(_values_b, None),
        object(),
        np.zeros(3),
        build_experiments,
    ],
    ids=["lambda", "test_function", "partial_of_foreign", "object", "array", "cli_function"],
)
def test_describe_refuses_what_it_cannot_vouch_for(foreign):
    with pytest.raises(Foreign):
        describe(foreign)
    with pytest.raises(Foreign):
        describe({"rule": (1, foreign)})


def test_describe_refuses_data_that_holds_itself():
    loop: list = []
    loop.append(loop)
    with pytest.raises(Foreign):
        describe(loop)


def test_the_key_changes_with_whatever_sets_the_program():
    (key, profiles, base), static = _train_args()
    fn = training._train_shared.fn
    want = program_key(fn, (key, profiles, base), static)
    assert program_key(fn, (jax.random.key(4), profiles, base), static) == want  # a value
    changed = {
        "static": program_key(fn, (key, profiles, base), {"episodes": 6}),
        "static rule": program_key(fn, (key, profiles, replace(base, n_episodes=7)), static),
        "shape": program_key(fn, (key, profiles, replace(base, goals=base.goals[:1])), static),
        "dtype": program_key(
            fn, (key, profiles, replace(base, goals=base.goals.astype(jnp.float32))), static
        ),
        "function": program_key(training.train_per_run, (key, profiles, base), static),
    }
    assert len({want, *changed.values()}) == len(changed) + 1, changed


def test_a_rule_from_outside_the_package_is_not_keyed_nor_stored(store):
    (key, profiles, base), static = _train_args()
    mine = mtjax.Selection(_values_a, name="mine")
    params = replace(base, selection=replace(base.selection, rule=mine))
    with pytest.raises(Foreign):
        program_key(training._train_shared.fn, (key, profiles, params), static)
    assert _fresh().program((key, profiles, params), static) is None
    assert not store.exists() or not any(store.iterdir())


def test_a_program_is_saved_then_read_back_untraced_and_computes_the_same(store):
    args, static = _train_args()
    want = training._train_shared.jitted(*args, **static)  # plain jit
    _same(_fresh()(*args, **static), want)
    saved = list(store.glob("*.jax"))
    assert len(saved) == 1
    again = _fresh()
    again._export = _refuse
    before = again.cache_size()
    _same(again(*args, **static), want)
    assert again.cache_size() == before + 1
    _same(again(*args, **static), want)
    assert again.cache_size() == before + 1  # loaded once per process


def test_a_damaged_file_is_exported_again_and_replaced(store):
    args, static = _train_args()
    _fresh()(*args, **static)
    (path,) = store.glob("*.jax")
    path.write_bytes(b"not a program")
    again = _fresh()
    _same(again(*args, **static), training._train_shared.jitted(*args, **static))
    assert path.read_bytes() != b"not a program"
    replaced = _fresh()
    replaced._export = _refuse
    _same(replaced(*args, **static), training._train_shared.jitted(*args, **static))


def test_without_a_compile_cache_nothing_is_stored(store, tmp_path):
    jax.config.update("jax_compilation_cache_dir", None)
    assert programs.store_dir() is None
    args, static = _train_args()
    stored = _fresh()
    assert stored.program(args, static) is None
    _same(stored(*args, **static), training._train_shared.jitted(*args, **static))
    assert not (tmp_path / programs.SUBDIR).exists()


def test_only_the_most_recently_used_code_versions_are_kept(tmp_path):
    root = tmp_path / programs.SUBDIR
    old = []
    for age in range(programs.KEEP + 2):
        d = root / f"old{age}"
        d.mkdir(parents=True)
        (d / "x.jax").write_bytes(b"x")
        os.utime(d, (1e9 - age, 1e9 - age))  # old0 the most recent of them
        old.append(d)
    programs._mark_used.__wrapped__(root / "current")
    kept = sorted(p.name for p in root.iterdir())
    assert kept == sorted(["current", *[d.name for d in old[: programs.KEEP - 1]]])


FRESH_PROCESS = textwrap.dedent(
    """
    import hashlib, sys
    import jax
    jax.config.update("jax_num_cpu_devices", 2)
    import numpy as np
    import mtjax
    from mtjax.engine import programs

    mtjax.whole_loops()
    exports = []
    export = programs.Stored._export
    programs.Stored._export = lambda self, *a: exports.append(self.__name__) or export(self, *a)
    digest = hashlib.sha256()
    for devices in (jax.devices()[:1], jax.devices()):
        r = mtjax.run_grid(mtjax.bias_run(n_episodes=8), {"rho": [0.5, 1.0]}, seeds=3,
                           teachers=mtjax.bias_profiles(), teacher_episodes=30, chunk=4,
                           devices=devices)
        for name in sorted(r.metrics):
            digest.update(np.ascontiguousarray(r.metrics[name]).tobytes())
    print(digest.hexdigest(), ",".join(sorted(exports)))
    """
)


def _in_fresh_process(cache) -> tuple[str, str]:
    """The metrics' digest of a small bias grid on 1 and on 2 devices, and the programs the
    process exported, in a new process with JAX's cache in ``cache`` ("" for none)."""
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env["JAX_COMPILATION_CACHE_DIR"] = str(cache)
    done = subprocess.run(
        [sys.executable, "-c", FRESH_PROCESS],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    digest, _, exported = done.stdout.strip().partition(" ")
    return digest, exported


@pytest.mark.slow
def test_programs_stored_by_one_process_run_in_the_next_with_the_same_results(tmp_path):
    first, exported = _in_fresh_process(tmp_path)
    assert exported.split(",").count("_advance") == 2  # one step loop per device count
    assert "_train_shared" in exported
    stored = sorted(tmp_path.glob(f"{programs.SUBDIR}/*/*.jax"))
    again, exported_again = _in_fresh_process(tmp_path)
    assert exported_again == ""  # every program read back
    assert sorted(tmp_path.glob(f"{programs.SUBDIR}/*/*.jax")) == stored
    plain, _ = _in_fresh_process("")  # no cache: plain jax.jit throughout
    assert first == again == plain
