"""The notebook example runs on the pure API (Hydra never imported) at small scale and draws
its figure."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parent.parent / "experiments" / "notebook.py"


@pytest.mark.e2e
def test_notebook_runs_at_small_scale(tmp_path):
    env = {
        **os.environ,
        "MTJAX_NOTEBOOK_SEEDS": "2",
        "MTJAX_NOTEBOOK_EPISODES": "10",
        "MTJAX_NOTEBOOK_TEACHER_EPISODES": "20",
        "MTJAX_NOTEBOOK_OUT": str(tmp_path),
    }
    code = (
        "import runpy, sys; runpy.run_path(sys.argv[1], run_name='__main__'); "
        "assert 'hydra' not in sys.modules and 'omegaconf' not in sys.modules, 'imported Hydra'"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(NOTEBOOK)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    figure = tmp_path / "selection_bias.png"
    assert figure.stat().st_size > 10_000
    assert f"wrote {figure}" in done.stdout


def test_notebook_is_in_jupytext_percent_format():
    source = NOTEBOOK.read_text()
    assert source.startswith("# ---\n# jupyter:") and source.count("# %%") >= 4
    assert "format_name: percent" in source
