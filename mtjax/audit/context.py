"""The audit's inputs that come from the presets, not from a study's runs.

Kept apart from the audit's measures so that the command line computes them (they build the
teacher presets, with JAX) and its workers, which never touch JAX, measure the claims.
"""

from __future__ import annotations

import numpy as np

from mtjax.core.teachers import bias_profiles


def bias_profiles_context() -> dict:
    """Teacher reward parameters of the bias experiment, for the Pearson claim."""
    reward = bias_profiles().reward
    return {"profiles": {k: np.asarray(getattr(reward, k)).tolist() for k in ("goal", "step")}}
