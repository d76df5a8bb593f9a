# A quick look: tiny scale, same programs.
seeds: 2
episodes: 50
seed: 0
chunk: 25
block: null
checkpoint: true   # save progress after every chunk in <run dir>/checkpoint; a rerun resumes
fresh: false       # true: discard a checkpoint or finished study in the run dir, start afresh
