# GridWorld whose goal drifts over the five drift goals every drift_interval episodes.
height: 10
width: 10
max_steps: 100
goals: [[0, 0], [0, 9], [9, 0], [9, 9], [5, 5]]
drift_interval: 10
random_start: true
start: [0, 0]
reward: {goal: 10.0, step: -0.1, timeout: -10.0}
