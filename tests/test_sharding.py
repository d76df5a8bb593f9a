"""The same grid on 1 and on 2 CPU devices, with the step loop compiled whole or not, gives
bit-identical results."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mtjax.engine.results import METRICS

pytestmark = pytest.mark.slow  # two fresh processes, each compiling the grid

SCRIPT = textwrap.dedent(
    """
    import sys
    import jax
    jax.config.update("jax_num_cpu_devices", int(sys.argv[1]))
    import numpy as np
    import mtjax
    from mtjax.core.rows import whole_loops_active

    whole = sys.argv[3] == "whole"
    if whole:
        mtjax.whole_loops()
    assert len(jax.devices()) == int(sys.argv[1]) and whole_loops_active() == whole
    out = {}
    for name, base, profiles in [
        ("drift", mtjax.drift_run(n_episodes=12), mtjax.drift_specialists()),
        ("bias", mtjax.bias_run(n_episodes=12), mtjax.bias_profiles()),
    ]:
        r = mtjax.run_grid(base, {"rho": [0.3, 0.6, 1.0], "omega": [0.5]}, seeds=3,
                           teachers=profiles, teacher_episodes=40, chunk=5)
        out |= {f"{name}_{k}": v for k, v in r.metrics.items()}
    np.savez(sys.argv[2], **out)
    """
)


def _run(devices: int, path, loops: str) -> dict[str, np.ndarray]:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(devices), str(path), loops],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    with np.load(path) as npz:
        return dict(npz)


def test_one_and_two_devices_give_identical_results(tmp_path):
    # 9 runs per grid: 2 devices pad the run axis to 2 groups of 8, so padding is exercised too.
    # One device writes its rows with scatters, two with lane loops (mtjax.core.rows).
    one = _run(1, tmp_path / "one.npz", "general")
    two = _run(2, tmp_path / "two.npz", "whole")
    assert one.keys() == two.keys() and len(one) == 2 * len(METRICS)
    for key in one:
        np.testing.assert_array_equal(one[key], two[key], err_msg=key)
