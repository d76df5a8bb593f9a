# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # The bias study from a notebook, without Hydra
#
# mtjax's pure API: build the run params, train the five bias teachers, run a ρ × ω grid of
# cumulative-reward students as one compiled program, then tabulate and draw the teachers'
# selection shares. Scale comes from the environment so the test suite can run this file
# quickly: `MTJAX_NOTEBOOK_SEEDS` (default 10), `MTJAX_NOTEBOOK_EPISODES` (default 300),
# `MTJAX_NOTEBOOK_TEACHER_EPISODES` (default 1000) and `MTJAX_NOTEBOOK_OUT` (figure directory,
# default `notebook_outputs`). Open it in Jupyter with `jupytext --to notebook notebook.py`.

# %%
import os
from pathlib import Path

import mtjax
from mtjax.analysis import figures, tables

# Before the first JAX computation: XLA compiles the step loop as one function (faster on CPU,
# same results; see mtjax.engine.devices).
mtjax.whole_loops()

SEEDS = int(os.environ.get("MTJAX_NOTEBOOK_SEEDS", "10"))
EPISODES = int(os.environ.get("MTJAX_NOTEBOOK_EPISODES", "300"))
TEACHER_EPISODES = int(os.environ.get("MTJAX_NOTEBOOK_TEACHER_EPISODES", "1000"))
OUT = Path(os.environ.get("MTJAX_NOTEBOOK_OUT", "notebook_outputs"))

# %% [markdown]
# The base run: a cumulative-reward student on the static goal (9, 9). Every keyword of
# `run_params` (grid, rewards, ε schedule, tie rules) can be changed here; `rho` and `omega`
# are swept below, so their values in the base do not matter.

# %%
base = mtjax.bias_run(n_episodes=EPISODES)
profiles = mtjax.bias_profiles()
axes = {"rho": [0.4, 0.8], "omega": [0.6, 1.0]}

# %%
result = mtjax.run_grid(
    base,
    axes,
    seeds=SEEDS,
    seed=0,
    teachers=profiles,
    teacher_episodes=TEACHER_EPISODES,
)
episodes = result.to_dataframe(experiment="bias", sigma=0.0, drift_interval=0)
episodes.head()

# %% [markdown]
# One row per run, then one per configuration, with each teacher's share of the advised steps.

# %%
runs = tables.run_table(episodes)
summary = tables.summary_table(runs)
summary[["rho", "omega", "n_runs", "mean_return", "success_rate", "share_T0", "share_T4"]]

# %%
rewards = {"r_goal": [float(x) for x in profiles.reward.goal]}
path = figures.selection_distribution(
    runs, OUT / "selection_bias.png", "bias", rewards, names=profiles.names
)
print(f"wrote {path}")
