# A quick look: tiny scale, same programs.
seeds: 2
episodes: 50
seed: 0
chunk: 25
block: null
checkpoint: true   # save progress after every chunk in <run dir>/checkpoint; a rerun resumes
fresh: false       # true: discard a checkpoint or finished study in the run dir, start afresh
shards: 1         # split the grid's blocks into this many disjoint shares, one job each
shard: 0          # the share this job runs, 0 ... shards - 1 (-m runs.shard=range(0,N))
