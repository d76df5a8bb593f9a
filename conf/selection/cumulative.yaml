# argmax_i C_i, the sum of rewards credited to each teacher (the bias study).
rule: cumulative
