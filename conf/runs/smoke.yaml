# A quick look: tiny scale, same programs.
seeds: 2
episodes: 50
seed: 0
chunk: 25
block: null
checkpoint: false
