"""``small_pages``: NumPy's and Arrow's switches set where unset, a user's own value kept, and the
command line's NumPy started with them."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from mtjax.engine.pages import SETTINGS, small_pages


def test_it_sets_what_is_unset_and_keeps_what_the_user_set():
    env = {"ARROW_DEFAULT_MEMORY_POOL": "jemalloc", "OTHER": "x"}
    assert small_pages(env) is env
    assert env == {
        "ARROW_DEFAULT_MEMORY_POOL": "jemalloc",
        "NUMPY_MADVISE_HUGEPAGE": SETTINGS["NUMPY_MADVISE_HUGEPAGE"],
        "OTHER": "x",
    }


@pytest.mark.slow  # an interpreter that imports the command line's entry point
def test_the_command_line_sets_them_before_numpy_is_imported():
    script = (
        "import os, runpy, sys\n"
        "sys.argv = ['mtjax.sweep', '--help']\n"
        "try:\n"
        "    runpy.run_module('mtjax.sweep', run_name='__main__')\n"
        "except SystemExit:\n"
        "    pass\n"
        "from numpy._core import multiarray\n"
        "print(os.environ['NUMPY_MADVISE_HUGEPAGE'], os.environ['ARROW_DEFAULT_MEMORY_POOL'])\n"
        "print(multiarray._get_madvise_hugepage())\n"  # what the imported NumPy does
    )
    env = {k: v for k, v in os.environ.items() if k not in SETTINGS}
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, check=True
    )
    *_, numpy_env, arrow_env, numpy_madvises = done.stdout.split()
    assert [numpy_env, arrow_env] == [SETTINGS[k] for k in SETTINGS]
    assert numpy_madvises == "False"
