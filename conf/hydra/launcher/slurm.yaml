# @package hydra.launcher
# Slurm through hydra-submitit-launcher, with defaults sized for one mtjax job: one task that
# owns a whole GPU (or node) and shards its runs over the local devices. Use it with
#   python -m mtjax.sweep -m hydra/launcher=slurm +exp=drift env.drift_interval=5,10,20
# and override per cluster, e.g. hydra.launcher.partition=gpu hydra.launcher.account=my_lab.
defaults:
  - submitit_slurm

timeout_min: 120          # a full paper study takes minutes; generous for queues of big grids
nodes: 1
tasks_per_node: 1         # one process per job: JAX shards the run axis over its local devices
cpus_per_task: 8
gpus_per_node: 1          # 0 for CPU partitions
mem_gb: 32
array_parallelism: 64     # jobs of one multirun that may run at once
setup:
  - export XLA_PYTHON_CLIENT_PREALLOCATE=false   # several small programs share a GPU well
