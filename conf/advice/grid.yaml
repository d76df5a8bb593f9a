# The axes one compiled program sweeps: every (rho, omega, sigma) combination.
rho: [0.2, 0.4, 0.6, 0.8, 1.0]
omega: [0.2, 0.4, 0.6, 0.8, 1.0]
sigma: [0.0]
sigma_per_episode: false  # false: perceived goal drawn anew every step; true: once per episode
