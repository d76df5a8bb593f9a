"""The worked example of user-defined mechanisms runs at small scale, without Hydra, and its
figure draws the summary's values."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parent.parent / "experiments" / "custom_mechanism.py"

CHECK = """
import runpy, sys
import numpy as np
g = runpy.run_path(sys.argv[1], run_name="__main__")
assert "hydra" not in sys.modules and "omegaconf" not in sys.modules, "imported Hydra"
summary, fig = g["summary"], g["fig"]
assert set(summary["experiment"]) == set(g["mechanisms"]), "a mechanism is missing"
for ax, omega in zip(fig.axes, g["axes"]["omega"]):
    for line in ax.get_lines():
        rows = summary[(summary["experiment"] == line.get_label()) & (summary["omega"] == omega)]
        rows = rows.sort_values("rho")
        np.testing.assert_array_equal(line.get_xdata(), rows["rho"].to_numpy())
        np.testing.assert_allclose(line.get_ydata(), rows["mean_return"].to_numpy())
    assert len(ax.get_lines()) == len(g["mechanisms"])
confident = summary[summary["experiment"].str.startswith("confident")]
cumulative = summary[summary["experiment"].str.startswith("cumulative")]
# a teacher that stays silent where its Q-gap is small advises on fewer steps
assert confident["advised_share"].mean() < cumulative["advised_share"].mean()
print("checked", len(fig.axes), "panels")
"""


@pytest.mark.e2e
@pytest.mark.slow
def test_custom_mechanism_example_runs_and_draws_the_summary(tmp_path):
    env = {
        **os.environ,
        "MTJAX_EXAMPLE_SEEDS": "2",
        "MTJAX_EXAMPLE_EPISODES": "15",
        "MTJAX_EXAMPLE_TEACHER_EPISODES": "60",
        "MTJAX_EXAMPLE_OUT": str(tmp_path),
    }
    done = subprocess.run(
        [sys.executable, "-c", CHECK, str(EXAMPLE)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "checked 2 panels" in done.stdout
    assert (tmp_path / "custom_mechanism.png").is_file()


def test_example_is_in_jupytext_percent_format():
    source = EXAMPLE.read_text()
    assert source.startswith("# ---\n# jupyter:") and source.count("# %%") >= 6
    assert "format_name: percent" in source
