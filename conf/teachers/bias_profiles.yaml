# Five teachers of goal (9, 9) with different reward profiles, fixed starts and eps_start.
name: bias_profiles
random_start: false
episodes: 1000
per_run: false
profiles:
  - {name: "T0 high reward", goal: [9, 9], reward: {goal: 100.0, step: -0.1, timeout: -10.0}, start: [0, 0], eps_start: 0.10}
  - {name: "T1 low penalty", goal: [9, 9], reward: {goal: 10.0, step: -0.01, timeout: -10.0}, start: [0, 2], eps_start: 0.15}
  - {name: "T2 balanced", goal: [9, 9], reward: {goal: 10.0, step: -0.1, timeout: -10.0}, start: [2, 0], eps_start: 0.20}
  - {name: "T3 high penalty", goal: [9, 9], reward: {goal: 10.0, step: -1.0, timeout: -10.0}, start: [3, 3], eps_start: 0.25}
  - {name: "T4 conservative", goal: [9, 9], reward: {goal: 5.0, step: -0.05, timeout: -10.0}, start: [1, 1], eps_start: 0.30}
