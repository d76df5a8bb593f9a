seeds: 50          # runs per configuration
episodes: 1000     # episodes per run
seed: 0            # experiment seed (teachers and every run key derive from it)
chunk: 250         # episodes per compiled call (progress bar step); null: all at once
block: null        # runs per compiled call; null: all (set it to bound memory)
checkpoint: true   # save progress after every chunk in <run dir>/checkpoint; a rerun resumes
fresh: false       # true: discard a checkpoint or finished study in the run dir, start afresh
compile_cache: ~/.cache/mtjax/xla  # JAX's disk cache of compiled programs; null: off
shards: 1         # split the grid's blocks into this many disjoint shares, one job each
shard: 0          # the share this job runs, 0 ... shards - 1 (-m runs.shard=range(0,N))
