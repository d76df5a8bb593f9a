# The axes one compiled program sweeps: every (rho, omega, sigma) combination.
rho: [0.2, 0.4, 0.6, 0.8, 1.0]
omega: [0.2, 0.4, 0.6, 0.8, 1.0]
sigma: [0.0]
sigma_per_episode: false  # false: perceived goal drawn anew every step; true: once per episode
# The advising strategies (SPEC.md, "Advising strategies"); budget, threshold and ask_threshold
# are lists like rho and omega: sweep axes of one program, set only where they differ from these.
strategy: always        # always | importance | mistake | ask_uncertain | ask_important
budget: [.inf]          # B, advised steps per run; .inf: no budget
threshold: [3.0]        # t, teacher importance max Q - min Q (importance, mistake, ask_important)
ask_threshold: [0.8]    # t_S, student Q-range under which ask_* students ask
