# @package hydra.launcher
# The same jobs as `slurm`, as local subprocesses (submitit's local executor): a dry run of a
# cluster sweep on one machine, e.g. python -m mtjax.sweep -m hydra/launcher=local +exp=drift ...
defaults:
  - submitit_local

timeout_min: 60
cpus_per_task: 2
gpus_per_node: 0
mem_gb: 8
