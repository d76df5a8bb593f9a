# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Your own mechanism, run beside the built-ins
#
# mtjax's selection, advice and credit rules are values: a NamedTuple of pure functions plus
# what they read, like optax's `GradientTransformation`. This example writes two of its own,
# here in the notebook, without editing mtjax:
#
# - a **selection rule**: ε-greedy over the mean credited reward, with its own ε (`explore`),
#   so the student keeps sampling teachers instead of locking in on the first good one;
# - an **advice rule**: a teacher that advises only where its own Q-gap `max Q − min Q` in the
#   student's state is at least `gap` (it knows where it matters), and is otherwise silent.
#
# Both run under the same `vmap`, `jit`, sharding, chunking and resume as the built-ins, and
# their numbers (`explore`, `gap`) are sweep axes like ρ and ω. Scale comes from the
# environment so the tests can run this file quickly: `MTJAX_EXAMPLE_SEEDS` (default 10),
# `MTJAX_EXAMPLE_EPISODES` (300), `MTJAX_EXAMPLE_TEACHER_EPISODES` (1000), `MTJAX_EXAMPLE_OUT`
# (figure directory, default `example_outputs`).

# %%
import os
from pathlib import Path

import jax.numpy as jnp
import pandas as pd
from matplotlib.figure import Figure

import mtjax
from mtjax.analysis import tables
from mtjax.core.qlearning import greedy

SEEDS = int(os.environ.get("MTJAX_EXAMPLE_SEEDS", "10"))
EPISODES = int(os.environ.get("MTJAX_EXAMPLE_EPISODES", "300"))
TEACHER_EPISODES = int(os.environ.get("MTJAX_EXAMPLE_TEACHER_EPISODES", "1000"))
OUT = Path(os.environ.get("MTJAX_EXAMPLE_OUT", "example_outputs"))

# %% [markdown]
# ## A selection rule
#
# `select(params, inputs, u)` gets the run's `SelectionParams` (its own numbers are in
# `params.extra`), the step's `SelectionInputs` (the teachers' running `scores`, the perceived
# goal, the teachers' goals) and the uniforms it declares (`uniforms=3`: a tie-break, a random
# teacher, the exploration coin). It returns the teacher's index as an `int32` scalar.


# %%
def eps_greedy_mean(params, inputs, u):
    scores = inputs.scores
    mean = scores.total / jnp.maximum(scores.count, 1.0)
    best = greedy(mean, u[0], random_ties=True)
    anyone = jnp.floor(u[1] * mean.shape[0]).astype(jnp.int32)
    return jnp.where(u[2] < params.extra["explore"], anyone, best)


EPS_GREEDY_MEAN = mtjax.Selection(
    eps_greedy_mean, uniforms=3, name="eps_greedy_mean", ranges=(("explore", 0.0, 1.0),)
)

# %% [markdown]
# ## An advice rule
#
# `prepare(q_row)` runs once per teacher and state before the run (here it keeps the row);
# `advise(params, inputs, u, random_ties)` gets the prepared row of the selected teacher in the
# student's state, the student's own row and ε-greedy action, and its uniforms. It returns an
# `mtjax.Advised(action, offered, wrong)`: the engine then consults an offering teacher with
# probability ρ. This teacher is always right when it speaks, so ω plays no part.


# %%
def confident(params, inputs, u, random_ties):
    row = inputs.teacher
    gap = jnp.max(row) - jnp.min(row)
    action = greedy(row, u[0], random_ties)
    return mtjax.Advised(action, offered=gap >= params.extra["gap"], wrong=jnp.bool_(False))


CONFIDENT = mtjax.Advice(
    prepare=lambda q_row: q_row, advise=confident, uniforms=1, name="confident"
)

# %% [markdown]
# ## Three mechanisms over one (ρ, ω) grid
#
# The bias experiment's five teachers (reward profiles from +100 per goal to a conservative +5)
# advise a student on goal (9, 9). The built-in cumulative-reward rule runs beside the two new
# pieces, each on the same grid and the same seeds.

# %%
profiles = mtjax.bias_profiles()
axes = {"rho": [0.4, 0.7, 1.0], "omega": [0.6, 1.0]}
mechanisms = {
    "cumulative (built-in)": mtjax.bias_run(n_episodes=EPISODES),
    "ε-greedy mean (explore 0.1)": mtjax.bias_run(
        n_episodes=EPISODES,
        selection=mtjax.selection_params(EPS_GREEDY_MEAN, extra={"explore": 0.1}),
    ),
    "confident teacher (gap ≥ 1)": mtjax.bias_run(
        n_episodes=EPISODES, advice=mtjax.advice_params(rule=CONFIDENT, extra={"gap": 1.0})
    ),
}
frames = []
for name, base in mechanisms.items():
    result = mtjax.run_grid(
        base, axes, seeds=SEEDS, teachers=profiles, teacher_episodes=TEACHER_EPISODES
    )
    episodes = result.to_dataframe(experiment=name, sigma=0.0, drift_interval=0)
    frames.append(tables.run_table(episodes))
runs = pd.concat(frames, ignore_index=True)
summary = tables.summary_table(runs)
summary[["experiment", "rho", "omega", "mean_return", "advised_share", "share_T0", "share_T4"]]

# %% [markdown]
# ## The figure
#
# Mean return against ρ, one panel per ω, one line per mechanism, with 95% confidence bands
# over runs (normal approximation over the seeds).

# %%
fig = Figure(figsize=(9, 3.6), layout="constrained")
panels = fig.subplots(1, len(axes["omega"]), sharey=True, squeeze=False)[0]
for ax, omega in zip(panels, axes["omega"], strict=True):
    for name in mechanisms:
        rows = summary[(summary["experiment"] == name) & (summary["omega"] == omega)]
        rows = rows.sort_values("rho")
        half = 1.96 * rows["std_return"] / rows["n_runs"] ** 0.5
        (line,) = ax.plot(rows["rho"], rows["mean_return"], marker="o", label=name)
        ax.fill_between(
            rows["rho"],
            rows["mean_return"] - half,
            rows["mean_return"] + half,
            color=line.get_color(),
            alpha=0.15,
        )
    ax.set_title(f"ω = {omega:g}")
    ax.set_xlabel("availability ρ")
panels[0].set_ylabel(f"mean return per run ({SEEDS} seeds)")
panels[-1].legend(fontsize=8, loc="lower right")
OUT.mkdir(parents=True, exist_ok=True)
path = OUT / "custom_mechanism.png"
fig.savefig(path, dpi=120)
print(f"wrote {path}")
