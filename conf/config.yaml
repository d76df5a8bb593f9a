# mtjax study config. The schema (types and defaults) is mtjax.cli.config.Config; every key is
# documented in docs/CONFIG.md. Choose a study with +exp=<name> (conf/exp/).
defaults:
  - schema
  - env: drift
  - agent: qlearning
  - teachers: drift_specialists
  - advice: grid
  - selection: goal
  - runs: default
  - _self_

experiment: custom  # the `experiment` column; each exp/*.yaml sets its own name
debug: false        # true: show the traceback of a user error
parts: []           # composite experiments list their sub-experiments here (see exp/paper.yaml)

report:
  figures: true
  audit: false
  objective: mean_return  # what a job returns to an optimiser sweeper: a summary.csv column ...
  objective_over: best    # ... in the best configuration (highest mean return), or its mean

hydra:
  run:
    dir: outputs/${experiment}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${experiment}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  callbacks:
    collect:  # when a multirun ends: sweep_summary.csv, figures/sweep_*.png, sweep_report.md
      _target_: mtjax.cli.callbacks.CollectSweep
  job_logging:
    loggers:
      jax: {level: WARNING}  # hides JAX's "Unable to initialize backend 'tpu'" notice
