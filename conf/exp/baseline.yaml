# @package _global_
# Q-learning alone under drift (rho = 0): the reference for Cohen's d and the learning curves.
defaults:
  - override /env: drift
  - override /teachers: none
  - override /selection: goal

experiment: baseline
advice:
  rho: [0.0]
  omega: [0.0]
  sigma: [0.0]
