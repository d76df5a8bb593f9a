# @package _global_
# Goal-similarity students under drift: rho x omega grid, five drift specialists.
defaults:
  - override /env: drift
  - override /teachers: drift_specialists
  - override /selection: goal

experiment: drift
advice:
  rho: [0.2, 0.4, 0.6, 0.8, 1.0]
  omega: [0.2, 0.4, 0.6, 0.8, 1.0]
  sigma: [0.0]
