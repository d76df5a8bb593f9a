# Tabular Q-learning of the student (the teachers share alpha, gamma, eps_final, eps_decay).
alpha: 0.1
gamma: 0.9
eps_start: 0.2
eps_final: 0.01
eps_decay: 0.995
random_ties: true         # greedy ties uniformly at random; false: lowest index
bootstrap_timeout: false  # false: a time-out is terminal; true: truncation, bootstrap
