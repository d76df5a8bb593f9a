# Five specialists, one per drift goal, standard reward profile, random starts.
name: drift_specialists
random_start: true
episodes: 1000
per_run: false
profiles:
  - {name: "T0 goal (0, 0)", goal: [0, 0], reward: {goal: 10.0, step: -0.1, timeout: -10.0}, start: [0, 0], eps_start: 0.2}
  - {name: "T1 goal (0, 9)", goal: [0, 9], reward: {goal: 10.0, step: -0.1, timeout: -10.0}, start: [0, 0], eps_start: 0.2}
  - {name: "T2 goal (9, 0)", goal: [9, 0], reward: {goal: 10.0, step: -0.1, timeout: -10.0}, start: [0, 0], eps_start: 0.2}
  - {name: "T3 goal (9, 9)", goal: [9, 9], reward: {goal: 10.0, step: -0.1, timeout: -10.0}, start: [0, 0], eps_start: 0.2}
  - {name: "T4 goal (5, 5)", goal: [5, 5], reward: {goal: 10.0, step: -0.1, timeout: -10.0}, start: [0, 0], eps_start: 0.2}
