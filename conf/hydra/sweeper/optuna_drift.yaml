# @package hydra.sweeper
# An optimiser sweep over the drift study with hydra-optuna-sweeper (pip install 'mtjax[optuna]'):
# each trial is one job, and a job returns report.objective (default: mean_return of the best
# configuration). Three trials at smoke scale:
#   python -m mtjax.sweep -m hydra/sweeper=optuna_drift +exp=drift runs=smoke hydra.sweeper.n_trials=3
# The plugin's own config is hydra/sweeper=optuna; this file extends it (Hydra refuses a file of
# the same name as a structured config with a defaults list). With hydra/sweeper=optuna, give
# the search space on the command line instead: 'agent.alpha=interval(0.01,1.0)' ...
defaults:
  - optuna

direction: maximize
study_name: mtjax_drift
n_trials: 20
n_jobs: 1          # trials launched at once (each is one job of the launcher)
sampler:
  seed: 0          # the same trials on every run of the same command
params:
  agent.alpha: interval(0.01, 1.0)
  agent.gamma: interval(0.5, 0.99)
  env.drift_interval: range(5, 50, step=5)
