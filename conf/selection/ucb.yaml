# Mean credited reward plus ucb_c * sqrt(log(1 + N) / n_i); untried teachers first.
rule: ucb
ucb_c: 1.0
